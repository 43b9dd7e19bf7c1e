//! An INPUT rendered straight from its file: one slab of planes in memory
//! at a time, never the whole volume (`--memory-limit`, `--slabs`).
//!
//! ```text
//! INPUT ─▶ header and first plane (ReadOptions::slab, first_plane_only) ─▶ slabs chosen by --memory-limit or --slabs
//!   --window auto:              one pass, each slab's own planes sampled at the whole volume's stride
//!   --threshold auto, opaque:   one pass, the grey histogram and each axis's largest grey value per index
//!   every frame:                sort_last::render_in_slabs asks slab(r) for element r's planes with their ghosts
//! ```
//!
//! The slabs are the paper's processing elements run one after another in
//! one process (the sort-last merge of `volshade-mpi`'s ranks), so a frame
//! is the bytes of the same volume loaded whole and rendered as separate
//! elements: voxel surfaces, MIP, MinIP and pre-classified composites.
//! Only raw, `.nii`, and NRRD/MetaImage with raw samples are read a slab at
//! a time (a compressed file is read whole, within the limit), and
//! generated volumes are made a slab at a time.

use crate::flags::{FileArgs, MemoryArgs, RenderFlags};
use crate::input::{check_generated, check_placement, not_found, placed, read_options, Generator};
use crate::settings::{settings_from, Placement};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use volshade_core::axonometric_projection::{Rotation, IDENTITY};
use volshade_core::plane_interpolator::Resample;
use volshade_core::processing_elements::{map, slab_ranges};
use volshade_core::render::{Blend, Compositing, Integration, RenderSettings, SurfaceDetail};
use volshade_core::sort_last::{element_planes, ghosts_to_read};
use volshade_core::{GeneratedVolume, GradientEstimator, Volume};
use volshade_formats::patient_frame::PatientFrame;
use volshade_formats::slab::SlabChoice;
use volshade_formats::window::{auto_window_of, auto_window_samples, into_grey, preset_or_auto};
use volshade_formats::{FormatError, ReadOptions, Window};

/// A volume read (or generated) one slab of planes at a time.
pub struct SlabInput {
    source: Source,
    /// The header's volume: its grid and first plane, what a frame is
    /// planned on (`render::plan` reads the grid, not the voxels).
    pub head: Volume,
    pub generated: Option<GeneratedVolume>,
    pub orientation: Rotation,
    pub frame: PatientFrame,
    /// The window applied to the file's values.
    pub window: Option<[f64; 2]>,
    /// The files read: no output may replace them.
    pub sources: Vec<PathBuf>,
    /// The slabs (processing elements) a frame reads, one after another.
    pub elements: usize,
    /// Stored planes each slab holds beyond its own on either side.
    ghosts: usize,
    threads: usize,
}

enum Source {
    File {
        path: PathBuf,
        options: ReadOptions,
        time: usize,
    },
    Generated(Generator),
}

/// Bytes a frame holds beside its slab: the image stages' buffers (a key
/// image on every thread, the merged keys and shades, a composite's
/// accumulators and warp) for an output of `size` pixels.
fn image_bytes(size: [usize; 2], threads: usize) -> u64 {
    (size[0] * size[1]) as u64 * (8 * (threads as u64 + 2) + 48)
}

/// Bytes a slab takes for each stored voxel it holds: the samples read,
/// their grey values, the planes inserted between thick slices, and for a
/// composite the classified runs (8 bytes a voxel of the grid with
/// opacity; counted as if every voxel had some).
fn bytes_per_voxel(sample_bytes: usize, inserted: usize, composite: bool) -> u64 {
    let grid = inserted.max(1) as u64;
    sample_bytes as u64
        + 1
        + if inserted > 1 { grid } else { 0 }
        + if composite { 8 * grid } else { 0 }
}

