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
//! SpacingBetweenSlices, FrameTime, SeriesInstanceUID, SeriesNumber,
//! SeriesDescription and the pixel data.
//!
//! **Bounded reading.** A file is never read whole. At most
//! [`MAX_METADATA_BYTES`] of it (or, deflated, of its inflated data set) are
//! parsed for the elements before the pixel data; the pixel data's declared
//! length is checked against the file, and only the samples the image needs
//! (Rows × Columns × frames, checked against the limits first) are read or
//! inflated. Padding after them is never touched, and a deflate bomb stops
//! at the metadata bound or at the image's size.
//!
//! Transfer syntaxes read: implicit VR little endian, explicit VR little
//! endian, deflated explicit VR little endian and explicit VR big endian;
//! and compressed pixel data (`encapsulated`): JPEG baseline, extended and
//! lossless, JPEG 2000, RLE lossless, and JPEG-LS with the `jpeg-ls`
//! feature.
//!
//! **Series.** A directory may hold several series (SeriesInstanceUID): one
//! is read per volume. With several and no choice, the error lists them
//! (number, UID, description, size) and `--series N|UID` picks one.
//!
//! A series is sorted by the position of each slice along the slice normal
//! (row direction × column direction), falling back to InstanceNumber; the
//! slice spacing is the median gap between positions, else
//! SpacingBetweenSlices, else SliceThickness. **Irregular gaps are refused**
//! with the gap named (a gap more than 5 % or 0.2 mm from the median: a
//! missing slice, or two stacks in one series; positions rounded to 0.1 mm
//! stay within it), rather than silently given
//! the median spacing; resampling onto a regular grid is left to tools made
//! for it. A multi-frame file with a FrameTime is a time series of one slice
//! (a cine); without one its frames are slices.

mod data_set;
mod encapsulated;
mod pixels;

use crate::error::FormatError;
use crate::scalar_volume::{Format, Limits, Rescale, ScalarVolume, VoxelType, IDENTITY_DIRECTION};
use crate::source::{Source, SourceReader, Store};
use data_set::{
    meta_group, numbers, text_values, top_level, unsigned_short, Element, PIXEL_DATA, READ_SYNTAXES,
};
use encapsulated::ENCAPSULATED_SYNTAXES;
use pixels::{Photometric, PixelLayout};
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

/// Most bytes of a data set (inflated, if deflated) parsed for the
/// elements before the pixel data.
pub const MAX_METADATA_BYTES: u64 = 64 << 20;

/// Whether a file starts like DICOM Part 10 (128-byte preamble, then
/// "DICM"), or like a data set with neither (its first element in group
/// 0x0008).
pub fn is_dicom(source: &Source<'_>) -> bool {
    source.prefix(132).is_ok_and(|head| {
        (head.len() == 132 && &head[128..132] == b"DICM")
            || data_set::bare_data_set(&head).is_some()
    })
}

/// Which series of a directory to read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SeriesChoice {
    /// The N-th series as listed (1-based, in order of SeriesNumber, then UID).
    Number(usize),
    /// The series with this SeriesInstanceUID.
    Uid(String),
}

impl SeriesChoice {
    /// Parse `N` (1-based) or a UID.
    pub fn parse(text: &str) -> Result<Self, String> {
        let text = text.trim();
        if text.is_empty() {
            return Err("expected a series number N (1, 2, ...) or a SeriesInstanceUID".into());
        }
        match text.parse::<usize>() {
            Ok(0) => Err("series numbers start at 1".into()),
            Ok(n) => Ok(SeriesChoice::Number(n)),
            Err(_) if text.chars().all(|c| c.is_ascii_digit() || c == '.') => {
                Ok(SeriesChoice::Uid(text.to_string()))
            }
            Err(_) => Err(format!(
                "'{text}' is neither a series number nor a UID (digits and dots)"
            )),
        }
    }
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
    series_uid: String,
    series_number: Option<i64>,
    series_description: String,
    /// Little-endian samples, all frames (a colour image's luminance).
    pixels: Vec<u8>,
    /// A colour image's RGB, interleaved per pixel, in `voxel_type`.
    colour: Option<Vec<u8>>,
}

/// The header fields of one file, and where its pixel data is.
struct SliceHeader {
    slice: Slice,
    /// Bytes of samples the image needs.
    bytes: usize,
    /// Where the pixel data's value starts in the data set (encapsulated:
    /// its first item).
    pixel_offset: usize,
    /// BitsStored (0 if absent).
    bits_stored: u32,
    layout: PixelLayout,
    /// The pixel data is OW.
    words: bool,
}

