//! The three headers of the NIfTI family, read into one [`Header`] and
//! written from one [`HeaderSpec`].
//!
//! - **Analyze 7.5**: 348 bytes, no magic; always a `.hdr` beside its
//!   `.img`. Its geometry is nibabel's (and SPM's) reading: the x axis
//!   flipped (radiological storage), the origin from SPM's `origin` field
//!   (bytes 253–258, 1-based) when it lies near the volume, else the centre;
//!   the scale from `funused1`/`funused2`, else from the `cal`/`gl` ranges.
//! - **NIfTI-1**: 348 bytes, magic `n+1` (single file) or `ni1` (pair).
//! - **NIfTI-2**: 540 bytes, 64-bit dimensions and double-precision
//!   geometry, magic `n+2` or `ni2` followed by `\r\n\x1a\n`.
//!
//! Byte order is detected from `sizeof_hdr`.

use crate::error::FormatError;
pub use crate::scalar_volume::NiftiVersion;
use crate::scalar_volume::{Rescale, VoxelType};
use std::path::Path;

/// NIfTI datatype codes of the sample types volshade stores.
pub fn datatype_of(t: VoxelType) -> i16 {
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

/// NIfTI's RGB24 datatype: three u8 per voxel.
pub const DT_RGB24: i16 = 128;
/// NIfTI's RGBA32 datatype: four u8 per voxel.
pub const DT_RGBA32: i16 = 2304;

pub fn voxel_type_of(code: i16) -> Option<VoxelType> {
    VoxelType::ALL.into_iter().find(|&t| datatype_of(t) == code)
}

/// The fields volshade uses, from any of the three headers.
#[derive(Clone, Debug)]
pub struct Header {
    pub version: NiftiVersion,
    /// A `.hdr`/`.img` pair (magic `ni1`/`ni2`, or Analyze).
    pub pair: bool,
    pub big_endian: bool,
    /// `dim[0..=7]`.
    pub dim: [i64; 8],
    pub datatype: i16,
    pub bitpix: i16,
    /// `pixdim[0..=7]` (`pixdim[0]` is NIfTI's `qfac`).
    pub pixdim: [f64; 8],
    pub vox_offset: f64,
    pub slope: f64,
    pub intercept: f64,
    pub qform_code: i16,
    pub sform_code: i16,
    /// quatern_b, c, d.
    pub quatern: [f64; 3],
    pub qoffset: [f64; 3],
    pub srow: [[f64; 4]; 3],
    pub description: String,
    /// Analyze: SPM's origin field (1-based voxel of the world origin).
    pub spm_origin: [i16; 3],
    /// Analyze: calibrated and stored ranges, SPM2's fallback scale.
    pub cal: [f64; 2],
    pub gl: [i32; 2],
}

/// A field reader over header bytes in the file's byte order.
struct Fields<'a> {
    h: &'a [u8],
    big: bool,
}

impl Fields<'_> {
    fn bytes<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut b: [u8; N] = self.h[at..at + N].try_into().expect("N bytes");
        if self.big {
            b.reverse();
        }
        b
    }
    fn i16(&self, at: usize) -> i16 {
        i16::from_le_bytes(self.bytes(at))
    }
    fn i32(&self, at: usize) -> i32 {
        i32::from_le_bytes(self.bytes(at))
    }
    fn i64(&self, at: usize) -> i64 {
        i64::from_le_bytes(self.bytes(at))
    }
    fn f32(&self, at: usize) -> f64 {
        f32::from_le_bytes(self.bytes(at)) as f64
    }
    fn f64(&self, at: usize) -> f64 {
        f64::from_le_bytes(self.bytes(at))
    }
    fn text(&self, at: usize, n: usize) -> String {
        let t = &self.h[at..at + n];
        let end = t.iter().position(|&b| b == 0).unwrap_or(n);
        String::from_utf8_lossy(&t[..end])
            .chars()
            .filter(|c| !c.is_control())
            .take(80)
            .collect()
    }
}

