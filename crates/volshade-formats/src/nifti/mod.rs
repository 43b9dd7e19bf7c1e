//! NIfTI-1, single file: `.nii` or gzip-compressed `.nii.gz`.
//!
//! Layout: a 348-byte header, 4 bytes of extension flag, the samples at
//! `vox_offset` (352 when written here), x fastest, then y, z, t, and the
//! fifth dimension. Byte order is detected from `sizeof_hdr`.
//!
//! Read: types u8, i8, u16, i16, u32, i32, f32, f64; `scl_slope` and
//! `scl_inter` (a slope of 0 means none); voxel sizes from `pixdim`; the
//! orientation from the sform when `sform_code > 0`, else from the qform
//! quaternion when `qform_code > 0` (with `qfac` = pixdim[0]), else none. Up
//! to 4-D; higher dimensions must be 1. NIfTI's world frame is RAS; it is
//! turned into volshade's LPS on read and back on write. The two-file
//! `.hdr`/`.img` form is refused with a message.
//!
//! Write: any [`ScalarVolume`], with sform and qform codes 1 when oriented,
//! and the gradient field as a 5-D int16 vector image (intent 1007).
//!
//! Written by hand rather than with the `nifti` crate: the header is 348
//! fixed bytes, the crate brings ndarray and nalgebra, and a reader of our
//! own checks declared sizes against [`Limits`] and the file before it
//! allocates, which the fuzz tests hold it to.

use crate::error::FormatError;
use crate::output::OutputPolicy;
use crate::output::PendingOutput;
use crate::samples::{check_whole, read_block, to_little_endian, Compression};
use crate::scalar_volume::{
    check_spacing, flip_ras_lps, split_direction, Format, Limits, Placement, Rescale, ScalarVolume,
    VoxelType,
};
use crate::slab::{as_part, samples_to_read, SlabChoice};
use crate::source::Store;
use flate2::read::MultiGzDecoder;
use flate2::write::GzEncoder;
use std::io::{Read, Write};
use std::path::Path;
use volshade_core::GradientField;

/// NIfTI datatype code for signed 16-bit integers.
pub const DT_INT16: i16 = 4;
/// NIfTI intent code for a vector per voxel.
pub const NIFTI_INTENT_VECTOR: i16 = 1007;
const HEADER_BYTES: usize = 348;
const VOX_OFFSET: usize = 352;
/// Most bytes of header and extensions before the samples of a `.nii.gz`.
const MAX_EXTENSION_BYTES: u64 = 64 << 20;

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

fn datatype_of(t: VoxelType) -> i16 {
    match t {
        VoxelType::U8 => 2,
        VoxelType::I16 => 4,
        VoxelType::I32 => 8,
        VoxelType::F32 => 16,
        VoxelType::F64 => 64,
        VoxelType::I8 => 256,
        VoxelType::U16 => 512,
        VoxelType::U32 => 768,
    }
}

fn voxel_type_of(code: i16) -> Option<VoxelType> {
    VoxelType::ALL.into_iter().find(|&t| datatype_of(t) == code)
}

/// A field reader over the header bytes in the file's byte order.
struct Fields<'a> {
    h: &'a [u8],
    big: bool,
}

impl Fields<'_> {
    fn i16(&self, at: usize) -> i16 {
        let b = [self.h[at], self.h[at + 1]];
        if self.big {
            i16::from_be_bytes(b)
        } else {
            i16::from_le_bytes(b)
        }
    }
    fn i32(&self, at: usize) -> i32 {
        let b = [self.h[at], self.h[at + 1], self.h[at + 2], self.h[at + 3]];
        if self.big {
            i32::from_be_bytes(b)
        } else {
            i32::from_le_bytes(b)
        }
    }
    fn f32(&self, at: usize) -> f64 {
        f32::from_bits(self.i32(at) as u32) as f64
    }
}