impl SlabInput {
    /// INPUT to be read a slab at a time, when `memory` asks: `--slabs N`,
    /// or a volume whose voxels exceed `--memory-limit`. `None`: read it
    /// whole (no flag, a volume within the limit, or a compressed file,
    /// which is read whole if it fits the limit).
    /// The slabs are chosen for frames of `blend` with `estimator` (its
    /// window sets the ghost planes) at `size` pixels.
    pub fn open(
        spec: Option<&str>,
        file: &FileArgs,
        memory: &MemoryArgs,
        (estimator, blend, size): (&GradientEstimator, &Blend, [usize; 2]),
        threads: usize,
    ) -> Result<Option<SlabInput>> {
        if memory.slabs.is_none() && memory.memory_limit.is_none() {
            return Ok(None);
        }
        let spec = spec.unwrap_or("sphere");
        let ghosts = ghosts_to_read(estimator);
        let generator = Generator::of(spec)?;
        let (source, head, sample_bytes, scalar) = match generator {
            Some(g) => {
                check_generated(spec, file)?;
                let head = g.planes(0..1, threads)?;
                (Source::Generated(g), head, 1, None)
            }
            None => {
                let path = Path::new(spec);
                if !path.exists() {
                    return Err(not_found(spec));
                }
                let options = read_options(file);
                let first = ReadOptions {
                    slab: Some(SlabChoice {
                        first_plane_only: true,
                        time: file.time,
                        ..SlabChoice::default()
                    }),
                    ..options.clone()
                };
                let scalar = match volshade_formats::open(path, &first) {
                    Ok(s) => s,
                    Err(FormatError::NotStreamed { reason, .. }) => {
                        if memory.slabs.is_some() {
                            bail!("--slabs: {}: {reason}; convert it to .nii (volshade convert) to render it a slab at a time", path.display());
                        }
                        return Ok(None);
                    }
                    Err(e) => return Err(e.into()),
                };
                check_placement(path, &scalar, file)?;
                let part = scalar
                    .part
                    .clone()
                    .context("a slab read says which planes")?;
                let head = Volume::slab(
                    part.dims,
                    scalar.spacing,
                    0..1,
                    vec![0; part.dims[0] * part.dims[1]],
                )?;
                let source = Source::File {
                    path: path.to_path_buf(),
                    options,
                    time: file.time,
                };
                (source, head, scalar.voxel_type.bytes(), Some(scalar))
            }
        };
        let dims = head.dims();
        let nz = dims[2];
        let plane = (dims[0] * dims[1]) as u64;
        let inserted = Resample::asked(dims, head.spacing()).unwrap_or(1);
        let composite = matches!(blend, Blend::Composite(_));
        let per_plane = plane * bytes_per_voxel(sample_bytes, inserted, composite);
        let fixed = image_bytes(size, threads);
        let elements = match (memory.slabs, memory.memory_limit) {
            (Some(n), _) if n as usize > nz => {
                bail!("--slabs {n}: INPUT {spec} has {nz} planes along z (at most one slab per plane)")
            }
            (Some(n), None) => n as usize,
            (slabs, Some(limit)) => {
                let room = limit.saturating_sub(fixed) / per_plane.max(1);
                let own = room.saturating_sub(2 * ghosts as u64) as usize;
                let fewest = if own == 0 {
                    usize::MAX
                } else {
                    nz.div_ceil(own)
                };
                if fewest > nz {
                    bail!(
                        "--memory-limit {limit}: INPUT {spec} needs at least {} bytes for one plane with its {} ghost planes ({per_plane} bytes a plane) and the images ({fixed} bytes)",
                        fixed + per_plane * (1 + 2 * ghosts as u64),
                        2 * ghosts
                    );
                }
                match slabs {
                    Some(n) if (n as usize) < fewest => bail!(
                        "--slabs {n}: within --memory-limit {limit} INPUT {spec} needs at least {fewest} slabs"
                    ),
                    Some(n) => n as usize,
                    None if fewest == 1 => return Ok(None),
                    None => fewest,
                }
            }
            (None, None) => unreachable!("returned above"),
        };
        let mut input = SlabInput {
            source,
            head,
            generated: generator.and_then(|g| g.solid()),
            orientation: IDENTITY,
            frame: PatientFrame::stored(dims, [1.0; 3]),
            window: None,
            sources: Vec::new(),
            elements,
            ghosts,
            threads,
        };
        if let Some(scalar) = scalar {
            let (frame, orientation) = placed(&scalar, file);
            input.frame = frame;
            input.orientation = orientation;
            input.sources = scalar.sources.clone();
            input.window = Some(match file.window {
                Window::Range { low, high } => [low, high],
                Window::Auto => {
                    let mut samples = Vec::new();
                    for r in 0..elements {
                        let scalar = input.read(r, 0)?;
                        samples.extend(auto_window_samples(&scalar, 0));
                        volshade_formats::source::recycle(scalar.data);
                    }
                    preset_or_auto(auto_window_of(samples), file.preset_window)
                }
            });
        } else {
            input.frame = PatientFrame::stored(dims, input.head.spacing());
        }
        Ok(Some(input))
    }