/// The header's version and byte order from its first four bytes
/// (`sizeof_hdr`), or the error naming the valid values.
pub fn sizeof_hdr(first: &[u8], path: &Path) -> Result<(usize, bool), FormatError> {
    let b: [u8; 4] = first[..4].try_into().expect("four bytes");
    match (i32::from_le_bytes(b), i32::from_be_bytes(b)) {
        (v @ (348 | 540), _) => Ok((v as usize, false)),
        (_, v @ (348 | 540)) => Ok((v as usize, true)),
        (v, _) => Err(FormatError::header(
            path,
            "sizeof_hdr",
            format!("is {v}; NIfTI-1 and Analyze need 348, NIfTI-2 540"),
        )),
    }
}

const NIFTI2_MAGIC_TAIL: &[u8; 4] = b"\r\n\x1a\n";

impl Header {
    /// Parse `h` (at least `sizeof_hdr` bytes, as [`sizeof_hdr`] gave).
    /// `pair` is whether the file is a `.hdr` (else `.nii`): the magic must
    /// agree.
    pub fn parse(h: &[u8], path: &Path, pair: bool) -> Result<Header, FormatError> {
        let (size, big) = sizeof_hdr(h, path)?;
        let f = Fields { h, big };
        let magic_error = |m: &[u8], expected: &str| {
            FormatError::header(
                path,
                "magic",
                format!("is {:?}; {expected}", String::from_utf8_lossy(m)),
            )
        };
        if size == 540 {
            let magic = &h[4..12];
            let single = match &magic[..4] {
                b"n+2\0" => true,
                b"ni2\0" => false,
                _ => {
                    return Err(magic_error(
                        &magic[..4],
                        "a NIfTI-2 header holds \"n+2\" or \"ni2\"",
                    ))
                }
            };
            if &magic[4..8] != NIFTI2_MAGIC_TAIL {
                return Err(FormatError::header(
                    path,
                    "magic",
                    "lacks NIfTI-2's \\r\\n\\x1a\\n after n+2/ni2 (the file was transferred as text)",
                ));
            }
            check_pairing(path, pair, single, "n+2", "ni2")?;
            let mut dim = [0i64; 8];
            for (k, d) in dim.iter_mut().enumerate() {
                *d = f.i64(16 + 8 * k);
            }
            let mut pixdim = [0f64; 8];
            for (k, p) in pixdim.iter_mut().enumerate() {
                *p = f.f64(104 + 8 * k);
            }
            let mut srow = [[0f64; 4]; 3];
            for (r, row) in srow.iter_mut().enumerate() {
                for (c, v) in row.iter_mut().enumerate() {
                    *v = f.f64(400 + 32 * r + 8 * c);
                }
            }
            let code = |at| f.i32(at).clamp(i16::MIN as i32, i16::MAX as i32) as i16;
            return Ok(Header {
                version: NiftiVersion::Two,
                pair: !single,
                big_endian: big,
                dim,
                datatype: f.i16(12),
                bitpix: f.i16(14),
                pixdim,
                vox_offset: f.i64(168) as f64,
                slope: f.f64(176),
                intercept: f.f64(184),
                qform_code: code(344),
                sform_code: code(348),
                quatern: [f.f64(352), f.f64(360), f.f64(368)],
                qoffset: [f.f64(376), f.f64(384), f.f64(392)],
                srow,
                description: f.text(240, 80),
                spm_origin: [0; 3],
                cal: [f.f64(200), f.f64(192)],
                gl: [0, 0],
            });
        }
        let magic = &h[344..348];
        let version = match magic {
            b"n+1\0" => {
                check_pairing(path, pair, true, "n+1", "ni1")?;
                NiftiVersion::One
            }
            b"ni1\0" => {
                check_pairing(path, pair, false, "n+1", "ni1")?;
                NiftiVersion::One
            }
            _ if pair => NiftiVersion::Analyze,
            m => {
                return Err(magic_error(
                    m,
                    "a .nii holds \"n+1\" (an Analyze 7.5 header is a .hdr beside its .img)",
                ))
            }
        };
        let mut dim = [0i64; 8];
        for (k, d) in dim.iter_mut().enumerate() {
            *d = f.i16(40 + 2 * k) as i64;
        }
        let mut pixdim = [0f64; 8];
        for (k, p) in pixdim.iter_mut().enumerate() {
            *p = f.f32(76 + 4 * k);
        }
        let analyze = version == NiftiVersion::Analyze;
        let mut srow = [[0f64; 4]; 3];
        if !analyze {
            for (r, row) in srow.iter_mut().enumerate() {
                for (c, v) in row.iter_mut().enumerate() {
                    *v = f.f32(280 + 16 * r + 4 * c);
                }
            }
        }
        let nifti = |v: i16| if analyze { 0 } else { v };
        Ok(Header {
            version,
            pair: version == NiftiVersion::Analyze || magic == b"ni1\0",
            big_endian: big,
            dim,
            datatype: f.i16(70),
            bitpix: f.i16(72),
            pixdim,
            vox_offset: f.f32(108),
            slope: f.f32(112),
            intercept: f.f32(116),
            qform_code: nifti(f.i16(252)),
            sform_code: nifti(f.i16(254)),
            quatern: if analyze {
                [0.0; 3]
            } else {
                [f.f32(256), f.f32(260), f.f32(264)]
            },
            qoffset: if analyze {
                [0.0; 3]
            } else {
                [f.f32(268), f.f32(272), f.f32(276)]
            },
            srow,
            description: f.text(148, 80),
            spm_origin: if analyze {
                [f.i16(253), f.i16(255), f.i16(257)]
            } else {
                [0; 3]
            },
            cal: [f.f32(128), f.f32(124)],
            gl: [f.i32(144), f.i32(140)],
        })
    }