/// A NIfTI-1 vector image (5-D, one time point, a vector of `components`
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
    let compressed = compression_of(path).unwrap_or(false);
    let source = store.open(path)?;
    let header = header_of(&source, path, compressed)?;
    let f = Fields::of(&header, path)?;
    let dim = |k: usize| f.i16(40 + 2 * k);
    if dim(0) != 5 || dim(4) != 1 || !(2..=16).contains(&dim(5)) {
        return Ok(None);
    }
    if (1..=3).any(|k| dim(k) < 1) {
        return Ok(None);
    }
    let text = &header[148..228];
    let end = text.iter().position(|&b| b == 0).unwrap_or(text.len());
    Ok(Some(VectorImage {
        dims: [1, 2, 3].map(|k| dim(k) as usize),
        components: dim(5) as usize,
        voxel_type: voxel_type_of(f.i16(70)),
        spacing: [1, 2, 3].map(|k| f.f32(76 + 4 * k).abs()),
        description: String::from_utf8_lossy(&text[..end])
            .chars()
            .filter(|c| !c.is_control())
            .take(80)
            .collect(),
    }))
}

/// Read a NIfTI-1 file: the header, then the layout and orientation it
/// states, checked, then the samples.
pub fn read(
    store: &Store<'_>,
    path: &Path,
    limits: &Limits,
    slab: Option<&SlabChoice>,
) -> Result<ScalarVolume, FormatError> {
    let compressed = compression_of(path).unwrap_or(false);
    let source = store.open(path)?;
    let header = header_of(&source, path, compressed)?;
    let f = Fields::of(&header, path)?;
    let layout = Layout::of(&f, path)?;
    let compression = if compressed {
        Compression::Gzip
    } else {
        Compression::None
    };
    let (skip, bytes, whole, part) = samples_to_read(
        path,
        limits,
        slab,
        &layout.dims[..4],
        layout.voxel_type,
        compression,
    )?;
    let placement = placement(&f, path)?;
    let offset = layout.vox_offset;
    let mut data = if compressed {
        // Inflate from the start, skip to the samples (extensions at most
        // the file's length: vox_offset is a float, not a licence to inflate
        // gigabytes of padding), read them and check the stream's end.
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
    to_little_endian(&mut data, layout.voxel_type.bytes(), f.big);
    let dims = layout.dims;
    Ok(as_part(
        ScalarVolume {
            notes: Vec::new(),
            dims: [dims[0], dims[1], dims[2]],
            time_points: dims[3],
            spacing: layout.spacing,
            voxel_type: layout.voxel_type,
            data,
            rescale: layout.rescale,
            direction: placement.direction,
            origin: placement.origin,
            oriented: placement.oriented,
            format: Format::Nifti,
            sources: vec![path.to_path_buf()],
            nifti_codes: Some([f.i16(252), f.i16(254)]),
            part: None,
        },
        part,
    ))
}

/// The 348 header bytes, decompressed if need be (no more are inflated).
fn header_of(
    source: &crate::source::Source,
    path: &Path,
    compressed: bool,
) -> Result<Vec<u8>, FormatError> {
    let mut header = Vec::with_capacity(HEADER_BYTES);
    let result = if compressed {
        MultiGzDecoder::new(source.reader_at(0)?)
            .take(HEADER_BYTES as u64)
            .read_to_end(&mut header)
    } else {
        source
            .reader_at(0)?
            .take(HEADER_BYTES as u64)
            .read_to_end(&mut header)
    };
    result.map_err(|e| FormatError::header(path, "gzip stream", e.to_string()))?;
    if header.len() < HEADER_BYTES {
        return Err(FormatError::header(
            path,
            "sizeof_hdr",
            format!(
                "file holds {} bytes; a NIfTI-1 header needs 348",
                header.len()
            ),
        ));
    }
    Ok(header)
}

impl<'a> Fields<'a> {
    /// The header's fields in the byte order `sizeof_hdr` shows, once the
    /// magic says this is a single-file NIfTI-1.
    fn of(header: &'a [u8], path: &Path) -> Result<Self, FormatError> {
        let big = match (
            i32::from_le_bytes(header[0..4].try_into().unwrap()),
            i32::from_be_bytes(header[0..4].try_into().unwrap()),
        ) {
            (348, _) => false,
            (_, 348) => true,
            (v, _) => {
                return Err(FormatError::header(
                    path,
                    "sizeof_hdr",
                    format!("is {v}; NIfTI-1 needs 348"),
                ))
            }
        };
        match &header[344..348] {
            b"n+1\0" => Ok(Fields { h: header, big }),
            b"ni1\0" => Err(FormatError::unsupported(
                path,
                "two-file NIfTI (.hdr/.img); convert it to a single .nii",
            )),
            m => Err(FormatError::header(
                path,
                "magic",
                format!("is {m:?}; expected \"n+1\\0\""),
            )),
        }
    }
}

/// The sample layout the header states.
struct Layout {
    /// `dim[1..=7]`; only the first four may exceed 1.
    dims: [usize; 7],
    voxel_type: VoxelType,
    spacing: [f64; 3],
    vox_offset: u64,
    rescale: Rescale,
}

impl Layout {
    fn of(f: &Fields<'_>, path: &Path) -> Result<Self, FormatError> {
        let ndim = f.i16(40);
        if !(1..=7).contains(&ndim) {
            return Err(FormatError::header(
                path,
                "dim[0]",
                format!("is {ndim}; valid range 1..=7"),
            ));
        }
        let mut dims = [1usize; 7];
        for (k, d) in dims.iter_mut().enumerate().take(ndim as usize) {
            let v = f.i16(42 + 2 * k);
            if v < 1 {
                return Err(FormatError::header(
                    path,
                    "dim",
                    format!("dim[{}] is {v}; each must be at least 1", k + 1),
                ));
            }
            *d = v as usize;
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
        let code = f.i16(70);
        let voxel_type = voxel_type_of(code).ok_or_else(|| {
            FormatError::unsupported(
                path,
                format!("datatype {code} (u8, i8, u16, i16, u32, i32, f32, f64 are read)"),
            )
        })?;
        let bitpix = f.i16(72);
        if bitpix as usize != 8 * voxel_type.bytes() {
            return Err(FormatError::header(
                path,
                "bitpix",
                format!(
                    "is {bitpix}; datatype {code} needs {}",
                    8 * voxel_type.bytes()
                ),
            ));
        }
        let spacing = check_spacing(
            path,
            "pixdim",
            [f.f32(80).abs(), f.f32(84).abs(), f.f32(88).abs()],
        )?;
        let vox_offset = f.f32(108);
        if !(vox_offset.is_finite()
            && vox_offset >= HEADER_BYTES as f64
            && vox_offset.fract() == 0.0)
        {
            return Err(FormatError::header(
                path,
                "vox_offset",
                format!("is {vox_offset}; a whole number ≥ 348"),
            ));
        }
        let (slope, intercept) = (f.f32(112), f.f32(116));
        let rescale = if slope == 0.0 || !slope.is_finite() || !intercept.is_finite() {
            Rescale::IDENTITY
        } else {
            Rescale { slope, intercept }
        };
        Ok(Layout {
            dims,
            voxel_type,
            spacing,
            vox_offset: vox_offset as u64,
            rescale,
        })
    }
}

/// Direction and origin in LPS from the sform, else the qform, and whether
/// either was stated.
fn placement(f: &Fields<'_>, path: &Path) -> Result<Placement, FormatError> {
    let (qform_code, sform_code) = (f.i16(252), f.i16(254));
    let (mut direction, mut origin) = if sform_code > 0 {
        let mut scaled = [[0.0; 3]; 3];
        let mut origin = [0.0; 3];
        for (r, row) in scaled.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = f.f32(280 + 16 * r + 4 * c);
            }
            origin[r] = f.f32(280 + 16 * r + 12);
        }
        (split_direction(path, "srow", scaled)?.0, origin)
    } else if qform_code > 0 {
        let (b, c, d) = (f.f32(256), f.f32(260), f.f32(264));
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let qfac = if f.f32(76) < 0.0 { -1.0 } else { 1.0 };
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
        (
            split_direction(path, "quatern", r)?.0,
            [f.f32(268), f.f32(272), f.f32(276)],
        )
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

/// A little-endian NIfTI-1 header.
struct HeaderSpec<'a> {
    dims: &'a [usize],
    voxel_type: VoxelType,
    spacing: [f64; 3],
    intent: i16,
    rescale: Rescale,
    /// RAS affine rows (spacing-scaled directions and origin), if
    /// oriented, and the sform_code to write with them.
    affine: Option<([[f64; 4]; 3], i16)>,
    description: &'a str,
}

fn header_bytes(spec: &HeaderSpec<'_>) -> Vec<u8> {
    let mut h = vec![0u8; HEADER_BYTES];
    let put_i16 =
        |h: &mut Vec<u8>, at: usize, v: i16| h[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let put_f32 = |h: &mut Vec<u8>, at: usize, v: f64| {
        h[at..at + 4].copy_from_slice(&(v as f32).to_le_bytes())
    };
    h[0..4].copy_from_slice(&(HEADER_BYTES as i32).to_le_bytes());
    put_i16(&mut h, 40, spec.dims.len() as i16);
    for k in 0..7 {
        put_i16(
            &mut h,
            42 + 2 * k,
            spec.dims.get(k).copied().unwrap_or(1) as i16,
        );
    }
    put_i16(&mut h, 68, spec.intent);
    put_i16(&mut h, 70, datatype_of(spec.voxel_type));
    put_i16(&mut h, 72, 8 * spec.voxel_type.bytes() as i16);
    put_f32(&mut h, 76, 1.0);
    for k in 0..3 {
        put_f32(&mut h, 80 + 4 * k, spec.spacing[k]);
    }
    for k in 3..7 {
        put_f32(&mut h, 80 + 4 * k, 1.0);
    }
    put_f32(&mut h, 108, VOX_OFFSET as f64);
    if !spec.rescale.is_identity() {
        put_f32(&mut h, 112, spec.rescale.slope);
        put_f32(&mut h, 116, spec.rescale.intercept);
    }
    h[123] = 2; // xyzt_units: millimetres
    let text = spec.description.as_bytes();
    let n = text.len().min(79);
    h[148..148 + n].copy_from_slice(&text[..n]);
    if let Some((affine, code)) = spec.affine {
        put_i16(&mut h, 254, code);
        for (r, row) in affine.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                put_f32(&mut h, 280 + 16 * r + 4 * c, *v);
            }
        }
    }
    h[344..348].copy_from_slice(b"n+1\0");
    h
}

