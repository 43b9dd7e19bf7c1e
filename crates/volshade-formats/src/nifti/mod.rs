//! NIfTI-1 output (single file, `.nii` or gzip-compressed `.nii.gz`).
//!
//! Layout: the 348-byte header, 4 bytes of empty extension flag, then the
//! voxels at `vox_offset` 352, little-endian, x fastest, then y, z, t and the
//! fifth dimension. A gradient field is written as `dim = [5, nx, ny, nz, 1,
//! 3, 1, 1]`, `int16`, intent `NIFTI_INTENT_VECTOR` (1007): the three
//! components G_x, G_y, G_z one after the other, so nibabel, FSL or ITK read
//! it as a vector image.

use crate::error::FormatError;
use crate::output::PendingOutput;
use flate2::write::GzEncoder;
use flate2::Compression;
use std::io::Write;
use std::path::Path;
use volshade_core::GradientField;

/// NIfTI datatype code for signed 16-bit integers.
pub const DT_INT16: i16 = 4;
/// NIfTI intent code for a vector per voxel.
pub const NIFTI_INTENT_VECTOR: i16 = 1007;
const HEADER_BYTES: usize = 348;
const VOX_OFFSET: usize = 352;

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

/// A NIfTI-1 header for int16 data of the given dimensions (dim[0] = count
/// of `dims`) and voxel spacing.
pub fn header_int16(dims: &[usize], spacing: [f64; 3], intent: i16, description: &str) -> Vec<u8> {
    let mut h = vec![0u8; HEADER_BYTES];
    let put_i16 =
        |h: &mut Vec<u8>, at: usize, v: i16| h[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let put_i32 =
        |h: &mut Vec<u8>, at: usize, v: i32| h[at..at + 4].copy_from_slice(&v.to_le_bytes());
    let put_f32 =
        |h: &mut Vec<u8>, at: usize, v: f32| h[at..at + 4].copy_from_slice(&v.to_le_bytes());
    put_i32(&mut h, 0, HEADER_BYTES as i32); // sizeof_hdr
    put_i16(&mut h, 40, dims.len() as i16); // dim[0]
    for k in 0..7 {
        let d = dims.get(k).copied().unwrap_or(1) as i16;
        put_i16(&mut h, 42 + 2 * k, d);
    }
    put_i16(&mut h, 68, intent); // intent_code
    put_i16(&mut h, 70, DT_INT16); // datatype
    put_i16(&mut h, 72, 16); // bitpix
    put_f32(&mut h, 76, 1.0); // pixdim[0] = qfac
    for k in 0..3 {
        put_f32(&mut h, 80 + 4 * k, spacing[k] as f32);
    }
    for k in 3..7 {
        put_f32(&mut h, 80 + 4 * k, 1.0);
    }
    put_f32(&mut h, 108, VOX_OFFSET as f32); // vox_offset
    put_f32(&mut h, 112, 1.0); // scl_slope
    h[123] = 2; // xyzt_units: millimetres
    let text = description.as_bytes();
    let n = text.len().min(79);
    h[148..148 + n].copy_from_slice(&text[..n]); // descrip
    put_i16(&mut h, 252, 0); // qform_code
    put_i16(&mut h, 254, 1); // sform_code: scanner-less "aligned" affine
                             // srow_x/y/z: a diagonal affine of the spacing.
    put_f32(&mut h, 280, spacing[0] as f32);
    put_f32(&mut h, 280 + 16 + 4, spacing[1] as f32);
    put_f32(&mut h, 280 + 32 + 8, spacing[2] as f32);
    h[344..348].copy_from_slice(b"n+1\0");
    h
}

/// Write the integer gradient field as a 5-D int16 NIfTI-1 vector image.
pub fn write_gradient(path: &Path, field: &GradientField) -> Result<(), FormatError> {
    let compressed = compression_of(path).ok_or_else(|| FormatError::Extension {
        path: path.to_path_buf(),
        expected: ".nii or .nii.gz",
    })?;
    for (axis, &n) in field.dims.iter().enumerate() {
        if n > i16::MAX as usize {
            return Err(FormatError::Unrepresentable {
                path: path.to_path_buf(),
                reason: format!("dimension {axis} is {n}; NIfTI-1 holds at most 32767"),
            });
        }
    }
    let [nx, ny, nz] = field.dims;
    let header = header_int16(
        &[nx, ny, nz, 1, 3],
        field.spacing,
        NIFTI_INTENT_VECTOR,
        &format!("volshade {} gradient (Gx,Gy,Gz)", field.estimator.name()),
    );
    let mut out = PendingOutput::create(path)?;
    let result = (|| -> std::io::Result<()> {
        let body = |w: &mut dyn Write| -> std::io::Result<()> {
            w.write_all(&header)?;
            w.write_all(&[0u8; VOX_OFFSET - HEADER_BYTES])?;
            let mut bytes = Vec::with_capacity(field.components[0].len() * 2);
            for component in &field.components {
                bytes.clear();
                for v in component {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
                w.write_all(&bytes)?;
            }
            Ok(())
        };
        if compressed {
            let mut gz = GzEncoder::new(out.writer(), Compression::fast());
            body(&mut gz)?;
            gz.finish()?;
            Ok(())
        } else {
            body(out.writer())
        }
    })();
    result.map_err(|e| out.error(e))?;
    out.commit()
}

#[cfg(test)]
mod tests {
    use super::*;
    use flate2::read::GzDecoder;
    use std::io::Read;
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
        write_gradient(&path, &field).unwrap();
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
        // Voxel (4, 3, 2)'s components sit one component volume apart.
        let n = 9 * 7 * 5;
        let i = 4 + 9 * (3 + 7 * 2);
        let g = field.at(4, 3, 2);
        for c in 0..3 {
            assert_eq!(i16_at(352 + 2 * (c * n + i)) as i32, g[c]);
        }
        assert!(write_gradient(Path::new("/tmp/x.nrrd"), &field).is_err());
    }
}
