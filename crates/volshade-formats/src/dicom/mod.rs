//! DICOM: a directory of single-slice files, a single file, or a multi-frame file.
//!
//! Parsing is dicom-rs (`dicom-object`): DICOM's value representations,
//! sequences and transfer syntaxes are too many corners to own. volshade
//! takes from each file: Rows, Columns, NumberOfFrames, BitsAllocated (8 or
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

use crate::error::FormatError;
use crate::scalar_volume::{Format, Limits, Rescale, ScalarVolume, VoxelType, IDENTITY_DIRECTION};
use dicom_core::value::PrimitiveValue;
use dicom_dictionary_std::tags;
use dicom_object::file::OddLengthStrategy;
use dicom_object::{DefaultDicomObject, OpenFileOptions};
use std::path::{Path, PathBuf};

const READ_SYNTAXES: [(&str, &str); 4] = [
    ("1.2.840.10008.1.2", "implicit VR little endian"),
    ("1.2.840.10008.1.2.1", "explicit VR little endian"),
    (
        "1.2.840.10008.1.2.1.99",
        "deflated explicit VR little endian",
    ),
    ("1.2.840.10008.1.2.2", "explicit VR big endian"),
];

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
    use std::io::Read;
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

fn header_error(path: &Path, field: &'static str, e: impl std::fmt::Display) -> FormatError {
    FormatError::header(path, field, e.to_string())
}

/// Find the native (uncompressed) pixel data element in the file's bytes:
/// the tag (7FE0,0010), then for explicit VR "OB" or "OW", two reserved
/// bytes and a 32-bit length, for implicit VR the length alone. The first
/// match whose length covers `expected` bytes within the file wins.
fn locate_pixel_data(
    bytes: &[u8],
    big_endian: bool,
    explicit: bool,
    expected: usize,
) -> Option<&[u8]> {
    let tag: [u8; 4] = if big_endian {
        [0x7F, 0xE0, 0x00, 0x10]
    } else {
        [0xE0, 0x7F, 0x10, 0x00]
    };
    let mut start = 132;
    while start + 12 <= bytes.len() {
        let at = start + bytes[start..].windows(4).position(|w| w == tag)?;
        let (length_at, data_at) = if explicit {
            let vr = bytes.get(at + 4..at + 6)?;
            if vr != b"OW" && vr != b"OB" {
                start = at + 1;
                continue;
            }
            (at + 8, at + 12)
        } else {
            (at + 4, at + 8)
        };
        let l: [u8; 4] = bytes.get(length_at..length_at + 4)?.try_into().ok()?;
        let length = if big_endian {
            u32::from_be_bytes(l)
        } else {
            u32::from_le_bytes(l)
        } as usize;
        if length != u32::MAX as usize && length >= expected && data_at + expected <= bytes.len() {
            return Some(&bytes[data_at..data_at + expected]);
        }
        start = at + 1;
    }
    None
}

/// The value representations of DICOM PS3.5.
const KNOWN_VRS: [&[u8; 2]; 34] = [
    b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FL", b"FD", b"IS", b"LO", b"LT", b"OB",
    b"OD", b"OF", b"OL", b"OV", b"OW", b"PN", b"SH", b"SL", b"SQ", b"SS", b"ST", b"SV", b"TM",
    b"UC", b"UI", b"UL", b"UN", b"UR", b"US", b"UT", b"UV",
];

