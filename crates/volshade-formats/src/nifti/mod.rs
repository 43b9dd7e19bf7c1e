//! The NIfTI family: NIfTI-1 and NIfTI-2 as one `.nii` (or `.nii.gz`), or
//! as a `.hdr`/`.img` pair (each optionally gzipped), and Analyze 7.5 pairs.
//!
//! Layout: the header (348 bytes; NIfTI-2's 540, [`header`]), in a single
//! file 4 bytes of extension flag and any extensions, then the samples at
//! `vox_offset` (352 or 544 when written here; in a pair's `.img`, at
//! `vox_offset` of the `.img`, 0 when written here), x fastest, then y, z,
//! t.
//!
//! Read: types u8, i8, u16, i16, u32, i32, f32, f64; `scl_slope` and
//! `scl_inter` (a slope of 0 means none); voxel sizes from `pixdim`; the
//! orientation from the sform when `sform_code > 0`, else from the qform
//! quaternion when `qform_code > 0` (with `qfac` = pixdim[0]), else none;
//! Analyze as nibabel reads it (see [`header`]). Up to 4-D; higher
//! dimensions must be 1. NIfTI's world frame is RAS; it is turned into
//! volshade's LPS on read and back on write.
//!
//! Write: any [`ScalarVolume`] (an 8-bit colour one as RGB24), with sform
//! code 1 when oriented (a NIfTI
//! source's own code kept), as NIfTI-2 when the source was NIfTI-2 or a
//! dimension exceeds NIfTI-1's 32767, else NIfTI-1; a pair's two files are
//! written completely and renamed into place together. The gradient field
//! is a 5-D int16 vector image (intent 1007).
//!
//! Written by hand rather than with the `nifti` crate: the headers are
//! fixed bytes, the crate brings ndarray and nalgebra, and a reader of our
//! own checks declared sizes against [`Limits`] and the file before it
//! allocates, which the fuzz tests hold it to.

mod header;

pub use header::NiftiVersion;
use header::{header_bytes, voxel_type_of, Header, HeaderSpec};

use crate::error::FormatError;
use crate::output::OutputPolicy;
use crate::output::PendingOutput;
use crate::samples::{check_whole, read_block, to_little_endian, Compression};
use crate::scalar_volume::{
    check_spacing, flip_ras_lps, split_direction, Format, Limits, NiftiSource, Placement, Rescale,
    ScalarVolume, VoxelType,
};
use crate::slab::{as_part, samples_to_read, SlabChoice};
use crate::source::Store;
use flate2::read::MultiGzDecoder;
use flate2::write::GzEncoder;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use volshade_core::GradientField;

/// NIfTI datatype code for signed 16-bit integers.
pub const DT_INT16: i16 = 4;
/// NIfTI intent code for a vector per voxel.
pub const NIFTI_INTENT_VECTOR: i16 = 1007;
/// Most bytes of header and extensions before the samples of a `.nii.gz`.
const MAX_EXTENSION_BYTES: u64 = 64 << 20;
/// The largest dimension NIfTI-1 holds.
const NIFTI1_MAX_DIMENSION: usize = i16::MAX as usize;

/// Whether a path ends in `.nii.gz` (compressed) or `.nii`; `None` otherwise.
pub fn compression_of(path: &Path) -> Option<bool> {
    let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
    if name.ends_with(".nii.gz") {
        Some(true)
    } else if name.ends_with(".nii") {
        Some(false)
    } else {
        None
    }
}

/// The files of a NIfTI-family volume and whether each is gzipped.
#[derive(Clone, Debug, PartialEq)]
struct Files {
    header: PathBuf,
    header_gz: bool,
    /// A pair's image file (`None` for a single `.nii`).
    image: Option<(PathBuf, bool)>,
}

