//! One rank's processing element: its slab of the input, and its part of
//! every frame.
//!
//! ```text
//! INPUT ─┬─ generated: each rank makes its own planes (Generator::planes)
//!        ├─ raw, .nii, NRRD/MetaImage with raw samples: each rank reads its own planes (ReadOptions::slab)
//!        └─ anything else: rank 0 reads and windows it whole, then sends each rank its planes
//! automatic window: samples pooled over ranks · Otsu: histograms summed · framing: bounds reduced
//! frame: plan ─▶ prepare_element ─▶ column segments gathered, combined ─▶ element_keys ─▶ composite (shade_won in it) ─▶ rank 0: finish_frame
//! ```
//!
//! Every step that can fail on one rank is agreed (`Ranks::agree`) before
//! the next collective, so that a failure anywhere ends every rank with
//! the same message and none waits for a rank that gave up.

use crate::ranks::{ms, CompositeTimes, Failed, Ranks};
use anyhow::{bail, Result};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;
use volshade_core::axonometric_projection::{Rotation, IDENTITY};
use volshade_core::frame_plan::BlendStage;
use volshade_core::processing_elements::slab_ranges;
use volshade_core::render::{plan, Frame, RenderSettings};
use volshade_core::sort_last::{
    classify_composite, column_segment, composite_order, composite_size, composite_turn,
    element_keys, element_planes, finish_composite_frame, finish_frame, finish_projection,
    ghosts_to_read, prepare_element, project_element, shade_won, ColumnSegment,
};
use volshade_core::{GeneratedVolume, Volume};
use volshade_formats::patient_frame::PatientFrame;
use volshade_formats::slab::SlabChoice;
use volshade_formats::window::{auto_window_of, auto_window_samples, preset_or_auto, to_grey};
use volshade_formats::{FormatError, ScalarVolume, Window};
use volshade_settings::flags::{FileArgs, InputArgs, RenderFlags};
use volshade_settings::input::{check_placement, placed, read_options, Generator};
use volshade_settings::settings::{settings_from, Placement};
use volshade_settings::slab_input::for_separate_elements;

/// One rank's share of the input.
pub struct Element {
    /// The stored planes it holds (its own and the ghosts), of the whole grid.
    pub slab: Volume,
    /// The stored planes it owns.
    pub own: Range<usize>,
    pub generated: Option<GeneratedVolume>,
    pub frame: PatientFrame,
    pub orientation: Rotation,
    /// The window applied to a file's values.
    pub window: Option<[f64; 2]>,
    /// The files read, which no output may replace.
    pub sources: Vec<PathBuf>,
    /// How the planes arrived: "generated", "slab read" or "scattered".
    pub delivery: &'static str,
}

/// Where one frame's time went on this rank.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameTimes {
    /// Plan, inserted planes, column extents and the element's image.
    pub element_ms: f64,
    /// Of which the visibility pass over its planes, and the shading of its winners.
    pub visibility_ms: f64,
    pub shading_ms: f64,
    pub composite: CompositeTimes,
    /// Rank 0: coverage and magnification of the merged image.
    pub finish_ms: f64,
}

/// The bytes of voxels a rank may hold, checked before they are made.
fn check_memory(what: &str, bytes: usize, limit: u64, planes: &Range<usize>) -> Result<()> {
    if bytes as u64 > limit {
        bail!(
            "{what}: this rank's planes {}..{} are {bytes} bytes, over --memory-limit {limit}; run on more ranks",
            planes.start,
            planes.end
        );
    }
    Ok(())
}