/// A pre-pass over the element structure before dicom-rs parses it: every
/// declared length must fit in what remains of the file (recursing into
/// sequences and items, at most 16 deep). dicom-rs allocates a value by its
/// declared length, so a hostile 4 GB length in a 1 KB file would otherwise
/// cost seconds and gigabytes before failing. Stops at the pixel data.
fn check_lengths(bytes: &[u8]) -> Result<(), String> {
    struct Walk<'a> {
        b: &'a [u8],
        explicit: bool,
        big: bool,
    }
    impl Walk<'_> {
        fn u16(&self, at: usize) -> Option<u16> {
            let v: [u8; 2] = self.b.get(at..at + 2)?.try_into().ok()?;
            Some(if self.big {
                u16::from_be_bytes(v)
            } else {
                u16::from_le_bytes(v)
            })
        }
        fn u32(&self, at: usize) -> Option<u32> {
            let v: [u8; 4] = self.b.get(at..at + 4)?.try_into().ok()?;
            Some(if self.big {
                u32::from_be_bytes(v)
            } else {
                u32::from_le_bytes(v)
            })
        }
        /// Walk elements from `pos` to `end` (or to a delimiter when `end`
        /// is None); returns the position after the last one.
        fn elements(
            &self,
            mut pos: usize,
            end: Option<usize>,
            depth: u32,
            top: bool,
        ) -> Result<usize, String> {
            if depth > 16 {
                return Err("sequences nested deeper than 16".into());
            }
            let limit = end.unwrap_or(self.b.len());
            while pos < limit {
                let start = pos;
                let bad = move |what: &str| format!("element at byte {start}: {what}");
                let group = self.u16(pos).ok_or_else(|| bad("cut short"))?;
                let element = self.u16(pos + 2).ok_or_else(|| bad("cut short"))?;
                // dicom-rs stops reading at the pixel data (or any later
                // tag), but only after decoding that element's header; so
                // the header is checked like any other before stopping.
                let stop_here = top && (group, element) >= (0x7FE0, 0x0010);
                if group == 0xFFFE {
                    let length = self.u32(pos + 4).ok_or_else(|| bad("cut short"))?;
                    pos += 8;
                    match element {
                        0xE00D | 0xE0DD if end.is_none() => return Ok(pos),
                        0xE000 if length == u32::MAX => {
                            pos = self.elements(pos, None, depth + 1, false)?
                        }
                        0xE000 => {
                            let stop = pos
                                .checked_add(length as usize)
                                .filter(|&s| s <= limit)
                                .ok_or_else(|| bad("item longer than the file"))?;
                            self.elements(pos, Some(stop), depth + 1, false)?;
                            pos = stop;
                        }
                        _ => return Err(bad("unexpected delimiter")),
                    }
                    continue;
                }
                let (length, header, sequence) = if self.explicit {
                    let vr = self
                        .b
                        .get(pos + 4..pos + 6)
                        .ok_or_else(|| bad("cut short"))?;
                    if !KNOWN_VRS.iter().any(|k| &k[..] == vr) {
                        return Err(bad(&format!("unknown value representation {vr:?}")));
                    }
                    if matches!(
                        vr,
                        b"OB"
                            | b"OW"
                            | b"OF"
                            | b"OD"
                            | b"OL"
                            | b"OV"
                            | b"SQ"
                            | b"UC"
                            | b"UR"
                            | b"UT"
                            | b"UN"
                            | b"SV"
                            | b"UV"
                    ) {
                        (
                            self.u32(pos + 8).ok_or_else(|| bad("cut short"))?,
                            12,
                            vr == b"SQ" || vr == b"UN",
                        )
                    } else {
                        (
                            self.u16(pos + 6).ok_or_else(|| bad("cut short"))? as u32,
                            8,
                            false,
                        )
                    }
                } else {
                    (self.u32(pos + 4).ok_or_else(|| bad("cut short"))?, 8, true)
                };
                if length != u32::MAX && length % 2 == 1 {
                    // DICOM lengths are even; dicom-rs would read an odd-length
                    // binary value short by a byte and lose its place.
                    return Err(bad(&format!("odd length {length}")));
                }
                pos += header;
                if stop_here {
                    let fits = length == u32::MAX
                        || pos
                            .checked_add(length as usize)
                            .is_some_and(|end| end <= limit);
                    return if fits {
                        Ok(start)
                    } else {
                        Err(bad(&format!(
                            "declares {length} bytes, more than the file holds"
                        )))
                    };
                }
                if length == u32::MAX {
                    if !sequence {
                        return Err(bad("undefined length outside a sequence"));
                    }
                    pos = self.elements(pos, None, depth + 1, false)?;
                } else {
                    pos = pos
                        .checked_add(length as usize)
                        .filter(|&p| p <= limit)
                        .ok_or_else(|| {
                            bad(&format!(
                                "declares {length} bytes, more than the file holds"
                            ))
                        })?;
                }
            }
            if end.is_none() && pos >= limit && !top {
                return Err("a sequence has no delimiter".into());
            }
            Ok(pos)
        }
    }
    if bytes.len() < 132 || &bytes[128..132] != b"DICM" {
        return Err("no DICM preamble".into());
    }
    // The file meta group: explicit VR little endian, group 0002, its
    // extent given by the group length element (0002,0000) that opens it.
    let meta = Walk {
        b: bytes,
        explicit: true,
        big: false,
    };
    if (meta.u16(132), meta.u16(134), bytes.get(136..138))
        != (Some(0x0002), Some(0x0000), Some(&b"UL"[..]))
        || meta.u16(138) != Some(4)
    {
        return Err("the file meta group does not open with its group length (0002,0000)".into());
    }
    let group_length = meta.u32(140).ok_or("meta group cut short")? as usize;
    let meta_end = 144usize
        .checked_add(group_length)
        .filter(|&e| e <= bytes.len())
        .ok_or("the meta group is longer than the file")?;
    let mut pos = 144;
    let mut syntax = String::new();
    while pos < meta_end {
        let (group, element) = (
            meta.u16(pos).ok_or("meta group cut short")?,
            meta.u16(pos + 2).ok_or("meta group cut short")?,
        );
        if group != 0x0002 {
            return Err(format!(
                "meta element at byte {pos} is in group {group:04X}, not 0002"
            ));
        }
        let vr = bytes.get(pos + 4..pos + 6).ok_or("meta group cut short")?;
        if !KNOWN_VRS.iter().any(|k| &k[..] == vr) {
            return Err(format!(
                "meta element at byte {pos}: unknown value representation {vr:?}"
            ));
        }
        let (length, header) = if matches!(
            vr,
            b"OB"
                | b"OW"
                | b"UN"
                | b"UT"
                | b"SQ"
                | b"UC"
                | b"UR"
                | b"OD"
                | b"OF"
                | b"OL"
                | b"OV"
                | b"SV"
                | b"UV"
        ) {
            (
                meta.u32(pos + 8).ok_or("meta group cut short")? as usize,
                12,
            )
        } else {
            (meta.u16(pos + 6).ok_or("meta group cut short")? as usize, 8)
        };
        let value_end = (pos + header)
            .checked_add(length)
            .filter(|&e| e <= meta_end)
            .ok_or("a meta element is longer than the meta group")?;
        if element == 0x0010 {
            syntax = String::from_utf8_lossy(&bytes[pos + header..value_end])
                .trim_end_matches(['\0', ' '])
                .to_string();
        }
        pos = value_end;
    }
    if syntax == "1.2.840.10008.1.2.1.99" {
        return Ok(()); // deflated: the data set is checked by dicom-rs as it inflates
    }
    let walk = Walk {
        b: bytes,
        explicit: syntax != "1.2.840.10008.1.2",
        big: syntax == "1.2.840.10008.1.2.2",
    };
    walk.elements(pos, None, 0, true).map(|_| ())
}