impl Files {
    /// By the name: `.nii(.gz)`, or a pair named by either of its files,
    /// `.hdr(.gz)` or `.img(.gz)`. `image_exists` says whether a candidate
    /// image file exists (for a `.hdr`, `.img` is tried before `.img.gz`).
    fn of(path: &Path, image_exists: impl Fn(&Path) -> bool) -> Option<Files> {
        let name = path.file_name()?.to_string_lossy().into_owned();
        let lower = name.to_ascii_lowercase();
        let with_name = |n: String| path.with_file_name(n);
        let stem = |ending: &str| name[..name.len() - ending.len()].to_string();
        if let Some(gz) = compression_of(path) {
            return Some(Files {
                header: path.to_path_buf(),
                header_gz: gz,
                image: None,
            });
        }
        for (ending, gz) in [(".hdr.gz", true), (".hdr", false)] {
            if lower.ends_with(ending) && lower.len() > ending.len() {
                let base = stem(ending);
                let plain = with_name(format!("{base}.img"));
                let zipped = with_name(format!("{base}.img.gz"));
                let image = if gz || (!image_exists(&plain) && image_exists(&zipped)) {
                    (zipped, true)
                } else {
                    (plain, false)
                };
                return Some(Files {
                    header: path.to_path_buf(),
                    header_gz: gz,
                    image: Some(image),
                });
            }
        }
        for (ending, gz) in [(".img.gz", true), (".img", false)] {
            if lower.ends_with(ending) && lower.len() > ending.len() {
                let base = stem(ending);
                let zipped = with_name(format!("{base}.hdr.gz"));
                let (header, header_gz) = if gz && image_exists(&zipped) {
                    (zipped, true)
                } else {
                    (with_name(format!("{base}.hdr")), false)
                };
                return Some(Files {
                    header,
                    header_gz,
                    image: Some((path.to_path_buf(), gz)),
                });
            }
        }
        None
    }
}

fn exists_in<'s>(store: &'s Store<'_>) -> impl Fn(&Path) -> bool + 's {
    move |p: &Path| store.open(p).is_ok()
}

/// A NIfTI vector image (5-D, one time point, a vector of `components`
/// per voxel — what `volshade gradient` writes), which the scalar readers
/// refuse: what `info` says of it.
#[derive(Clone, Debug, PartialEq)]
pub struct VectorImage {
    pub dims: [usize; 3],
    pub components: usize,
    pub voxel_type: Option<VoxelType>,
    pub spacing: [f64; 3],
    pub description: String,
}

/// The file's header, when it is a vector image (else `None`).
pub fn vector_image(store: &Store<'_>, path: &Path) -> Result<Option<VectorImage>, FormatError> {
    let Some(files) = Files::of(path, exists_in(store)) else {
        return Ok(None);
    };
    let h = read_header(store, &files)?;
    let dim = h.dim;
    if dim[0] != 5 || dim[4] != 1 || !(2..=16).contains(&dim[5]) {
        return Ok(None);
    }
    if (1..=3).any(|k| !(1..=i32::MAX as i64).contains(&dim[k])) {
        return Ok(None);
    }
    Ok(Some(VectorImage {
        dims: [1, 2, 3].map(|k| dim[k] as usize),
        components: dim[5] as usize,
        voxel_type: voxel_type_of(h.datatype),
        spacing: [1, 2, 3].map(|k| h.pixdim[k].abs()),
        description: h.description.clone(),
    }))
}

/// The header of `files`, decompressed if need be (no more than its
/// 540 bytes are inflated).
fn read_header(store: &Store<'_>, files: &Files) -> Result<Header, FormatError> {
    let path = &files.header;
    let source = store.open(path)?;
    let mut bytes = Vec::with_capacity(540);
    let result = if files.header_gz {
        MultiGzDecoder::new(source.reader_at(0)?)
            .take(540)
            .read_to_end(&mut bytes)
    } else {
        source.reader_at(0)?.take(540).read_to_end(&mut bytes)
    };
    result.map_err(|e| FormatError::header(path, "gzip stream", e.to_string()))?;
    if bytes.len() < 4 {
        return Err(FormatError::header(
            path,
            "sizeof_hdr",
            format!(
                "file holds {} bytes; a header needs 348 (NIfTI-2: 540)",
                bytes.len()
            ),
        ));
    }
    let (size, _) = header::sizeof_hdr(&bytes, path)?;
    if bytes.len() < size {
        return Err(FormatError::header(
            path,
            "sizeof_hdr",
            format!("is {size}, but the file holds {} bytes", bytes.len()),
        ));
    }
    Header::parse(&bytes, path, files.image.is_some())
}