    /// The scale: NIfTI's `scl_slope`/`scl_inter` (a slope of 0 or not
    /// finite means none); Analyze's as SPM2 reads it.
    pub fn rescale(&self) -> Rescale {
        let (slope, intercept) = (self.slope, self.intercept);
        if slope.is_finite() && slope != 0.0 {
            let intercept = if intercept.is_finite() {
                intercept
            } else {
                0.0
            };
            return Rescale { slope, intercept };
        }
        if self.version == NiftiVersion::Analyze {
            let stored = self.gl[1] as f64 - self.gl[0] as f64;
            let calibrated = self.cal[1] - self.cal[0];
            if stored != 0.0 && calibrated != 0.0 && calibrated.is_finite() {
                let slope = calibrated / stored;
                return Rescale {
                    slope,
                    intercept: self.cal[0] - slope * self.gl[0] as f64,
                };
            }
        }
        Rescale::IDENTITY
    }
}

fn check_pairing(
    path: &Path,
    pair: bool,
    single: bool,
    single_magic: &str,
    pair_magic: &str,
) -> Result<(), FormatError> {
    match (pair, single) {
        (true, true) => Err(FormatError::header(
            path,
            "magic",
            format!("is \"{single_magic}\" (a single .nii file) but the file is a .hdr; name it .nii"),
        )),
        (false, false) => Err(FormatError::header(
            path,
            "magic",
            format!("is \"{pair_magic}\" (a .hdr/.img pair) but the file is a .nii; name it .hdr beside its .img"),
        )),
        _ => Ok(()),
    }
}

/// A little-endian header to write.
pub struct HeaderSpec<'a> {
    pub version: NiftiVersion,
    pub pair: bool,
    pub dims: &'a [usize],
    pub voxel_type: VoxelType,
    pub spacing: [f64; 3],
    pub intent: i16,
    pub rescale: Rescale,
    /// RAS affine rows (spacing-scaled directions and origin), if
    /// oriented, and the sform_code to write with them.
    pub affine: Option<([[f64; 4]; 3], i16)>,
    pub description: &'a str,
    /// Where the samples start (0 in a pair's `.img`).
    pub vox_offset: usize,
    /// RGB24 (three u8 a voxel) rather than `voxel_type`.
    pub rgb: bool,
}