impl SliceHeader {
    /// The slice with its stored samples (little-endian, or a decoder's
    /// output) turned into the volume's.
    fn finish(self, stored: Vec<u8>, decoded: bool) -> Slice {
        let mut slice = self.slice;
        let (pixels, colour) = self.layout.unpack(stored, decoded);
        slice.pixels = pixels;
        slice.colour = colour;
        slice
    }
}

/// A deflated data set, inflated only as far as it is needed.
struct Inflating<'s> {
    decoder: flate2::read::DeflateDecoder<SourceReader<'s>>,
    bytes: Vec<u8>,
    ended: bool,
}

impl Inflating<'_> {
    /// Inflate until `n` bytes are held or the stream ends.
    fn fill_to(&mut self, path: &Path, n: usize) -> Result<(), FormatError> {
        if self.bytes.len() >= n || self.ended {
            return Ok(());
        }
        let want = (n - self.bytes.len()) as u64;
        let got = (&mut self.decoder)
            .take(want)
            .read_to_end(&mut self.bytes)
            .map_err(|e| {
                FormatError::header(path, "DICOM data set", format!("deflated data set: {e}"))
            })?;
        if (got as u64) < want {
            self.ended = true;
        }
        Ok(())
    }
}

fn read_slice(store: &Store<'_>, path: &Path, limits: &Limits) -> Result<Slice, FormatError> {
    let source = store.open(path)?;
    let data_set_error = |reason: String| FormatError::header(path, "DICOM data set", reason);
    let prefix = source.prefix(MAX_METADATA_BYTES)?;
    let cut = (prefix.len() as u64) < source.len();
    let (syntax, start) = meta_group(&prefix).map_err(data_set_error)?;
    let codec = ENCAPSULATED_SYNTAXES
        .iter()
        .find(|(uid, _, _)| *uid == syntax)
        .map(|&(_, _, codec)| codec);
    let encoding = match READ_SYNTAXES.iter().find(|(uid, _, _)| *uid == syntax) {
        Some(&(_, _, encoding)) => encoding,
        // Encapsulated pixel data comes in an explicit VR little endian data set.
        None if codec.is_some() => READ_SYNTAXES[1].2,
        None => {
            return Err(FormatError::unsupported(
                path,
                format!(
                    "transfer syntax {syntax} ({}); volshade reads {}, and {}",
                    syntax_name(&syntax),
                    READ_SYNTAXES.map(|(_, name, _)| name).join(", "),
                    ENCAPSULATED_SYNTAXES.map(|(_, name, _)| name).join(", ")
                ),
            ))
        }
    };
    let metadata_error = |e: String, cut: bool| {
        if cut {
            data_set_error(format!(
                "{e} (only the first {MAX_METADATA_BYTES} bytes are read for the elements before the pixel data)"
            ))
        } else {
            data_set_error(e)
        }
    };
    if !encoding.deflated {
        let data_set = &prefix[start..];
        // A data set written in implicit VR under a meta group that says
        // explicit (as some writers do, and pydicom reads): its first
        // element shows it.
        let implicit = READ_SYNTAXES[0].2;
        let encoding = match top_level(data_set, encoding) {
            Err(_)
                if encoding.explicit_vr
                    && !encoding.big_endian
                    && top_level(data_set, implicit).is_ok() =>
            {
                implicit
            }
            _ => encoding,
        };
        let elements = top_level(data_set, encoding).map_err(|e| metadata_error(e, cut))?;
        let header = slice_header(path, &elements, encoding, codec, limits)?;
        drop(elements);
        let at = header.pixel_offset;
        if let Some(codec) = codec {
            let shape = encapsulated::FrameShape {
                rows: header.slice.rows,
                columns: header.slice.columns,
                voxel_type: header.slice.voxel_type,
                bits_stored: header.bits_stored,
                samples: header.layout.samples,
                ybr: matches!(
                    header.layout.photometric,
                    Photometric::YbrFull | Photometric::YbrFull422
                ),
            };
            let decoded = encapsulated::read_frames(
                &source,
                path,
                (start + at) as u64,
                codec,
                header.slice.frames,
                shape,
                limits.max_bytes,
            )?;
            return Ok(header.finish(decoded, true));
        }
        let mut stored = if at + header.bytes <= data_set.len() {
            data_set[at..at + header.bytes].to_vec()
        } else {
            source.read_exact_at((start + at) as u64, header.bytes)?
        };
        to_little_endian(
            &mut stored,
            &header.layout,
            encoding.big_endian,
            header.words,
        );
        return Ok(header.finish(stored, false));
    }
    // Deflated: inflate in doubling steps until the elements up to the
    // pixel data parse, then just the samples.
    let mut inflating = Inflating {
        decoder: flate2::read::DeflateDecoder::new(source.reader_at(start as u64)?),
        bytes: Vec::new(),
        ended: false,
    };
    let mut step = 1usize << 16;
    let header = loop {
        inflating.fill_to(path, step)?;
        match top_level(&inflating.bytes, encoding) {
            Ok(elements) if elements.iter().any(|e| e.tag == PIXEL_DATA) => {
                break slice_header(path, &elements, encoding, None, limits)?
            }
            result => {
                if inflating.ended || step as u64 >= MAX_METADATA_BYTES {
                    let e = match result {
                        Err(e) => e,
                        Ok(_) => "no pixel data".into(),
                    };
                    return Err(metadata_error(e, !inflating.ended));
                }
                step = (step * 2).min(MAX_METADATA_BYTES as usize);
            }
        }
    };
    let end = header.pixel_offset + header.bytes;
    inflating.fill_to(path, end)?;
    if inflating.bytes.len() < end {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: header.bytes as u64,
            found: inflating.bytes.len().saturating_sub(header.pixel_offset) as u64,
        });
    }
    let mut stored = inflating.bytes[header.pixel_offset..end].to_vec();
    to_little_endian(
        &mut stored,
        &header.layout,
        encoding.big_endian,
        header.words,
    );
    Ok(header.finish(stored, false))
}