/// Read a NIfTI-family volume: the header, then the layout and
/// orientation it states, checked, then the samples.
pub fn read(
    store: &Store<'_>,
    path: &Path,
    limits: &Limits,
    slab: Option<&SlabChoice>,
) -> Result<ScalarVolume, FormatError> {
    let files = Files::of(path, exists_in(store)).ok_or_else(|| FormatError::Extension {
        path: path.to_path_buf(),
        expected: ".nii, .nii.gz, .hdr or .img (optionally gzipped)",
    })?;
    let h = read_header(store, &files)?;
    let layout = Layout::of(&h, &files.header)?;
    let (data_path, compressed) = match &files.image {
        Some((image, gz)) => (image.clone(), *gz),
        None => (files.header.clone(), files.header_gz),
    };
    let source = store.open(&data_path)?;
    let compression = if compressed {
        Compression::Gzip
    } else {
        Compression::None
    };
    let components = layout.colour_components;
    let (skip, bytes, whole, part) = if components == 1 {
        samples_to_read(
            path,
            limits,
            slab,
            &layout.dims[..4],
            layout.voxel_type,
            compression,
        )?
    } else if slab.is_some() {
        return Err(FormatError::NotStreamed {
            path: path.to_path_buf(),
            reason: "a colour (RGB) NIfTI cannot be read a slab at a time".into(),
        });
    } else {
        let mut sizes = vec![components];
        sizes.extend_from_slice(&layout.dims[..4]);
        let bytes = limits.check(path, &sizes, VoxelType::U8)?;
        (0, bytes, bytes, None)
    };
    let placement = placement(&h, &files.header, &layout)?;
    let offset = layout.vox_offset;
    let mut data = if compressed {
        // Inflate from the start, skip to the samples (extensions at most
        // MAX_EXTENSION_BYTES: vox_offset is a number, not a licence to
        // inflate gigabytes of padding), read them and check the stream's end.
        if offset > MAX_EXTENSION_BYTES {
            return Err(FormatError::header(
                path,
                "vox_offset",
                format!("is {offset}; at most {MAX_EXTENSION_BYTES} bytes of header and extensions are read"),
            ));
        }
        crate::samples::read_decompressed_block(&source, 0, offset, bytes, Compression::Gzip)?
    } else {
        check_whole(&source, offset, whole)?;
        read_block(&source, offset + skip, bytes, Compression::None)?
    };
    to_little_endian(&mut data, layout.voxel_type.bytes(), h.big_endian);
    let dims = layout.dims;
    let mut notes = Vec::new();
    let mut colour = None;
    if components > 1 {
        let rgb: Vec<u8> = data
            .chunks_exact(components)
            .flat_map(|px| [px[0], px[1], px[2]])
            .collect();
        data = crate::samples::luminance(&rgb, VoxelType::U8);
        colour = Some(rgb);
        notes.push(
            "a colour image: surfaces, MIP and the gradient use its luminance (ITU-R BT.601); a composite shows its colours, opaque as the transfer function makes its luminance"
                .to_string(),
        );
    }
    if h.version == NiftiVersion::Analyze {
        notes.push(format!(
            "an Analyze 7.5 header states no orientation; read as nibabel and SPM read it (x flipped, origin {})",
            if layout.spm_origin_used { "from SPM's origin field" } else { "at the centre" }
        ));
        let mat = files.header.with_extension("mat");
        if store.open(&mat).is_ok() {
            notes.push(format!(
                "{} beside it (SPM's orientation) is not read; the header's geometry is used",
                mat.display()
            ));
        }
    }
    let mut sources = vec![files.header.clone()];
    sources.extend(files.image.iter().map(|(p, _)| p.clone()));
    Ok(as_part(
        ScalarVolume {
            notes,
            dims: [dims[0], dims[1], dims[2]],
            time_points: dims[3],
            spacing: layout.spacing,
            voxel_type: layout.voxel_type,
            data,
            rescale: h.rescale(),
            direction: placement.direction,
            origin: placement.origin,
            oriented: placement.oriented,
            format: Format::Nifti,
            sources,
            nifti: Some(NiftiSource {
                version: h.version,
                qform_code: h.qform_code,
                sform_code: h.sform_code,
            }),
            colour,
            part: None,
        },
        part,
    ))
}

/// The sample layout the header states.
struct Layout {
    /// `dim[1..=7]`; only the first four may exceed 1.
    dims: [usize; 7],
    voxel_type: VoxelType,
    /// 3 for RGB24, 4 for RGBA32 (u8 each), else 1.
    colour_components: usize,
    spacing: [f64; 3],
    vox_offset: u64,
    /// Analyze: whether SPM's origin field placed the volume.
    spm_origin_used: bool,
}