/// Load this rank's share of INPUT (a collective).
pub fn load(
    ranks: &Ranks,
    input: &InputArgs,
    flags: &RenderFlags,
    memory_limit: u64,
) -> Result<Element, Failed> {
    let file = &volshade_settings::settings::file_args_for(&flags.blend, &input.file);
    let threads = input.threads();
    let spec = input.input.as_deref().unwrap_or("sphere").to_string();
    let ghosts = ghosts_to_read(&flags.estimator);
    let generator = ranks.agree(Generator::of(&spec))?;
    if let Some(g) = generator {
        let element = ranks.agree((|| {
            if file.raw_dims.is_some() {
                bail!("--raw-dims: INPUT {spec} is a generated volume, not a raw file");
            }
            let dims = g.dims();
            let (own, held) = planes_of(ranks, dims, ghosts, &spec, memory_limit)?;
            Ok(Element {
                slab: g.planes(held, threads)?,
                own,
                generated: g.solid(),
                frame: PatientFrame::stored(dims, [1.0; 3]),
                orientation: IDENTITY,
                window: None,
                sources: Vec::new(),
                delivery: "generated",
            })
        })())?;
        return Ok(element);
    }
    let path = PathBuf::from(&spec);
    let mut options = read_options(file);
    // The rank's memory limit caps the samples it reads, checked before
    // they are allocated.
    let capped = memory_limit < options.limits.max_bytes;
    options.limits.max_bytes = options.limits.max_bytes.min(memory_limit);
    options.slab = Some(SlabChoice {
        elements: ranks.size,
        rank: ranks.rank,
        ghosts,
        time: file.time,
        first_plane_only: false,
    });
    // 0: read; 1: not streamed (every rank alike); an error otherwise.
    let read = ranks.agree(match existing(&path, &spec) {
        Err(e) => Err(e),
        Ok(()) => match volshade_formats::open(&path, &options) {
            Ok(scalar) => Ok(Some(scalar)),
            Err(FormatError::NotStreamed { .. }) => Ok(None),
            Err(e) if capped => Err(anyhow::Error::from(e).context(format!(
                "--memory-limit {memory_limit} (this rank's planes with their ghosts); run on more ranks"
            ))),
            Err(e) => Err(e.into()),
        },
    })?;
    match read {
        Some(scalar) => streamed(ranks, &path, scalar, file, memory_limit),
        None => scattered(ranks, &spec, file, threads, ghosts, memory_limit),
    }
}

fn existing(path: &Path, spec: &str) -> Result<()> {
    if !path.exists() {
        bail!(
            "INPUT {spec}: no such file or directory, and not a generated volume (one of {}, phantom, vessels)",
            volshade_core::voxeliser::SHAPE_NAMES.join(", ")
        );
    }
    Ok(())
}

/// This rank's own planes and held planes of a volume of `dims`, the
/// held ones within its memory limit.
fn planes_of(
    ranks: &Ranks,
    dims: [usize; 3],
    ghosts: usize,
    spec: &str,
    memory_limit: u64,
) -> Result<(Range<usize>, Range<usize>)> {
    if ranks.size > dims[2] {
        bail!(
            "INPUT {spec}: {} planes cannot be split among {} ranks (at most one per plane)",
            dims[2],
            ranks.size
        );
    }
    let (own, held) = element_planes(dims[2], ranks.size, ranks.rank, ghosts);
    check_memory(
        &format!("INPUT {spec}"),
        dims[0] * dims[1] * held.len(),
        memory_limit,
        &held,
    )?;
    Ok((own, held))
}

/// A slab each rank read itself: windowed with a window every rank agrees on.
fn streamed(
    ranks: &Ranks,
    path: &Path,
    scalar: ScalarVolume,
    file: &FileArgs,
    memory_limit: u64,
) -> Result<Element, Failed> {
    let part = scalar.part.clone().expect("a slab read says which planes");
    let [nx, ny, _] = part.dims;
    let window = match file.window {
        Window::Range { low, high } => [low, high],
        Window::Auto => {
            // The whole volume's samples at its stride, from this rank's own planes.
            let mine = auto_window_samples(&scalar, 0);
            preset_or_auto(auto_window_of(ranks.gather_all(&mine)), file.preset_window)
        }
    };
    ranks.agree((|| {
        check_memory(
            &path.display().to_string(),
            nx * ny * part.held.len(),
            memory_limit,
            &part.held,
        )?;
        let (slab, window) = to_grey(
            path,
            &scalar,
            0,
            Window::Range {
                low: window[0],
                high: window[1],
            },
        )?;
        check_placement(path, &scalar, file)?;
        let (frame, orientation) = placed(&scalar, file);
        Ok(Element {
            slab,
            own: part.own.clone(),
            generated: None,
            frame,
            orientation,
            window: Some(window),
            sources: scalar.sources.clone(),
            delivery: "slab read",
        })
    })())
}