/// Stored samples in little-endian order: 1- and 8-bit data in a
/// big-endian data set as OW come with their bytes swapped in 16-bit words.
fn to_little_endian(stored: &mut [u8], layout: &PixelLayout, big_endian: bool, words: bool) {
    if layout.bits_allocated <= 8 {
        if big_endian && words {
            for pair in stored.chunks_exact_mut(2) {
                pair.swap(0, 1);
            }
        }
        return;
    }
    crate::samples::to_little_endian(stored, layout.voxel_type.bytes(), big_endian);
}

/// The fields volshade takes from a file's elements; the pixels are read
/// by the caller.
fn slice_header(
    path: &Path,
    elements: &[Element<'_>],
    encoding: data_set::Encoding,
    codec: Option<encapsulated::Codec>,
    limits: &Limits,
) -> Result<SliceHeader, FormatError> {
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
    let text = |group, element| -> String {
        find(group, element)
            .map(|e| text_values(e.value).join("\\"))
            .unwrap_or_default()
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
    if samples != 1 && samples != 3 {
        return Err(FormatError::unsupported(
            path,
            format!("SamplesPerPixel {samples} (1, or 3 for colour, are read)"),
        ));
    }
    let samples = samples as usize;
    let photometric = Photometric::parse(&text(0x0028, 0x0004), samples)
        .map_err(|what| FormatError::unsupported(path, what))?;
    let planar = us(0x0028, 0x0006, "PlanarConfiguration")?.unwrap_or(0) == 1;
    let bits = require(us(0x0028, 0x0100, "BitsAllocated")?, "BitsAllocated")?;
    let signed = us(0x0028, 0x0103, "PixelRepresentation")?.unwrap_or(0) == 1;
    let voxel_type = match (bits, signed) {
        (1, false) if samples == 1 && codec.is_none() => VoxelType::U8,
        (8, false) => VoxelType::U8,
        (8, true) if samples == 1 => VoxelType::I8,
        (16, false) => VoxelType::U16,
        (16, true) if samples == 1 => VoxelType::I16,
        (32, false) => VoxelType::U32,
        (32, true) if samples == 1 => VoxelType::I32,
        _ => {
            return Err(FormatError::unsupported(
                path,
                format!(
                    "BitsAllocated {bits}{}{} (8, 16 and 32 are read; 1 uncompressed, greyscale)",
                    if signed { " signed" } else { "" },
                    if samples == 3 { " colour" } else { "" }
                ),
            ))
        }
    };
    if codec.is_none()
        && bits != 8
        && matches!(photometric, Photometric::YbrFull | Photometric::YbrFull422)
    {
        return Err(FormatError::unsupported(
            path,
            format!("{photometric:?} with BitsAllocated {bits} (8 bits are read)"),
        ));
    }
    if codec.is_none() && photometric == Photometric::YbrFull422 && columns % 2 == 1 {
        return Err(FormatError::header(
            path,
            "Columns",
            format!("is {columns}; YBR_FULL_422 pairs pixels, so its rows have an even width"),
        ));
    }
    if codec.is_none() && photometric == Photometric::YbrReversibleOrIrreversible {
        return Err(FormatError::header(
            path,
            "PhotometricInterpretation",
            "YBR_RCT/YBR_ICT belong to JPEG 2000, not to uncompressed pixel data",
        ));
    }
    for (v, field) in [(rows, "Rows"), (columns, "Columns")] {
        if v < 1 {
            return Err(FormatError::header(
                path,
                field,
                format!("is {v}; at least 1"),
            ));
        }
    }
    limits.check(path, &[columns, rows, frames, samples], voxel_type)?;
    let layout = PixelLayout {
        rows,
        columns,
        frames,
        samples,
        photometric,
        planar,
        bits_allocated: bits,
        voxel_type,
    };
    let pixel_data = elements
        .iter()
        .find(|e| e.tag == PIXEL_DATA)
        .ok_or_else(|| FormatError::header(path, "PixelData", "is missing"))?;
    let mut bytes = layout.stored_bytes();
    if big && pixel_data.words && bits <= 8 {
        // Swapped in 16-bit words: the last sample's partner is the padding.
        bytes = bytes.div_ceil(2) * 2;
    }
    match (pixel_data.undefined_length, codec) {
        (true, None) => {
            return Err(FormatError::unsupported(
                path,
                "encapsulated (compressed) pixel data under an uncompressed transfer syntax",
            ))
        }
        (false, Some(codec)) => {
            return Err(FormatError::header(
                path,
                "PixelData",
                format!(
                    "is not encapsulated, though the transfer syntax compresses it ({codec:?})"
                ),
            ))
        }
        _ => {}
    }
    if codec.is_none() && (pixel_data.length as usize) < bytes {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: bytes as u64,
            found: pixel_data.length as u64,
        });
    }
    let slope = num(0x0028, 0x1053, 1, "RescaleSlope")?.map_or(1.0, |v| v[0]);
    let intercept = num(0x0028, 0x1052, 1, "RescaleIntercept")?.map_or(0.0, |v| v[0]);
    let mut rescale = if slope == 0.0 {
        Rescale::IDENTITY
    } else {
        Rescale { slope, intercept }
    };
    if bits == 1 {
        // Unpacked to 0 and 255: physical values stay the stored 0 and 1.
        rescale.slope /= 255.0;
    }
    let positive = |v: Option<Vec<f64>>| v.map(|v| v[0]).filter(|x| *x > 0.0);
    let instance = num(0x0020, 0x0013, 1, "InstanceNumber")?.map(|v| v[0] as i64);
    let orientation = match num(0x0020, 0x0037, 6, "ImageOrientationPatient")? {
        None => None,
        Some(v) => Some(unit_orientation(
            path,
            [v[0], v[1], v[2], v[3], v[4], v[5]],
        )?),
    };
    Ok(SliceHeader {
        slice: Slice {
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
            orientation,
            instance,
            slice_thickness: positive(num(0x0018, 0x0050, 1, "SliceThickness")?),
            spacing_between: positive(num(0x0018, 0x0088, 1, "SpacingBetweenSlices")?),
            frame_time: positive(num(0x0018, 0x1063, 1, "FrameTime")?),
            series_uid: text(0x0020, 0x000E),
            series_number: num(0x0020, 0x0011, 1, "SeriesNumber")
                .ok()
                .flatten()
                .map(|v| v[0] as i64),
            series_description: text(0x0008, 0x103E),
            pixels: Vec::new(),
            colour: None,
        },
        bytes,
        pixel_offset: pixel_data.offset,
        bits_stored: us(0x0028, 0x0101, "BitsStored")?.map_or(0, u32::from),
        layout,
        words: pixel_data.words,
    })
}