    /// The stored samples of element `r`'s planes with `ghosts` planes beyond.
    fn read(&self, r: usize, ghosts: usize) -> Result<volshade_formats::ScalarVolume> {
        let Source::File {
            path,
            options,
            time,
        } = &self.source
        else {
            unreachable!("generated volumes have no samples to read")
        };
        let options = ReadOptions {
            slab: Some(SlabChoice {
                elements: self.elements,
                rank: r,
                ghosts,
                time: *time,
                first_plane_only: false,
            }),
            ..options.clone()
        };
        Ok(volshade_formats::open(path, &options)?)
    }

    /// Element `r`'s stored planes with its ghost planes, as grey values:
    /// what `sort_last::render_in_slabs` asks for. `previous`, a slab done
    /// with, gives its memory to the read.
    pub fn slab(&self, r: usize, previous: Option<Volume>) -> Result<Volume> {
        if let Some(buffer) = previous.and_then(Volume::into_voxels) {
            volshade_formats::source::recycle(buffer);
        }
        self.slab_with(r, self.ghosts)
    }

    fn slab_with(&self, r: usize, ghosts: usize) -> Result<Volume> {
        match &self.source {
            Source::Generated(g) => {
                let (_, held) = element_planes(self.head.dims()[2], self.elements, r, ghosts);
                g.planes(held, self.threads)
            }
            Source::File { path, .. } => {
                let [low, high] = self.window.expect("a file has its window");
                Ok(into_grey(
                    path,
                    self.read(r, ghosts)?,
                    [low, high],
                    self.threads,
                )?)
            }
        }
    }

    /// The frame settings of `flags` for this input, as `volshade render`
    /// makes them of the whole volume (Otsu's threshold and the opaque
    /// bounds from one pass over the slabs, when the flags ask for them),
    /// drawn as separate elements draw them ([`for_separate_elements`]).
    pub fn settings(&self, flags: &RenderFlags, threads: usize) -> Result<RenderSettings> {
        let needs_summary = (flags.threshold.0.is_none() && self.generated.is_none())
            || flags.framing == crate::flags::FramingArg::Opaque;
        let summary = if needs_summary {
            Some(self.summary()?)
        } else {
            None
        };
        let placement = Placement {
            generated: self.generated,
            frame: &self.frame,
            orientation: self.orientation,
        };
        let settings = settings_from(
            flags,
            &placement,
            threads,
            || {
                let s = summary
                    .as_ref()
                    .expect("summarised for an automatic threshold");
                volshade_core::volume::otsu_threshold(&s.histogram)
            },
            |t| {
                summary
                    .as_ref()
                    .expect("summarised for opaque framing")
                    .bounds(t)
            },
        )?;
        Ok(for_separate_elements(settings))
    }

    /// Otsu's threshold of the whole volume (one pass over the slabs).
    pub fn otsu_threshold(&self) -> Result<u8> {
        Ok(volshade_core::volume::otsu_threshold(
            &self.summary()?.histogram,
        ))
    }