impl HeaderSpec<'_> {
    fn datatype_and_bits(&self) -> (i16, i16) {
        match self.rgb {
            true => (DT_RGB24, 24),
            false => (
                datatype_of(self.voxel_type),
                8 * self.voxel_type.bytes() as i16,
            ),
        }
    }
}

/// The header's bytes (NIfTI-1 or NIfTI-2; volshade writes no Analyze).
pub fn header_bytes(spec: &HeaderSpec<'_>) -> Vec<u8> {
    match spec.version {
        NiftiVersion::Two => nifti2_bytes(spec),
        _ => nifti1_bytes(spec),
    }
}

fn nifti1_bytes(spec: &HeaderSpec<'_>) -> Vec<u8> {
    let mut h = vec![0u8; 348];
    let put_i16 =
        |h: &mut Vec<u8>, at: usize, v: i16| h[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let put_f32 = |h: &mut Vec<u8>, at: usize, v: f64| {
        h[at..at + 4].copy_from_slice(&(v as f32).to_le_bytes())
    };
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    put_i16(&mut h, 40, spec.dims.len() as i16);
    for k in 0..7 {
        put_i16(
            &mut h,
            42 + 2 * k,
            spec.dims.get(k).copied().unwrap_or(1) as i16,
        );
    }
    put_i16(&mut h, 68, spec.intent);
    let (datatype, bits) = spec.datatype_and_bits();
    put_i16(&mut h, 70, datatype);
    put_i16(&mut h, 72, bits);
    put_f32(&mut h, 76, 1.0);
    for k in 0..3 {
        put_f32(&mut h, 80 + 4 * k, spec.spacing[k]);
    }
    for k in 3..7 {
        put_f32(&mut h, 80 + 4 * k, 1.0);
    }
    put_f32(&mut h, 108, spec.vox_offset as f64);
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
    h[344..348].copy_from_slice(if spec.pair { b"ni1\0" } else { b"n+1\0" });
    h
}

fn nifti2_bytes(spec: &HeaderSpec<'_>) -> Vec<u8> {
    let mut h = vec![0u8; 540];
    let put = |h: &mut Vec<u8>, at: usize, b: &[u8]| h[at..at + b.len()].copy_from_slice(b);
    put(&mut h, 0, &540i32.to_le_bytes());
    put(&mut h, 4, if spec.pair { b"ni2\0" } else { b"n+2\0" });
    put(&mut h, 8, NIFTI2_MAGIC_TAIL);
    put(&mut h, 12, &datatype_of(spec.voxel_type).to_le_bytes());
    put(
        &mut h,
        14,
        &(8 * spec.voxel_type.bytes() as i16).to_le_bytes(),
    );
    put(&mut h, 16, &(spec.dims.len() as i64).to_le_bytes());
    for k in 0..7 {
        let d = spec.dims.get(k).copied().unwrap_or(1) as i64;
        put(&mut h, 24 + 8 * k, &d.to_le_bytes());
    }
    put(&mut h, 104, &1f64.to_le_bytes());
    for k in 0..7 {
        let v = if k < 3 { spec.spacing[k] } else { 1.0 };
        put(&mut h, 112 + 8 * k, &v.to_le_bytes());
    }
    put(&mut h, 168, &(spec.vox_offset as i64).to_le_bytes());
    if !spec.rescale.is_identity() {
        put(&mut h, 176, &spec.rescale.slope.to_le_bytes());
        put(&mut h, 184, &spec.rescale.intercept.to_le_bytes());
    }
    let text = spec.description.as_bytes();
    let n = text.len().min(79);
    put(&mut h, 240, &text[..n]);
    if let Some((affine, code)) = spec.affine {
        put(&mut h, 348, &(code as i32).to_le_bytes());
        for (r, row) in affine.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                put(&mut h, 400 + 32 * r + 8 * c, &v.to_le_bytes());
            }
        }
    }
    put(&mut h, 500, &2i32.to_le_bytes()); // xyzt_units: millimetres
    put(&mut h, 504, &(spec.intent as i32).to_le_bytes());
    h
}