fn write_file(
    path: &Path,
    policy: &OutputPolicy,
    header: &[u8],
    body: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), FormatError> {
    let compressed = compression_of(path).ok_or_else(|| FormatError::Extension {
        path: path.to_path_buf(),
        expected: ".nii or .nii.gz",
    })?;
    let mut out = PendingOutput::create(path, policy)?;
    let result = (|| -> std::io::Result<()> {
        let mut all = |w: &mut dyn Write| -> std::io::Result<()> {
            w.write_all(header)?;
            w.write_all(&[0u8; VOX_OFFSET - HEADER_BYTES])?;
            body(w)
        };
        if compressed {
            let mut gz = GzEncoder::new(out.writer(), flate2::Compression::fast());
            all(&mut gz)?;
            gz.finish()?;
            Ok(())
        } else {
            all(out.writer())
        }
    })();
    result.map_err(|e| out.error(e))?;
    out.commit()
}

fn check_nifti_dims(path: &Path, dims: &[usize]) -> Result<(), FormatError> {
    for (axis, &n) in dims.iter().enumerate() {
        if n > i16::MAX as usize {
            return Err(FormatError::Unrepresentable {
                path: path.to_path_buf(),
                reason: format!("dimension {axis} is {n}; NIfTI-1 holds at most 32767"),
            });
        }
    }
    Ok(())
}