/// A file that does not stream: rank 0 reads and windows it as `volshade
/// render` does, then sends every rank its planes.
fn scattered(
    ranks: &Ranks,
    spec: &str,
    file: &FileArgs,
    threads: usize,
    ghosts: usize,
    memory_limit: u64,
) -> Result<Element, Failed> {
    // Rank 0's whole volume, and what every rank needs to know of it.
    let whole = ranks.agree(if ranks.rank == 0 {
        (|| {
            // The memory limit caps the samples rank 0 reads, before they are allocated.
            let capped = FileArgs {
                max_input_bytes: file.max_input_bytes.min(memory_limit),
                ..file.clone()
            };
            let input = volshade_settings::input::load(Some(spec), &capped, threads).map_err(|e| {
                if memory_limit < file.max_input_bytes {
                    e.context(format!(
                        "--memory-limit {memory_limit} (rank 0 reads {} whole); convert it to .nii or .nrrd (volshade convert) to stream it",
                        volume_kind(spec)
                    ))
                } else {
                    e
                }
            })?;
            let [nx, ny, nz] = input.volume.dims();
            if (nx * ny * nz) as u64 > memory_limit {
                bail!(
                    "INPUT {spec}: {} cannot be read a slab at a time, and rank 0's reading it whole needs {} bytes, over --memory-limit {memory_limit}; convert it to .nii or .nrrd (volshade convert) to stream it",
                    volume_kind(spec),
                    nx * ny * nz
                );
            }
            Ok(Some(input))
        })()
    } else {
        Ok(None)
    })?;
    let mut header = [0f64; 21 + 9 + 2 + 6];
    if let Some(input) = &whole {
        let v = &input.volume;
        header[..21].copy_from_slice(&input.frame.to_numbers());
        for r in 0..3 {
            header[21 + 3 * r..24 + 3 * r].copy_from_slice(&input.orientation[r]);
        }
        header[30..32].copy_from_slice(&input.window.unwrap_or([0.0, 255.0]));
        header[32..35].copy_from_slice(&v.dims().map(|d| d as f64));
        header[35..38].copy_from_slice(&v.spacing());
    }
    ranks.broadcast(0, &mut header);
    let frame = PatientFrame::from_numbers(header[..21].try_into().expect("21 numbers"));
    let orientation = [0, 1, 2].map(|r| [0, 1, 2].map(|c| header[21 + 3 * r + c]));
    let dims = [32, 33, 34].map(|k| header[k] as usize);
    let spacing = [header[35], header[36], header[37]];
    let planes = ranks.agree(planes_of(ranks, dims, ghosts, spec, memory_limit))?;
    let (own, held) = planes;
    let plane = dims[0] * dims[1];
    let voxels = match &whole {
        Some(input) => {
            for r in 1..ranks.size {
                let (_, theirs) = element_planes(dims[2], ranks.size, r, ghosts);
                let bytes = &input.volume.voxels()[theirs.start * plane..theirs.end * plane];
                ranks.send_values(r, bytes);
            }
            input.volume.voxels()[held.start * plane..held.end * plane].to_vec()
        }
        None => ranks.receive_values(0, held.len() * plane),
    };
    let sources = whole
        .as_ref()
        .map(|i| i.sources.clone())
        .unwrap_or_default();
    drop(whole);
    ranks.agree((|| {
        Ok(Element {
            slab: Volume::slab(dims, spacing, held.clone(), voxels)?,
            own: own.clone(),
            generated: None,
            frame,
            orientation,
            window: Some([header[30], header[31]]),
            sources,
            delivery: "scattered",
        })
    })())
}

fn volume_kind(spec: &str) -> &'static str {
    let name = spec.to_ascii_lowercase();
    if name.ends_with(".gz") {
        "a compressed file"
    } else if Path::new(spec).is_dir() || name.ends_with(".dcm") {
        "a DICOM series"
    } else {
        "this format"
    }
}

