//! DICOM: a directory of single-slice files, a single file, or a multi-frame file.
//!
//! Parsing is our own bounded reader (`data_set`): the element structure is
//! walked with every declared length checked against the bytes that remain,
//! and values are views into the file, so a hostile header cannot make it
//! allocate. (dicom-rs was used first; fuzzing found four files of under
//! 8 KB on which it allocated gigabytes by declared length before failing.)
//! volshade takes from each file: Rows, Columns, NumberOfFrames, BitsAllocated (8 or
//! 16, or 32), PixelRepresentation, SamplesPerPixel (must be 1),
//! RescaleSlope/RescaleIntercept, PixelSpacing, ImagePositionPatient,
//! ImageOrientationPatient, InstanceNumber, SliceThickness,
//! SpacingBetweenSlices, FrameTime and the pixel data.
//!
//! Transfer syntaxes read: implicit VR little endian, explicit VR little
//! endian, deflated explicit VR little endian and explicit VR big endian.
//! Compressed pixel data (JPEG, JPEG-LS, JPEG 2000, RLE) is refused with the
//! syntax named.
//!
//! A series is sorted by the position of each slice along the slice normal
//! (row direction × column direction), falling back to InstanceNumber; the
//! slice spacing is the median gap between positions, else
//! SpacingBetweenSlices, else SliceThickness. A multi-frame file with a
//! FrameTime is a time series of one slice (a cine); without one its frames
//! are slices.

mod data_set;

use crate::error::FormatError;
use crate::scalar_volume::{Format, Limits, Rescale, ScalarVolume, VoxelType, IDENTITY_DIRECTION};
use data_set::{
    meta_group, numbers, text_values, top_level, unsigned_short, Element, PIXEL_DATA, READ_SYNTAXES,
};
use std::io::Read;
use std::path::{Path, PathBuf};

fn syntax_name(uid: &str) -> &'static str {
    match uid {
        "1.2.840.10008.1.2.4.50" => "JPEG baseline",
        "1.2.840.10008.1.2.4.51" => "JPEG extended",
        "1.2.840.10008.1.2.4.57" | "1.2.840.10008.1.2.4.70" => "JPEG lossless",
        "1.2.840.10008.1.2.4.80" | "1.2.840.10008.1.2.4.81" => "JPEG-LS",
        "1.2.840.10008.1.2.4.90" | "1.2.840.10008.1.2.4.91" => "JPEG 2000",
        "1.2.840.10008.1.2.5" => "RLE lossless",
        _ => "not a syntax volshade reads",
    }
}

/// Whether a file starts like DICOM Part 10 (128-byte preamble, then "DICM").
pub fn is_dicom_file(path: &Path) -> bool {
    let mut head = [0u8; 132];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head[128..132] == b"DICM"
}

/// One file's image.
struct Slice {
    path: PathBuf,
    rows: usize,
    columns: usize,
    frames: usize,
    voxel_type: VoxelType,
    rescale: Rescale,
    pixel_spacing: Option<[f64; 2]>,
    position: Option<[f64; 3]>,
    orientation: Option<[f64; 6]>,
    instance: Option<i64>,
    slice_thickness: Option<f64>,
    spacing_between: Option<f64>,
    frame_time: Option<f64>,
    /// Little-endian samples, all frames.
    pixels: Vec<u8>,
}