/// The sform_code to write for an oriented volume: a NIfTI source's own
/// (its sform's, else its qform's), else 1 (scanner anatomical).
pub fn sform_code_of(volume: &ScalarVolume) -> i16 {
    match volume.nifti_codes {
        Some([_, sform]) if sform > 0 => sform,
        Some([qform, _]) if qform > 0 => qform,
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
    let mut dims = volume.dims.to_vec();
    if volume.time_points > 1 {
        dims.push(volume.time_points);
    }
    check_nifti_dims(path, &dims)?;
    let affine = volume.oriented.then(|| {
        let affine = ras_affine(volume.direction, volume.origin, volume.spacing);
        (affine, sform_code_of(volume))
    });
    let header = header_bytes(&HeaderSpec {
        dims: &dims,
        voxel_type: volume.voxel_type,
        spacing: volume.spacing,
        intent: 0,
        rescale: volume.rescale,
        affine,
        description: "volshade convert",
    });
    write_file(path, policy, &header, &mut |w| w.write_all(&volume.data))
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
    check_nifti_dims(path, &dims)?;
    let header = header_bytes(&HeaderSpec {
        dims: &dims,
        voxel_type: VoxelType::I16,
        spacing: field.spacing,
        intent: NIFTI_INTENT_VECTOR,
        rescale: Rescale::IDENTITY,
        affine: geometry
            .map(|(direction, origin, code)| (ras_affine(direction, origin, field.spacing), code)),
        description: &format!("volshade {} gradient (Gx,Gy,Gz)", field.estimator.name()),
    });
    write_file(path, policy, &header, &mut |w| {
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