impl Layout {
    fn of(h: &Header, path: &Path) -> Result<Self, FormatError> {
        let ndim = h.dim[0];
        if !(1..=7).contains(&ndim) {
            return Err(FormatError::header(
                path,
                "dim[0]",
                format!("is {ndim}; valid range 1..=7"),
            ));
        }
        let mut dims = [1usize; 7];
        for (k, d) in dims.iter_mut().enumerate().take(ndim as usize) {
            let v = h.dim[k + 1];
            if v < 1 {
                return Err(FormatError::header(
                    path,
                    "dim",
                    format!("dim[{}] is {v}; each must be at least 1", k + 1),
                ));
            }
            *d = usize::try_from(v).unwrap_or(usize::MAX);
        }
        if dims[4..].iter().any(|&d| d != 1) {
            return Err(FormatError::unsupported(
                path,
                format!(
                    "{ndim}-D data of {}: at most 4-D (x, y, z, t)",
                    crate::error::dims_text(&dims[..ndim as usize])
                ),
            ));
        }
        let code = h.datatype;
        let colour_components = match code {
            header::DT_RGB24 => 3,
            header::DT_RGBA32 => 4,
            _ => 1,
        };
        let voxel_type = match colour_components {
            1 => voxel_type_of(code).ok_or_else(|| {
                FormatError::unsupported(
                    path,
                    format!("datatype {code} (u8, i8, u16, i16, u32, i32, f32, f64, RGB24 and RGBA32 are read)"),
                )
            })?,
            _ => VoxelType::U8,
        };
        let bits = 8 * voxel_type.bytes() * colour_components;
        if h.bitpix as usize != bits {
            return Err(FormatError::header(
                path,
                "bitpix",
                format!("is {}; datatype {code} needs {bits}", h.bitpix),
            ));
        }
        let spacing = check_spacing(
            path,
            "pixdim",
            [h.pixdim[1].abs(), h.pixdim[2].abs(), h.pixdim[3].abs()],
        )?;
        let least = if h.pair { 0 } else { h.version.header_bytes() };
        let vox_offset = h.vox_offset;
        if !(vox_offset.is_finite() && vox_offset >= least as f64 && vox_offset.fract() == 0.0) {
            return Err(FormatError::header(
                path,
                "vox_offset",
                format!("is {vox_offset}; a whole number ≥ {least}"),
            ));
        }
        let o = h.spm_origin.map(|v| v as i64);
        let d = [dims[0], dims[1], dims[2]].map(|v| v as i64);
        let spm_origin_used = h.version == NiftiVersion::Analyze
            && o.iter().any(|&v| v != 0)
            && (0..3).all(|k| o[k] > -d[k] && o[k] < 2 * d[k]);
        Ok(Layout {
            dims,
            voxel_type,
            colour_components,
            spacing,
            vox_offset: vox_offset as u64,
            spm_origin_used,
        })
    }
}

/// Direction and origin in LPS from the sform, else the qform, and whether
/// either was stated; an Analyze header's as nibabel reads it.
fn placement(h: &Header, path: &Path, layout: &Layout) -> Result<Placement, FormatError> {
    let (mut direction, mut origin) = if h.version == NiftiVersion::Analyze {
        // nibabel's Spm99AnalyzeHeader.get_origin_affine: x flipped, the
        // world origin at SPM's 1-based origin voxel, else at the centre.
        let centre = |k: usize| {
            if layout.spm_origin_used {
                h.spm_origin[k] as f64 - 1.0
            } else {
                (layout.dims[k] as f64 - 1.0) / 2.0
            }
        };
        let s = layout.spacing;
        (
            [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [centre(0) * s[0], -centre(1) * s[1], -centre(2) * s[2]],
        )
    } else if h.sform_code > 0 {
        let mut scaled = [[0.0; 3]; 3];
        let mut origin = [0.0; 3];
        for (r, row) in scaled.iter_mut().enumerate() {
            row.copy_from_slice(&h.srow[r][..3]);
            origin[r] = h.srow[r][3];
        }
        (split_direction(path, "srow", scaled)?.0, origin)
    } else if h.qform_code > 0 {
        let [b, c, d] = h.quatern;
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let r = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c) * qfac,
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b) * qfac,
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                (a * a + d * d - b * b - c * c) * qfac,
            ],
        ];
        (split_direction(path, "quatern", r)?.0, h.qoffset)
    } else {
        return Ok(Placement::UNSTATED);
    };
    flip_ras_lps(&mut direction, &mut origin);
    Ok(Placement {
        direction,
        origin,
        oriented: true,
    })
}