/// ImageOrientationPatient as two unit vectors at (nearly) right angles.
fn unit_orientation(path: &Path, o: [f64; 6]) -> Result<[f64; 6], FormatError> {
    let bad = |why: &str| {
        FormatError::header(
            path,
            "ImageOrientationPatient",
            format!(
                "{}\\{}\\{}\\{}\\{}\\{} {why}",
                o[0], o[1], o[2], o[3], o[4], o[5]
            ),
        )
    };
    let mut out = o;
    for half in [0, 3] {
        let l = (o[half].powi(2) + o[half + 1].powi(2) + o[half + 2].powi(2)).sqrt();
        if !(l.is_finite() && l > 1e-6) {
            return Err(bad("has a zero direction; it must be two unit vectors"));
        }
        for k in 0..3 {
            out[half + k] = o[half + k] / l;
        }
    }
    let n = cross([out[0], out[1], out[2]], [out[3], out[4], out[5]]);
    if (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() < 1e-3 {
        return Err(bad("has parallel row and column directions"));
    }
    Ok(out)
}

/// One series of a directory's slices: the only one, or the one chosen.
fn pick_series(
    dir: &Path,
    slices: Vec<Slice>,
    choice: Option<&SeriesChoice>,
) -> Result<Vec<Slice>, FormatError> {
    // Series in a stable order: SeriesNumber, then UID.
    let mut series: Vec<(Option<i64>, String)> = Vec::new();
    for s in &slices {
        let key = (s.series_number, s.series_uid.clone());
        if !series.iter().any(|k| k.1 == key.1) {
            series.push(key);
        }
    }
    series.sort_by(|a, b| (a.0.unwrap_or(i64::MAX), &a.1).cmp(&(b.0.unwrap_or(i64::MAX), &b.1)));
    let listing = || {
        series
            .iter()
            .enumerate()
            .map(|(k, (number, uid))| {
                let members: Vec<&Slice> = slices.iter().filter(|s| &s.series_uid == uid).collect();
                let first = members[0];
                format!(
                    "{}) series {} UID {} '{}' {}×{}×{}",
                    k + 1,
                    number.map_or("?".to_string(), |n| n.to_string()),
                    if uid.is_empty() { "(none)" } else { uid },
                    first.series_description,
                    first.columns,
                    first.rows,
                    members.iter().map(|s| s.frames).sum::<usize>()
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let uid = match choice {
        None if series.len() == 1 => series[0].1.clone(),
        None => {
            return Err(FormatError::header(
                dir,
                "series",
                format!(
                    "the directory holds {} series; pick one with --series N or --series UID: {}",
                    series.len(),
                    listing()
                ),
            ))
        }
        Some(SeriesChoice::Number(n)) => match series.get(n - 1) {
            Some(s) => s.1.clone(),
            None => {
                return Err(FormatError::header(
                    dir,
                    "series",
                    format!(
                        "--series {n}: the directory holds {} series: {}",
                        series.len(),
                        listing()
                    ),
                ))
            }
        },
        Some(SeriesChoice::Uid(u)) => match series.iter().find(|s| &s.1 == u) {
            Some(s) => s.1.clone(),
            None => {
                return Err(FormatError::header(
                    dir,
                    "series",
                    format!("--series {u}: no series has that UID: {}", listing()),
                ))
            }
        },
    };
    Ok(slices.into_iter().filter(|s| s.series_uid == uid).collect())
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Read a DICOM file or a directory holding one series.
/// Read a DICOM file, or one series of a directory (`series` picks it
/// when there are several).
pub fn read(
    store: &Store<'_>,
    path: &Path,
    limits: &Limits,
    series: Option<&SeriesChoice>,
) -> Result<ScalarVolume, FormatError> {
    let mut slices = read_slices(store, path, limits, series)?;
    let (rows, columns, voxel_type) = check_series(&slices)?;
    let row_column = slices[0]
        .orientation
        .map(|o| ([o[0], o[1], o[2]], [o[3], o[4], o[5]]));
    let normal = row_column.map(|(r, c)| cross(r, c));
    sort_slices(&mut slices, normal)?;
    let first = &slices[0];
    let [sx, sy] = first
        .pixel_spacing
        .map(|[row, column]| [column, row])
        .unwrap_or([1.0, 1.0]);
    let mut notes = Vec::new();
    if first.pixel_spacing.is_none() {
        notes.push("states no PixelSpacing (0028,0030): its pixels are taken as 1 mm".to_string());
    }
    let sz = slice_gap(&slices, normal)?;
    let cine = slices.len() == 1 && first.frames > 1 && first.frame_time.is_some();
    let depth = if cine { 1 } else { slices.len() * first.frames };
    let time_points = if cine { first.frames } else { 1 };
    limits.check(path, &[columns, rows, depth, time_points], voxel_type)?;
    let (data, voxel_type, rescale) = stack(&slices, voxel_type);
    let colour = slices[0].colour.is_some().then(|| {
        let mut rgb = Vec::with_capacity(3 * data.len());
        for s in &slices {
            rgb.extend_from_slice(s.colour.as_deref().unwrap_or_default());
        }
        rgb
    });
    if colour.is_some() {
        notes.push(
            "a colour image: surfaces, MIP and the gradient use its luminance (ITU-R BT.601); a composite shows its colours, opaque as the transfer function makes its luminance"
                .to_string(),
        );
    }
    let (direction, oriented) = match (row_column, normal) {
        (Some((r, c)), Some(n)) => (
            [[r[0], c[0], n[0]], [r[1], c[1], n[1]], [r[2], c[2], n[2]]],
            true,
        ),
        _ => (IDENTITY_DIRECTION, false),
    };
    Ok(ScalarVolume {
        notes,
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
        sources: slices.iter().map(|s| s.path.clone()).collect(),
        nifti: None,
        colour,
        part: None,
    })
}

/// The file's one slice, or a folder's slices of the chosen series, the
/// folder's pixel bytes bounded by the limit as they are read.
fn read_slices(
    store: &Store<'_>,
    path: &Path,
    limits: &Limits,
    series: Option<&SeriesChoice>,
) -> Result<Vec<Slice>, FormatError> {
    if !store.is_dir(path) {
        return Ok(vec![read_slice(store, path, limits)?]);
    }
    let mut files = Vec::new();
    for file in store.list_dir(path)? {
        if store.open(&file).is_ok_and(|s| is_dicom(&s)) {
            files.push(file);
        }
    }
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
        let slice = read_slice(store, file, limits)?;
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
    pick_series(path, slices, series)
}

/// The rows, columns and sample type every slice shares; a series of
/// multi-frame files is refused.
fn check_series(slices: &[Slice]) -> Result<(usize, usize, VoxelType), FormatError> {
    let (rows, columns, voxel_type) = (slices[0].rows, slices[0].columns, slices[0].voxel_type);
    for s in slices {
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
    Ok((rows, columns, voxel_type))
}

/// Sort slices along the normal, else by instance number; two slices at
/// one position are refused.
fn sort_slices(slices: &mut [Slice], normal: Option<[f64; 3]>) -> Result<(), FormatError> {
    if slices.len() < 2 {
        return Ok(());
    }
    let key = |s: &Slice| -> Option<f64> {
        Some(s.position?.iter().zip(normal?).map(|(p, n)| p * n).sum())
    };
    if !slices.iter().all(|s| key(s).is_some()) {
        slices.sort_by_key(|s| s.instance.unwrap_or(i64::MAX));
        return Ok(());
    }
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
    Ok(())
}

/// The distance between slices: the median gap along the normal, which
/// every gap must match; else the header's spacing or thickness.
fn slice_gap(slices: &[Slice], normal: Option<[f64; 3]>) -> Result<f64, FormatError> {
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
    if gaps.is_empty() {
        let first = &slices[0];
        return Ok(first
            .spacing_between
            .or(first.slice_thickness)
            .unwrap_or(1.0));
    }
    let mut g = gaps.clone();
    g.sort_by(f64::total_cmp);
    let median = g[g.len() / 2];
    // Positions are often stored rounded to 0.1 mm: jitter of that order is
    // not a gap.
    let tolerance = (0.05 * median).max(0.2);
    if let Some(k) = gaps.iter().position(|gap| (gap - median).abs() > tolerance) {
        return Err(FormatError::header(
            &slices[k + 1].path,
            "ImagePositionPatient",
            format!(
                "the gap from {} is {:.4} mm, the series' others {:.4} mm: the slices are not evenly spaced (a missing slice?); volshade reads regular grids only",
                slices[k].path.display(),
                gaps[k],
                median
            ),
        ));
    }
    Ok(median)
}

/// The slices' samples one after another; slices rescaled differently are
/// stored as physical values in f32.
fn stack(slices: &[Slice], voxel_type: VoxelType) -> (Vec<u8>, VoxelType, Rescale) {
    let first = &slices[0];
    if slices.iter().all(|s| s.rescale == first.rescale) {
        let mut data = Vec::with_capacity(slices.iter().map(|s| s.pixels.len()).sum());
        for s in slices {
            data.extend_from_slice(&s.pixels);
        }
        return (data, voxel_type, first.rescale);
    }
    let mut data = Vec::new();
    for s in slices {
        for b in s.pixels.chunks_exact(voxel_type.bytes()) {
            let v = s.rescale.slope * voxel_type.decode_le(b) + s.rescale.intercept;
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    (data, VoxelType::F32, Rescale::IDENTITY)
}