    /// One pass over the slabs' own planes: the grey histogram and, along
    /// each axis, the largest grey value at each index.
    fn summary(&self) -> Result<Summary> {
        let [nx, ny, nz] = self.head.dims();
        let mut s = Summary {
            histogram: [0; 256],
            largest: [vec![0; nx], vec![0; ny], vec![0; nz]],
        };
        for r in 0..self.elements {
            let slab = self.slab_with(r, 0)?;
            // The slab's planes in bands, one a thread, each summarised on its own.
            let bands = slab_ranges(slab.held_planes().len(), self.threads);
            let parts = map(self.threads, &bands, |band| {
                let mut part = Summary {
                    histogram: [0; 256],
                    largest: [vec![0; nx], vec![0; ny], Vec::new()],
                };
                let planes =
                    (slab.held_planes().start + band.start)..(slab.held_planes().start + band.end);
                for z in planes.clone() {
                    let mut plane_largest = 0;
                    for (y, row) in slab.plane(z).chunks_exact(nx).enumerate() {
                        for &g in row {
                            part.histogram[g as usize] += 1;
                        }
                        for (m, &g) in part.largest[0].iter_mut().zip(row) {
                            *m = (*m).max(g);
                        }
                        let row_largest = row.iter().copied().max().unwrap_or(0);
                        part.largest[1][y] = part.largest[1][y].max(row_largest);
                        plane_largest = plane_largest.max(row_largest);
                    }
                    part.largest[2].push(plane_largest);
                }
                (planes, part)
            });
            for (planes, part) in parts {
                for (total, count) in s.histogram.iter_mut().zip(part.histogram) {
                    *total += count;
                }
                for axis in 0..2 {
                    for (m, g) in s.largest[axis].iter_mut().zip(&part.largest[axis]) {
                        *m = (*m).max(*g);
                    }
                }
                s.largest[2][planes].copy_from_slice(&part.largest[2]);
            }
            if let Some(buffer) = slab.into_voxels() {
                volshade_formats::source::recycle(buffer);
            }
        }
        Ok(s)
    }
}

/// What the automatic settings need of a volume's voxels.
struct Summary {
    histogram: [u64; 256],
    /// `largest[axis][i]`: the largest grey value in the volume's plane
    /// `i` across `axis`.
    largest: [Vec<u8>; 3],
}

impl Summary {
    /// `Volume::opaque_bounds`: the box of voxels at least `threshold`.
    /// A voxel at least `threshold` lies at index i along an axis exactly
    /// when the largest value across that index is.
    fn bounds(&self, threshold: u8) -> Option<[[usize; 3]; 2]> {
        let mut box_ = [[0; 3]; 2];
        for axis in 0..3 {
            let along = &self.largest[axis];
            box_[0][axis] = along.iter().position(|&g| g >= threshold)?;
            box_[1][axis] = along.iter().rposition(|&g| g >= threshold)?;
        }
        Some(box_)
    }
}

/// Settings as separate processing elements draw them: surfaces as the
/// paper's voxel surfaces (a sub-voxel ray would cross into the next
/// element's planes) and composites pre-classified (so would a
/// pre-integrated segment). `volshade-mpi`'s ranks and the slabs of one
/// process alike.
pub fn for_separate_elements(settings: RenderSettings) -> RenderSettings {
    RenderSettings {
        surface: SurfaceDetail::Voxel,
        blend: match settings.blend {
            Blend::Composite(c) => Blend::Composite(Compositing {
                integration: Integration::PreClassified,
                ..c
            }),
            other => other,
        },
        ..settings
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_of_slabs_is_the_whole_volumes() {
        let dims = [23, 19, 17];
        let g = Generator::Phantom { dims, seed: 3 };
        let whole = g.volume(2).unwrap();
        for elements in [1, 2, 5, 17] {
            let input = SlabInput {
                source: Source::Generated(g),
                head: g.planes(0..1, 1).unwrap(),
                generated: None,
                orientation: IDENTITY,
                frame: PatientFrame::stored(dims, [1.0; 3]),
                window: None,
                sources: Vec::new(),
                elements,
                ghosts: 3,
                threads: 2,
            };
            let s = input.summary().unwrap();
            assert_eq!(s.histogram, whole.histogram(), "{elements} slabs");
            for t in 0..=255u8 {
                assert_eq!(
                    s.bounds(t),
                    whole.opaque_bounds(t),
                    "threshold {t}, {elements} slabs"
                );
            }
            for r in 0..elements {
                let slab = input.slab(r, None).unwrap();
                let held = slab.held_planes();
                assert_eq!(held, element_planes(dims[2], elements, r, 3).1);
                for z in held {
                    assert_eq!(slab.plane(z), whole.plane(z));
                }
            }
        }
    }
}