/// The files a volume is written to, by the output's name.
fn output_files(path: &Path) -> Result<Files, FormatError> {
    Files::of(path, |p| p.exists()).ok_or_else(|| FormatError::Extension {
        path: path.to_path_buf(),
        expected: ".nii, .nii.gz, .hdr or .img (optionally gzipped)",
    })
}

fn gzip_into(
    out: &mut PendingOutput,
    gz: bool,
    body: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), FormatError> {
    let result = if gz {
        let mut encoder = GzEncoder::new(out.writer(), flate2::Compression::fast());
        body(&mut encoder).and_then(|()| encoder.finish().map(|_| ()))
    } else {
        body(out.writer())
    };
    result.map_err(|e| out.error(e))
}

/// Write a header (and the four bytes of extension flag after it) and the
/// samples `body` writes: one file, or a pair's two, committed together.
/// A pair's image may replace only a file of that name beside the header
/// it belongs to.
fn write_files(
    files: &Files,
    policy: &OutputPolicy,
    header: &[u8],
    body: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), FormatError> {
    let mut header_out = PendingOutput::create(&files.header, policy)?;
    let Some((image, image_gz)) = &files.image else {
        gzip_into(&mut header_out, files.header_gz, &mut |w| {
            w.write_all(header)?;
            w.write_all(&[0u8; 4])?;
            body(w)
        })?;
        return header_out.commit();
    };
    if std::fs::symlink_metadata(image).is_ok() && !files.header.is_file() {
        return Err(FormatError::Refused {
            path: image.clone(),
            reason: format!(
                "exists and {} does not: it is not that header's image; volshade does not replace it (remove it or name another output)",
                files.header.display()
            ),
        });
    }
    let mut image_out = PendingOutput::create(image, policy)?;
    gzip_into(&mut image_out, *image_gz, body)?;
    gzip_into(&mut header_out, files.header_gz, &mut |w| {
        w.write_all(header)?;
        w.write_all(&[0u8; 4])
    })?;
    crate::output::commit_pair(image_out, header_out)
}

/// The header version to write: NIfTI-2 for a NIfTI-2 source or when a
/// dimension exceeds NIfTI-1's; every dimension within NIfTI-2's.
fn version_for(
    path: &Path,
    dims: &[usize],
    source: Option<NiftiSource>,
) -> Result<NiftiVersion, FormatError> {
    if let Some(n) = dims.iter().find(|&&n| n > i64::MAX as usize) {
        return Err(FormatError::Unrepresentable {
            path: path.to_path_buf(),
            reason: format!("a dimension is {n}; NIfTI-2 holds at most {}", i64::MAX),
        });
    }
    let two = source.is_some_and(|s| s.version == NiftiVersion::Two)
        || dims.iter().any(|&n| n > NIFTI1_MAX_DIMENSION);
    Ok(if two {
        NiftiVersion::Two
    } else {
        NiftiVersion::One
    })
}

fn offset_for(version: NiftiVersion, pair: bool) -> usize {
    if pair {
        0
    } else {
        version.header_bytes() + 4
    }
}

/// The sform_code to write for an oriented volume: a NIfTI source's own
/// (its sform's, else its qform's), else 1 (scanner anatomical).
pub fn sform_code_of(volume: &ScalarVolume) -> i16 {
    match volume.nifti {
        Some(n) if n.sform_code > 0 => n.sform_code,
        Some(n) if n.qform_code > 0 => n.qform_code,
        _ => 1,
    }
}

/// The sform rows (RAS, spacing-scaled directions and origin) of an LPS
/// direction matrix and origin.
fn ras_affine(
    mut direction: [[f64; 3]; 3],
    mut origin: [f64; 3],
    spacing: [f64; 3],
) -> [[f64; 4]; 3] {
    flip_ras_lps(&mut direction, &mut origin);
    let mut rows = [[0.0; 4]; 3];
    for (r, row) in rows.iter_mut().enumerate() {
        for c in 0..3 {
            row[c] = direction[r][c] * spacing[c];
        }
        row[3] = origin[r];
    }
    rows
}