fn read_slice(path: &Path, limits: &Limits) -> Result<Slice, FormatError> {
    // Read the header up to the pixel data with dicom-rs; the pixel data is
    // then taken from the file's bytes. This also reads files whose pixel
    // data is followed by padding that is not a data element (seen in the
    // wild: megabytes of zeros), which a full parse refuses.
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
    check_lengths(&file).map_err(|reason| FormatError::header(path, "DICOM data set", reason))?;
    let probe: DefaultDicomObject = OpenFileOptions::new()
        .odd_length_strategy(OddLengthStrategy::Fail)
        .read_until(tags::PIXEL_DATA)
        .open_file(path)
        .map_err(|e| FormatError::header(path, "DICOM data set", e.to_string()))?;
    let syntax = probe
        .meta()
        .transfer_syntax()
        .trim_end_matches(['\0', ' '])
        .to_string();
    let deflated = syntax == "1.2.840.10008.1.2.1.99";
    let obj = if deflated {
        OpenFileOptions::new()
            .open_file(path)
            .map_err(|e| FormatError::header(path, "DICOM data set", e.to_string()))?
    } else {
        probe
    };
    if !READ_SYNTAXES.iter().any(|(uid, _)| *uid == syntax) {
        return Err(FormatError::unsupported(
            path,
            format!(
                "transfer syntax {syntax} ({}); volshade reads {}",
                syntax_name(&syntax),
                READ_SYNTAXES.map(|(_, n)| n).join(", ")
            ),
        ));
    }
    let element = |tag| obj.element_opt(tag).ok().flatten();
    let int = |tag, field: &'static str| -> Result<Option<i64>, FormatError> {
        match element(tag) {
            None => Ok(None),
            Some(e) => e
                .to_int::<i64>()
                .map(Some)
                .map_err(|err| header_error(path, field, err)),
        }
    };
    let floats = |tag, field: &'static str| -> Result<Option<Vec<f64>>, FormatError> {
        match element(tag) {
            None => Ok(None),
            Some(e) => e
                .to_multi_float64()
                .map(Some)
                .map_err(|err| header_error(path, field, err)),
        }
    };
    let require = |v: Option<i64>, field: &'static str| {
        v.ok_or_else(|| FormatError::header(path, field, "is missing"))
    };
    let rows = require(int(tags::ROWS, "Rows")?, "Rows")?;
    let columns = require(int(tags::COLUMNS, "Columns")?, "Columns")?;
    let frames = int(tags::NUMBER_OF_FRAMES, "NumberOfFrames")?.unwrap_or(1);
    let samples = int(tags::SAMPLES_PER_PIXEL, "SamplesPerPixel")?.unwrap_or(1);
    if samples != 1 {
        return Err(FormatError::unsupported(
            path,
            format!("SamplesPerPixel {samples} (greyscale images only)"),
        ));
    }
    let bits = require(int(tags::BITS_ALLOCATED, "BitsAllocated")?, "BitsAllocated")?;
    let signed = int(tags::PIXEL_REPRESENTATION, "PixelRepresentation")?.unwrap_or(0) == 1;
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
    for (v, field) in [
        (rows, "Rows"),
        (columns, "Columns"),
        (frames, "NumberOfFrames"),
    ] {
        if v < 1 {
            return Err(FormatError::header(
                path,
                field,
                format!("is {v}; at least 1"),
            ));
        }
    }
    let (rows, columns, frames) = (rows as usize, columns as usize, frames as usize);
    let bytes = limits.check(path, &[columns, rows, frames], voxel_type)?;
    let mut pixels: Vec<u8> = if deflated {
        let pixel_element = element(tags::PIXEL_DATA)
            .ok_or_else(|| FormatError::header(path, "PixelData", "is missing"))?;
        match pixel_element.value().primitive() {
            Some(PrimitiveValue::U8(v)) => v.to_vec(),
            Some(PrimitiveValue::U16(v)) => v.iter().flat_map(|s| s.to_le_bytes()).collect(),
            Some(PrimitiveValue::I16(v)) => v.iter().flat_map(|s| s.to_le_bytes()).collect(),
            Some(_) => pixel_element
                .to_bytes()
                .map_err(|e| header_error(path, "PixelData", e))?
                .to_vec(),
            None => {
                return Err(FormatError::unsupported(
                    path,
                    "encapsulated (compressed) pixel data",
                ))
            }
        }
    } else {
        let big_endian = syntax == "1.2.840.10008.1.2.2";
        let explicit = syntax != "1.2.840.10008.1.2";
        let mut found = locate_pixel_data(&file, big_endian, explicit, bytes)
            .ok_or_else(|| FormatError::Truncated {
                path: path.to_path_buf(),
                expected: bytes as u64,
                found: 0,
            })?
            .to_vec();
        crate::samples::to_little_endian(&mut found, voxel_type.bytes(), big_endian);
        found
    };
    if pixels.len() < bytes {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: bytes as u64,
            found: pixels.len() as u64,
        });
    }
    pixels.truncate(bytes);
    let slope = floats(tags::RESCALE_SLOPE, "RescaleSlope")?
        .and_then(|v| v.first().copied())
        .unwrap_or(1.0);
    let intercept = floats(tags::RESCALE_INTERCEPT, "RescaleIntercept")?
        .and_then(|v| v.first().copied())
        .unwrap_or(0.0);
    let rescale = if slope == 0.0 || !slope.is_finite() || !intercept.is_finite() {
        Rescale::IDENTITY
    } else {
        Rescale { slope, intercept }
    };
    let triple = |v: Option<Vec<f64>>,
                  n: usize,
                  field: &'static str|
     -> Result<Option<Vec<f64>>, FormatError> {
        match v {
            Some(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(Some(v)),
            Some(_) => Err(FormatError::header(
                path,
                field,
                format!("needs {n} numbers"),
            )),
            None => Ok(None),
        }
    };
    let pixel_spacing = triple(
        floats(tags::PIXEL_SPACING, "PixelSpacing")?,
        2,
        "PixelSpacing",
    )?
    .map(|v| [v[0], v[1]]);
    let position = triple(
        floats(tags::IMAGE_POSITION_PATIENT, "ImagePositionPatient")?,
        3,
        "ImagePositionPatient",
    )?
    .map(|v| [v[0], v[1], v[2]]);
    let orientation = triple(
        floats(tags::IMAGE_ORIENTATION_PATIENT, "ImageOrientationPatient")?,
        6,
        "ImageOrientationPatient",
    )?
    .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]);
    let first = |tag, field| -> Result<Option<f64>, FormatError> {
        Ok(floats(tag, field)?
            .and_then(|v| v.first().copied())
            .filter(|v| v.is_finite() && *v > 0.0))
    };
    Ok(Slice {
        path: path.to_path_buf(),
        rows,
        columns,
        frames,
        voxel_type,
        rescale,
        pixel_spacing,
        position,
        orientation,
        instance: int(tags::INSTANCE_NUMBER, "InstanceNumber")?,
        slice_thickness: first(tags::SLICE_THICKNESS, "SliceThickness")?,
        spacing_between: first(tags::SPACING_BETWEEN_SLICES, "SpacingBetweenSlices")?,
        frame_time: first(tags::FRAME_TIME, "FrameTime")?,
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