/// The frame settings of the flags for this element's input: Otsu's
/// threshold from the ranks' summed histograms, the opaque bounds reduced
/// over their own planes (a collective). Surfaces are the paper's voxel
/// surfaces: each element shades the winners of its own planes, and a
/// sub-voxel ray would cross into its neighbours' planes. Composites are
/// pre-classified: a pre-integrated segment would cross them too.
pub fn settings(
    ranks: &Ranks,
    element: &Element,
    flags: &RenderFlags,
    threads: usize,
) -> Result<RenderSettings, Failed> {
    let placement = Placement {
        generated: element.generated,
        frame: &element.frame,
        orientation: element.orientation,
    };
    let own = element.own.clone();
    let result = settings_from(
        flags,
        &placement,
        threads,
        || {
            let h = element.slab.histogram_of(own.clone());
            let total: [u64; 256] = ranks.sum(&h).try_into().expect("256 bins");
            volshade_core::volume::otsu_threshold(&total)
        },
        |threshold| {
            let bounds = element.slab.opaque_bounds_of(threshold, own.clone());
            let (low, high) = match bounds {
                Some([l, h]) => (l.map(|v| v as i64), h.map(|v| v as i64)),
                None => ([i64::MAX; 3], [-1; 3]),
            };
            let (low, high) = (ranks.min(&low), ranks.max(&high));
            (low[0] != i64::MAX).then(|| {
                [
                    [low[0] as usize, low[1] as usize, low[2] as usize],
                    [high[0] as usize, high[1] as usize, high[2] as usize],
                ]
            })
        },
    );
    ranks.agree(result.map(for_separate_elements))
}

/// Render one frame on every rank; rank 0 gets it (a collective).
pub fn frame(
    ranks: &Ranks,
    element: &Element,
    settings: &RenderSettings,
    memory_limit: u64,
) -> Result<(Option<Frame>, FrameTimes), Failed> {
    let mut times = FrameTimes::default();
    let started = Instant::now();
    let prepared = ranks.agree((|| {
        let plan = plan(&element.slab, settings)?;
        let (grid, grid_own) = prepare_element(&element.slab, &plan, element.own.clone())?;
        let held = grid.held_planes();
        check_memory(
            "planes inserted",
            plan.dims[0] * plan.dims[1] * held.len(),
            memory_limit,
            &held,
        )?;
        Ok((plan, grid, grid_own))
    })())?;
    let (plan, grid, grid_own) = prepared;
    if let BlendStage::Composite(_) = plan.blend {
        return composite_frame(ranks, &plan, &grid, grid_own, started);
    }
    if let BlendStage::Projection(p) = &plan.blend {
        // Projections: each rank's samples, merged by maximum (minimum);
        // `project_element` refuses a reduction that does not merge so.
        let image =
            ranks.agree(project_element(&grid, &plan, grid_own).map_err(anyhow::Error::from))?;
        times.element_ms = ms(started);
        times.visibility_ms = times.element_ms;
        let maximum = p.reduction == volshade_core::render::Reduction::Maximum;
        let (merged, reduce_ms) = ranks.reduce_projection(&image, maximum);
        times.composite.exchange_ms = reduce_ms;
        let started = Instant::now();
        let frame = ranks.agree(match merged {
            Some(m) => finish_projection(&plan, &m)
                .map(Some)
                .map_err(anyhow::Error::from),
            None => Ok(None),
        })?;
        times.finish_ms = ms(started);
        return Ok((frame, times));
    }
    let columns = match column_segment(&grid, &plan, grid_own.clone()) {
        None => None,
        Some(segment) => {
            let first_fall = ranks.gather_all(&segment.first_fall);
            let last_rise = ranks.gather_all(&segment.last_rise);
            let ends = ranks.gather_all(&segment.ends);
            let planes =
                ranks.gather_all(&[segment.planes.start as u64, segment.planes.end as u64]);
            let n = segment.ends.len();
            let segments: Vec<ColumnSegment> = (0..ranks.size)
                .map(|r| ColumnSegment {
                    planes: planes[2 * r] as usize..planes[2 * r + 1] as usize,
                    first_fall: first_fall[r * n..(r + 1) * n].to_vec(),
                    last_rise: last_rise[r * n..(r + 1) * n].to_vec(),
                    ends: ends[r * n..(r + 1) * n].to_vec(),
                })
                .collect();
            Some(ranks.agree(
                ColumnSegment::combine(&segments, plan.dims[2]).map_err(anyhow::Error::from),
            )?)
        }
    };
    let keys = ranks.agree(element_keys(&grid, &plan, grid_own).map_err(anyhow::Error::from))?;
    times.element_ms = ms(started);
    times.visibility_ms = keys.timings.visibility_ms;
    let (merged, composite) = ranks.composite(&keys.keys, keys.width, keys.height, |won| {
        shade_won(&grid, &plan, &keys, won, columns.as_ref())
            .expect("a frame with ±z shadows has its columns, combined above")
    });
    times.shading_ms = composite.shade_ms;
    times.composite = composite;
    let started = Instant::now();
    let frame = merged.map(|(covered, shades)| finish_frame(&plan, covered, shades, keys.timings));
    times.finish_ms = ms(started);
    Ok((frame, times))
}