/// Write any scalar volume (all its time points).
pub fn write(path: &Path, volume: &ScalarVolume, policy: &OutputPolicy) -> Result<(), FormatError> {
    let files = output_files(path)?;
    let mut dims = volume.dims.to_vec();
    if volume.time_points > 1 {
        dims.push(volume.time_points);
    }
    let version = version_for(path, &dims, volume.nifti)?;
    let affine = volume.oriented.then(|| {
        let affine = ras_affine(volume.direction, volume.origin, volume.spacing);
        (affine, sform_code_of(volume))
    });
    let pair = files.image.is_some();
    // A colour volume of 8-bit samples keeps its colour (RGB24).
    let rgb = volume
        .colour
        .as_deref()
        .filter(|_| volume.voxel_type == VoxelType::U8);
    let header = header_bytes(&HeaderSpec {
        version,
        pair,
        dims: &dims,
        voxel_type: volume.voxel_type,
        spacing: volume.spacing,
        intent: 0,
        rescale: volume.rescale,
        affine,
        description: "volshade convert",
        vox_offset: offset_for(version, pair),
        rgb: rgb.is_some(),
    });
    let samples = rgb.unwrap_or(&volume.data);
    write_files(&files, policy, &header, &mut |w| w.write_all(samples))
}

/// Write the integer gradient field as a 5-D int16 NIfTI-1 vector image:
/// `dim = [5, nx, ny, nz, 1, 3]`, G_x, G_y, G_z one after the other.
pub fn write_gradient(
    path: &Path,
    field: &GradientField,
    geometry: Option<([[f64; 3]; 3], [f64; 3], i16)>,
    policy: &OutputPolicy,
) -> Result<(), FormatError> {
    let [nx, ny, nz] = field.dims;
    let dims = [nx, ny, nz, 1, 3];
    let files = output_files(path)?;
    if files.image.is_some() {
        return Err(FormatError::Extension {
            path: path.to_path_buf(),
            expected: ".nii or .nii.gz",
        });
    }
    let version = version_for(path, &dims, None)?;
    let header = header_bytes(&HeaderSpec {
        version,
        pair: false,
        vox_offset: offset_for(version, false),
        rgb: false,
        dims: &dims,
        voxel_type: VoxelType::I16,
        spacing: field.spacing,
        intent: NIFTI_INTENT_VECTOR,
        rescale: Rescale::IDENTITY,
        affine: geometry
            .map(|(direction, origin, code)| (ras_affine(direction, origin, field.spacing), code)),
        description: &format!("volshade {} gradient (Gx,Gy,Gz)", field.estimator.name()),
    });
    write_files(&files, policy, &header, &mut |w| {
        let mut bytes = Vec::with_capacity(field.components[0].len() * 2);
        for component in &field.components {
            bytes.clear();
            for v in component {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            w.write_all(&bytes)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use flate2::read::GzDecoder;
    use volshade_core::{GeneratedVolume, GradientEstimator};

    #[test]
    fn gradient_file_has_the_stated_header_and_component_order() {
        let v = GeneratedVolume::parse("sphere:size=9,7,5,radius=3,supersample=2")
            .unwrap()
            .voxelise(1)
            .unwrap();
        let field = GradientField::compute(&v, GradientEstimator::Cubic, 1);
        let path =
            std::env::temp_dir().join(format!("volshade-grad-{}.nii.gz", std::process::id()));
        write_gradient(&path, &field, None, &OutputPolicy::default()).unwrap();
        let mut bytes = Vec::new();
        GzDecoder::new(std::fs::File::open(&path).unwrap())
            .read_to_end(&mut bytes)
            .unwrap();
        std::fs::remove_file(&path).unwrap();
        let i16_at = |at: usize| i16::from_le_bytes([bytes[at], bytes[at + 1]]);
        assert_eq!(i32::from_le_bytes(bytes[0..4].try_into().unwrap()), 348);
        assert_eq!(
            (1..=7).map(|k| i16_at(40 + 2 * k)).collect::<Vec<_>>(),
            vec![9, 7, 5, 1, 3, 1, 1]
        );
        assert_eq!(i16_at(40), 5);
        assert_eq!(i16_at(70), DT_INT16);
        assert_eq!(&bytes[344..348], b"n+1\0");
        assert_eq!(bytes.len(), 352 + 9 * 7 * 5 * 3 * 2);
        let n = 9 * 7 * 5;
        let i = 4 + 9 * (3 + 7 * 2);
        let g = field.at(4, 3, 2);
        for (c, gc) in g.iter().enumerate() {
            assert_eq!(i16_at(352 + 2 * (c * n + i)) as i32, *gc);
        }
        assert!(write_gradient(
            Path::new("/tmp/x.nrrd"),
            &field,
            None,
            &OutputPolicy::default()
        )
        .is_err());
    }
}