fn read_slice(path: &Path, limits: &Limits) -> Result<Slice, FormatError> {
    let size = std::fs::metadata(path)
        .map_err(|e| FormatError::read(path, e))?
        .len();
    if size > limits.max_bytes + (64 << 20) {
        return Err(FormatError::header(
            path,
            "file size",
            format!(
                "{size} bytes is more than the limit of {}",
                limits.max_bytes
            ),
        ));
    }
    let file = std::fs::read(path).map_err(|e| FormatError::read(path, e))?;
    let data_set_error = |reason: String| FormatError::header(path, "DICOM data set", reason);
    let (syntax, start) = meta_group(&file).map_err(data_set_error)?;
    let Some(&(_, _, encoding)) = READ_SYNTAXES.iter().find(|(uid, _, _)| *uid == syntax) else {
        return Err(FormatError::unsupported(
            path,
            format!(
                "transfer syntax {syntax} ({}); volshade reads {}",
                syntax_name(&syntax),
                READ_SYNTAXES.map(|(_, name, _)| name).join(", ")
            ),
        ));
    };
    let inflated;
    let data: &[u8] = if encoding.deflated {
        let mut out = Vec::new();
        flate2::read::DeflateDecoder::new(&file[start..])
            .take(limits.max_bytes + (64 << 20))
            .read_to_end(&mut out)
            .map_err(|e| data_set_error(format!("deflated data set: {e}")))?;
        inflated = out;
        &inflated
    } else {
        &file[start..]
    };
    let elements = top_level(data, encoding).map_err(data_set_error)?;
    let find = |group: u16, element: u16| -> Option<&Element<'_>> {
        elements.iter().find(|e| e.tag == (group, element))
    };
    let big = encoding.big_endian;
    let us = |group, element, field: &'static str| -> Result<Option<u16>, FormatError> {
        match find(group, element) {
            None => Ok(None),
            Some(e) => unsigned_short(e.value, big)
                .map(Some)
                .ok_or_else(|| FormatError::header(path, field, "is not a 16-bit value")),
        }
    };
    let num =
        |group, element, n: usize, field: &'static str| -> Result<Option<Vec<f64>>, FormatError> {
            match find(group, element) {
                None => Ok(None),
                Some(e) if e.value.is_empty() => Ok(None),
                Some(e) => match numbers(e.value) {
                    Some(v) if v.len() == n => Ok(Some(v)),
                    _ => Err(FormatError::header(
                        path,
                        field,
                        format!("'{}' is not {n} number(s)", text_values(e.value).join("\\")),
                    )),
                },
            }
        };
    let require = |v: Option<u16>, field: &'static str| {
        v.ok_or_else(|| FormatError::header(path, field, "is missing"))
    };
    let rows = require(us(0x0028, 0x0010, "Rows")?, "Rows")? as usize;
    let columns = require(us(0x0028, 0x0011, "Columns")?, "Columns")? as usize;
    let frames = num(0x0028, 0x0008, 1, "NumberOfFrames")?.map_or(1.0, |v| v[0]);
    if !(1.0..=65535.0).contains(&frames) || frames.fract() != 0.0 {
        return Err(FormatError::header(
            path,
            "NumberOfFrames",
            format!("is {frames}; 1..=65535"),
        ));
    }
    let frames = frames as usize;
    let samples = us(0x0028, 0x0002, "SamplesPerPixel")?.unwrap_or(1);
    if samples != 1 {
        return Err(FormatError::unsupported(
            path,
            format!("SamplesPerPixel {samples} (greyscale images only)"),
        ));
    }
    let bits = require(us(0x0028, 0x0100, "BitsAllocated")?, "BitsAllocated")?;
    let signed = us(0x0028, 0x0103, "PixelRepresentation")?.unwrap_or(0) == 1;
    let voxel_type = match (bits, signed) {
        (8, false) => VoxelType::U8,
        (8, true) => VoxelType::I8,
        (16, false) => VoxelType::U16,
        (16, true) => VoxelType::I16,
        (32, false) => VoxelType::U32,
        (32, true) => VoxelType::I32,
        _ => {
            return Err(FormatError::unsupported(
                path,
                format!("BitsAllocated {bits}"),
            ))
        }
    };
    for (v, field) in [(rows, "Rows"), (columns, "Columns")] {
        if v < 1 {
            return Err(FormatError::header(
                path,
                field,
                format!("is {v}; at least 1"),
            ));
        }
    }
    let bytes = limits.check(path, &[columns, rows, frames], voxel_type)?;
    let pixel_data = elements
        .iter()
        .find(|e| e.tag == PIXEL_DATA)
        .ok_or_else(|| FormatError::header(path, "PixelData", "is missing"))?;
    if pixel_data.undefined_length {
        return Err(FormatError::unsupported(
            path,
            "encapsulated (compressed) pixel data",
        ));
    }
    if pixel_data.value.len() < bytes {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: bytes as u64,
            found: pixel_data.value.len() as u64,
        });
    }
    let mut pixels = pixel_data.value[..bytes].to_vec();
    crate::samples::to_little_endian(&mut pixels, voxel_type.bytes(), big);
    let slope = num(0x0028, 0x1053, 1, "RescaleSlope")?.map_or(1.0, |v| v[0]);
    let intercept = num(0x0028, 0x1052, 1, "RescaleIntercept")?.map_or(0.0, |v| v[0]);
    let rescale = if slope == 0.0 {
        Rescale::IDENTITY
    } else {
        Rescale { slope, intercept }
    };
    let positive = |v: Option<Vec<f64>>| v.map(|v| v[0]).filter(|x| *x > 0.0);
    let instance = num(0x0020, 0x0013, 1, "InstanceNumber")?.map(|v| v[0] as i64);
    Ok(Slice {
        path: path.to_path_buf(),
        rows,
        columns,
        frames,
        voxel_type,
        rescale,
        pixel_spacing: num(0x0028, 0x0030, 2, "PixelSpacing")?
            .map(|v| [v[0], v[1]])
            .filter(|s| s[0] > 0.0 && s[1] > 0.0),
        position: num(0x0020, 0x0032, 3, "ImagePositionPatient")?.map(|v| [v[0], v[1], v[2]]),
        orientation: num(0x0020, 0x0037, 6, "ImageOrientationPatient")?
            .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]),
        instance,
        slice_thickness: positive(num(0x0018, 0x0050, 1, "SliceThickness")?),
        spacing_between: positive(num(0x0018, 0x0088, 1, "SpacingBetweenSlices")?),
        frame_time: positive(num(0x0018, 0x1063, 1, "FrameTime")?),
        pixels,
    })
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Read a DICOM file or a directory holding one series.
pub fn read(path: &Path, limits: &Limits) -> Result<ScalarVolume, FormatError> {
    let mut slices = if path.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| FormatError::read(path, e))?
            .filter_map(|entry| entry.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && is_dicom_file(p))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(FormatError::header(
                path,
                "directory",
                "holds no DICOM files (none starts with the DICM preamble)",
            ));
        }
        let mut slices = Vec::with_capacity(files.len());
        let mut total = 0u64;
        for file in &files {
            let slice = read_slice(file, limits)?;
            total += slice.pixels.len() as u64;
            if total > limits.max_bytes {
                return Err(FormatError::header(
                    path,
                    "directory",
                    format!("the series holds more than {} bytes", limits.max_bytes),
                ));
            }
            slices.push(slice);
        }
        slices
    } else {
        vec![read_slice(path, limits)?]
    };
    let (rows, columns, voxel_type) = (slices[0].rows, slices[0].columns, slices[0].voxel_type);
    for s in &slices {
        if (s.rows, s.columns, s.voxel_type) != (rows, columns, voxel_type) {
            return Err(FormatError::header(
                &s.path,
                "Rows/Columns/BitsAllocated",
                format!(
                    "{}×{} {} differs from the series' {columns}×{rows} {}",
                    s.columns,
                    s.rows,
                    s.voxel_type.name(),
                    voxel_type.name()
                ),
            ));
        }
        if s.frames > 1 && slices.len() > 1 {
            return Err(FormatError::unsupported(
                &s.path,
                "a series of multi-frame files",
            ));
        }
    }
    let row_column = slices[0]
        .orientation
        .map(|o| ([o[0], o[1], o[2]], [o[3], o[4], o[5]]));
    let normal = row_column.map(|(r, c)| cross(r, c));

    // Sort slices along the normal, else by instance number.
    if slices.len() > 1 {
        let key = |s: &Slice| -> Option<f64> {
            Some(s.position?.iter().zip(normal?).map(|(p, n)| p * n).sum())
        };
        if slices.iter().all(|s| key(s).is_some()) {
            slices.sort_by(|a, b| {
                key(a)
                    .expect("checked")
                    .total_cmp(&key(b).expect("checked"))
            });
            for w in slices.windows(2) {
                if (key(&w[1]).expect("checked") - key(&w[0]).expect("checked")).abs() < 1e-6 {
                    return Err(FormatError::header(
                        &w[1].path,
                        "ImagePositionPatient",
                        format!("is the same as {}'s", w[0].path.display()),
                    ));
                }
            }
        } else {
            slices.sort_by_key(|s| s.instance.unwrap_or(i64::MAX));
        }
    }
    let first = &slices[0];
    let [sx, sy] = first
        .pixel_spacing
        .map(|[row, column]| [column, row])
        .unwrap_or([1.0, 1.0]);
    let gaps: Vec<f64> = match normal {
        Some(n) if slices.len() > 1 && slices.iter().all(|s| s.position.is_some()) => slices
            .windows(2)
            .map(|w| {
                let (a, b) = (
                    w[0].position.expect("checked"),
                    w[1].position.expect("checked"),
                );
                (0..3).map(|k| (b[k] - a[k]) * n[k]).sum::<f64>().abs()
            })
            .collect(),
        _ => Vec::new(),
    };
    let sz = if !gaps.is_empty() {
        let mut g = gaps.clone();
        g.sort_by(f64::total_cmp);
        g[g.len() / 2]
    } else {
        first
            .spacing_between
            .or(first.slice_thickness)
            .unwrap_or(1.0)
    };
    let cine = slices.len() == 1 && first.frames > 1 && first.frame_time.is_some();
    let depth = if cine { 1 } else { slices.len() * first.frames };
    let time_points = if cine { first.frames } else { 1 };
    limits.check(path, &[columns, rows, depth, time_points], voxel_type)?;

    let common = slices.iter().all(|s| s.rescale == first.rescale);
    let (data, voxel_type, rescale) = if common {
        let mut data = Vec::with_capacity(slices.iter().map(|s| s.pixels.len()).sum());
        for s in &slices {
            data.extend_from_slice(&s.pixels);
        }
        (data, voxel_type, first.rescale)
    } else {
        // Slices rescaled differently: store physical values as f32.
        let mut data = Vec::new();
        for s in &slices {
            for b in s.pixels.chunks_exact(voxel_type.bytes()) {
                let v = s.rescale.slope * voxel_type.decode_le(b) + s.rescale.intercept;
                data.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
        (data, VoxelType::F32, Rescale::IDENTITY)
    };
    let (direction, oriented) = match (row_column, normal) {
        (Some((r, c)), Some(n)) => (
            [[r[0], c[0], n[0]], [r[1], c[1], n[1]], [r[2], c[2], n[2]]],
            true,
        ),
        _ => (IDENTITY_DIRECTION, false),
    };
    Ok(ScalarVolume {
        dims: [columns, rows, depth],
        time_points,
        spacing: [sx, sy, sz],
        voxel_type,
        data,
        rescale,
        direction,
        origin: slices[0].position.unwrap_or([0.0; 3]),
        oriented,
        format: Format::Dicom,
    })
}