/// A composite frame: every rank classifies its planes at once, then the
/// ranks composite in turn along the rays (the slab nearest the viewer
/// first), each over the accumulators the one before it sent; rank 0
/// warps the last one's. Each ray's samples are composited once, in one
/// process's order, so the bytes are `volshade render`'s.
fn composite_frame(
    ranks: &Ranks,
    plan: &volshade_core::render::FramePlan,
    grid: &Volume,
    own: Range<usize>,
    started: Instant,
) -> Result<(Option<Frame>, FrameTimes), Failed> {
    let mut times = FrameTimes::default();
    let classified =
        ranks.agree(classify_composite(grid, plan, own.clone()).map_err(anyhow::Error::from))?;
    let order = ranks.agree(composite_order(plan, ranks.size).map_err(anyhow::Error::from))?;
    times.element_ms = ms(started);
    times.visibility_ms = times.element_ms;
    let chained = Instant::now();
    let [width, height] = ranks.agree(composite_size(plan).map_err(anyhow::Error::from))?;
    let turn = order
        .iter()
        .position(|&r| r == ranks.rank)
        .expect("every rank has a turn");
    let last = *order.last().expect("at least one rank");
    // Pipelined a band of rows at a time: the next rank starts on a band
    // as soon as this one has composited it.
    let mut accumulators = vec![[0f32; 4]; width * height];
    for rows in slab_ranges(height, 4 * ranks.size) {
        let band = &mut accumulators[rows.start * width..rows.end * width];
        if turn > 0 {
            ranks.receive_into(order[turn - 1], band.as_flattened_mut());
        }
        composite_turn(plan, &classified, own.clone(), rows, band)
            .expect("the bands are the plan's intermediate rows");
        if turn + 1 < order.len() {
            ranks.send_values(order[turn + 1], band.as_flattened());
        }
    }
    // The last turn's accumulators to rank 0, once every turn is done.
    let merged = if last == 0 {
        (ranks.rank == 0).then_some(accumulators)
    } else if ranks.rank == last {
        ranks.send_values(0, accumulators.as_flattened());
        None
    } else if ranks.rank == 0 {
        ranks.receive_into(last, accumulators.as_flattened_mut());
        Some(accumulators)
    } else {
        None
    };
    times.composite.exchange_ms = ms(chained);
    let finished = Instant::now();
    let frame = ranks.agree(match merged {
        Some(a) => finish_composite_frame(plan, &a)
            .map(Some)
            .map_err(anyhow::Error::from),
        None => Ok(None),
    })?;
    times.finish_ms = ms(finished);
    Ok((frame, times))
}

/// The error of a failed run, as every rank reports it.
pub fn describe(failed: &Failed) -> String {
    format!("rank {}: {}", failed.rank, failed.message)
}
