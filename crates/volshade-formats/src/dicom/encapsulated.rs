//! Encapsulated (compressed) pixel data: the fragments after the pixel
//! data element, grouped into frames and decoded by well-kept decoders.
//!
//! The item sequence is walked with every length checked against the file
//! before it is read: the Basic Offset Table, then fragments, then the
//! sequence delimiter. One frame is all the fragments; several frames are
//! one fragment each, or grouped by the offset table. Each frame's decoded
//! size is checked against the header's rows, columns and bits from the
//! codestream's own header before the decoder allocates, and a frame that
//! decodes to anything else is refused by name.
//!
//! - JPEG baseline, extended and lossless (processes 1, 2/4, 14): the
//!   `jpeg-decoder` crate (pure Rust, fuzzed by image-rs).
//! - JPEG 2000 (lossless and lossy): OpenJPEG through `jpeg2k`.
//! - JPEG-LS (lossless and near-lossless): CharLS through `charls`, when
//!   built with the `jpeg-ls` feature (its build needs cmake).
//! - RLE lossless: written here (PS3.5 annex G, a page of PackBits).

use crate::error::FormatError;
use crate::scalar_volume::VoxelType;
use crate::source::Source;
use std::path::Path;

/// How a transfer syntax's frames are compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Codec {
    Jpeg,
    JpegLs,
    Jpeg2000,
    Rle,
}

/// The encapsulated transfer syntaxes read (their data sets are explicit
/// VR little endian), with their names.
pub const ENCAPSULATED_SYNTAXES: [(&str, &str, Codec); 9] = [
    ("1.2.840.10008.1.2.4.50", "JPEG baseline", Codec::Jpeg),
    ("1.2.840.10008.1.2.4.51", "JPEG extended", Codec::Jpeg),
    ("1.2.840.10008.1.2.4.57", "JPEG lossless", Codec::Jpeg),
    (
        "1.2.840.10008.1.2.4.70",
        "JPEG lossless (first-order prediction)",
        Codec::Jpeg,
    ),
    ("1.2.840.10008.1.2.4.80", "JPEG-LS lossless", Codec::JpegLs),
    (
        "1.2.840.10008.1.2.4.81",
        "JPEG-LS near-lossless",
        Codec::JpegLs,
    ),
    (
        "1.2.840.10008.1.2.4.90",
        "JPEG 2000 lossless",
        Codec::Jpeg2000,
    ),
    ("1.2.840.10008.1.2.4.91", "JPEG 2000", Codec::Jpeg2000),
    ("1.2.840.10008.1.2.5", "RLE lossless", Codec::Rle),
];

const ITEM: (u16, u16) = (0xFFFE, 0xE000);
const SEQUENCE_DELIMITER: (u16, u16) = (0xFFFE, 0xE0DD);

/// What a frame must decode to.
#[derive(Clone, Copy, Debug)]
pub struct FrameShape {
    pub rows: usize,
    pub columns: usize,
    pub voxel_type: VoxelType,
    /// BitsStored: signed samples narrower than their type are sign-extended
    /// from this many bits.
    pub bits_stored: u32,
    /// SamplesPerPixel: 1, or 3 for colour (decoded to interleaved RGB).
    pub samples: usize,
    /// PhotometricInterpretation YBR_FULL or YBR_FULL_422: a JPEG's
    /// components are Y, Cb, Cr (not R, G, B) unless its own markers say
    /// otherwise.
    pub ybr: bool,
}

impl FrameShape {
    fn bytes(&self) -> usize {
        self.rows * self.columns * self.samples * self.voxel_type.bytes()
    }
}

/// The frames of the encapsulated pixel data whose first item starts at
/// byte `at` of `source`, decoded to little-endian samples, `frames` of
/// `shape` one after another. `limit` bounds the compressed bytes read.
pub fn read_frames(
    source: &Source<'_>,
    path: &Path,
    at: u64,
    codec: Codec,
    frames: usize,
    shape: FrameShape,
    limit: u64,
) -> Result<Vec<u8>, FormatError> {
    let bad = |why: String| FormatError::header(path, "PixelData", why);
    // The items: (offset of the item's value from the first fragment's
    // item, value).
    let mut offset_table: Option<Vec<u8>> = None;
    let mut fragments: Vec<(u64, Vec<u8>)> = Vec::new();
    let mut pos = at;
    let mut first_fragment = None;
    let mut total = 0u64;
    loop {
        let head = source
            .read_exact_at(pos, 8)
            .map_err(|_| bad("the fragments end without a sequence delimiter".into()))?;
        let tag = (
            u16::from_le_bytes([head[0], head[1]]),
            u16::from_le_bytes([head[2], head[3]]),
        );
        let length = u32::from_le_bytes([head[4], head[5], head[6], head[7]]) as u64;
        if tag == SEQUENCE_DELIMITER {
            break;
        }
        if tag != ITEM {
            return Err(bad(format!(
                "({:04X},{:04X}) where a fragment item belongs",
                tag.0, tag.1
            )));
        }
        if length == u32::MAX as u64 || pos + 8 + length > source.len() {
            return Err(bad(format!(
                "a fragment declares {length} bytes, more than the file holds"
            )));
        }
        total += length;
        if total > limit {
            return Err(bad(format!("the fragments hold more than {limit} bytes")));
        }
        let value = source.read_exact_at(pos + 8, length as usize)?;
        if offset_table.is_none() {
            offset_table = Some(value);
        } else {
            let start = *first_fragment.get_or_insert(pos);
            fragments.push((pos - start, value));
        }
        pos += 8 + length;
    }
    if fragments.is_empty() {
        return Err(bad("holds no fragments".into()));
    }
    let frames_data = group(
        path,
        codec,
        frames,
        &offset_table.unwrap_or_default(),
        fragments,
    )?;
    let mut out = Vec::with_capacity(frames * shape.bytes());
    for (k, frame) in frames_data.iter().enumerate() {
        let decoded = decode(codec, frame, shape).map_err(|why| {
            bad(match frames {
                1 => why,
                _ => format!("frame {}: {why}", k + 1),
            })
        })?;
        out.extend_from_slice(&decoded);
    }
    Ok(out)
}

/// The fragments grouped into `frames` codestreams.
fn group(
    path: &Path,
    codec: Codec,
    frames: usize,
    offset_table: &[u8],
    fragments: Vec<(u64, Vec<u8>)>,
) -> Result<Vec<Vec<u8>>, FormatError> {
    let bad = |why: String| FormatError::header(path, "PixelData", why);
    if frames == 1 && codec != Codec::Rle {
        return Ok(vec![fragments.into_iter().flat_map(|(_, v)| v).collect()]);
    }
    if fragments.len() == frames {
        return Ok(fragments.into_iter().map(|(_, v)| v).collect());
    }
    if codec == Codec::Rle {
        return Err(bad(format!(
            "holds {} fragments for {frames} RLE frames (one each)",
            fragments.len()
        )));
    }
    let starts: Vec<u64> = offset_table
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64)
        .collect();
    if starts.len() != frames
        || starts.first() != Some(&0)
        || starts.windows(2).any(|w| w[0] >= w[1])
    {
        return Err(bad(format!(
            "{} fragments for {frames} frames and no offset table to group them",
            fragments.len()
        )));
    }
    let mut out = vec![Vec::new(); frames];
    for (offset, value) in fragments {
        let frame = starts.partition_point(|&s| s <= offset) - 1;
        out[frame].extend_from_slice(&value);
    }
    if out.iter().any(Vec::is_empty) {
        return Err(bad("the offset table names a frame with no fragment".into()));
    }
    Ok(out)
}

/// One frame's codestream decoded to `shape`'s little-endian samples.
fn decode(codec: Codec, data: &[u8], shape: FrameShape) -> Result<Vec<u8>, String> {
    let mut samples = match codec {
        Codec::Rle => rle(data, shape)?,
        Codec::Jpeg => jpeg(data, shape)?,
        Codec::Jpeg2000 => jpeg_2000(data, shape)?,
        Codec::JpegLs => jpeg_ls(data, shape)?,
    };
    if samples.len() != shape.bytes() {
        return Err(format!(
            "decodes to {} bytes; {} × {} samples of {} bits are {}",
            samples.len(),
            shape.columns,
            shape.rows,
            8 * shape.voxel_type.bytes(),
            shape.bytes()
        ));
    }
    sign_extend(&mut samples, shape);
    Ok(samples)
}

/// Signed samples stored in fewer bits than their type, sign-extended.
fn sign_extend(samples: &mut [u8], shape: FrameShape) {
    let width = 8 * shape.voxel_type.bytes() as u32;
    let bits = shape.bits_stored;
    if !matches!(
        shape.voxel_type,
        VoxelType::I8 | VoxelType::I16 | VoxelType::I32
    ) || bits == 0
        || bits >= width
    {
        return;
    }
    let shift = width - bits;
    for chunk in samples.chunks_exact_mut(shape.voxel_type.bytes()) {
        match chunk.len() {
            1 => chunk[0] = (((chunk[0] as i8) << shift) >> shift) as u8,
            2 => {
                let v = i16::from_le_bytes([chunk[0], chunk[1]]);
                chunk.copy_from_slice(&((v << shift) >> shift).to_le_bytes());
            }
            _ => {
                let v = i32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
                chunk.copy_from_slice(&((v << shift) >> shift).to_le_bytes());
            }
        }
    }
}

/// RLE lossless (PS3.5 G): a 64-byte header of segment offsets, one
/// segment per byte of a sample (most significant first), each PackBits.
fn rle(data: &[u8], shape: FrameShape) -> Result<Vec<u8>, String> {
    let word = |k: usize| -> Option<usize> {
        data.get(4 * k..4 * k + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let segments = word(0).ok_or("the RLE header is cut short")?;
    let bytes = shape.voxel_type.bytes();
    let samples = shape.samples;
    if segments != bytes * samples {
        return Err(format!(
            "the RLE header has {segments} segments; {samples} sample(s) of {} bits need {}",
            8 * bytes,
            bytes * samples
        ));
    }
    let pixels = shape.rows * shape.columns;
    let mut out = vec![0u8; pixels * bytes * samples];
    for s in 0..segments {
        let start = word(1 + s).ok_or("the RLE header is cut short")?;
        let end = match s + 1 < segments {
            true => word(2 + s).ok_or("the RLE header is cut short")?,
            false => data.len(),
        };
        if start < 64 || start > end || end > data.len() {
            return Err(format!("RLE segment {} lies outside the fragment", s + 1));
        }
        // Segment s holds byte (bytes − 1 − s % bytes) of sample s / bytes
        // of each pixel, little-endian and interleaved in the output.
        let lane = (s / bytes) * bytes + bytes - 1 - s % bytes;
        let stride = bytes * samples;
        let segment = &data[start..end];
        let (mut i, mut n) = (0usize, 0usize);
        while n < pixels && i < segment.len() {
            let control = segment[i] as i8;
            i += 1;
            if control >= 0 {
                let run = control as usize + 1;
                let literal = segment
                    .get(i..i + run)
                    .ok_or_else(|| format!("RLE segment {} is cut short", s + 1))?;
                for &b in literal.iter().take(pixels - n) {
                    out[n * stride + lane] = b;
                    n += 1;
                }
                i += run;
            } else if control != -128 {
                let run = 1 - control as isize;
                let b = *segment
                    .get(i)
                    .ok_or_else(|| format!("RLE segment {} is cut short", s + 1))?;
                i += 1;
                for _ in 0..(run as usize).min(pixels - n) {
                    out[n * stride + lane] = b;
                    n += 1;
                }
            }
        }
        if n < pixels {
            return Err(format!(
                "RLE segment {} decodes to {n} of {pixels} samples",
                s + 1
            ));
        }
    }
    Ok(out)
}

/// JPEG (baseline, extended, lossless), greyscale, 8 or 16-bit samples.
fn jpeg(data: &[u8], shape: FrameShape) -> Result<Vec<u8>, String> {
    use jpeg_decoder::{Decoder, PixelFormat};
    let markers = jpeg_colour_markers(data);
    if markers.lossy_8_bit {
        return jpeg_lossy(data, shape, &markers);
    }
    let mut decoder = Decoder::new(data);
    decoder.read_info().map_err(|e| format!("JPEG: {e}"))?;
    let info = decoder.info().ok_or("JPEG: no frame header")?;
    check_size(info.width as usize, info.height as usize, shape)?;
    let (bytes, samples) = match info.pixel_format {
        PixelFormat::L8 => (1, 1),
        PixelFormat::L16 => (2, 1),
        PixelFormat::RGB24 => (1, 3),
        other => {
            return Err(format!(
                "JPEG: {other:?} samples; greyscale and RGB are read"
            ))
        }
    };
    if samples != shape.samples {
        return Err(format!(
            "JPEG: {samples} component(s); the header's SamplesPerPixel is {}",
            shape.samples
        ));
    }
    if bytes != shape.voxel_type.bytes() {
        return Err(format!(
            "JPEG: {}-bit samples; the header says {}",
            8 * bytes,
            8 * shape.voxel_type.bytes()
        ));
    }
    let ybr = markers.ybr(shape);
    if samples == 3 && markers.adobe_transform.is_none() {
        // The decoder's `RGB` interleaves the components as they are
        // (its `None` does not interleave).
        decoder.set_color_transform(jpeg_decoder::ColorTransform::RGB);
    }
    decoder.set_max_decoding_buffer_size(shape.bytes().max(1 << 16));
    let mut samples = decoder.decode().map_err(|e| format!("JPEG: {e}"))?;
    if shape.samples == 3 && ybr && markers.adobe_transform.is_none() {
        ybr_to_rgb(&mut samples);
    }
    if bytes == 2 {
        // The decoder's 16-bit output is in the machine's order.
        for pair in samples.chunks_exact_mut(2) {
            let v = u16::from_ne_bytes([pair[0], pair[1]]);
            pair.copy_from_slice(&v.to_le_bytes());
        }
    }
    Ok(samples)
}

fn ybr_to_rgb(samples: &mut [u8]) {
    for px in samples.chunks_exact_mut(3) {
        let rgb = super::pixels::ybr_full_to_rgb([px[0], px[1], px[2]]);
        px.copy_from_slice(&rgb);
    }
}

/// 8-bit lossy JPEG (baseline, extended, progressive) through libjpeg-turbo,
/// as pydicom's Pillow decodes it: the components as stored unless an Adobe
/// marker says how to transform them, then YBR_FULL to RGB as pydicom does.
/// libjpeg's errors unwind out of the decoder; they are caught here and
/// become the frame's error.
fn jpeg_lossy(data: &[u8], shape: FrameShape, markers: &ColourMarkers) -> Result<Vec<u8>, String> {
    use mozjpeg::ColorSpace;
    let decode = || -> Result<Vec<u8>, String> {
        let io = |e: std::io::Error| format!("JPEG: {e}");
        let d = mozjpeg::Decompress::new_mem(data).map_err(io)?;
        check_size(d.width(), d.height(), shape)?;
        if d.components().len() != shape.samples {
            return Err(format!(
                "JPEG: {} component(s); the header's SamplesPerPixel is {}",
                d.components().len(),
                shape.samples
            ));
        }
        let mut started = if shape.samples == 1 {
            d.grayscale().map_err(io)?
        } else if markers.adobe_transform.is_some() {
            d.rgb().map_err(io)?
        } else {
            // No conversion: out in the space the codestream is in.
            let space = match d.color_space() {
                ColorSpace::JCS_RGB => ColorSpace::JCS_RGB,
                _ => ColorSpace::JCS_YCbCr,
            };
            d.to_colorspace(space).map_err(io)?
        };
        let samples = started.read_scanlines::<u8>().map_err(io)?;
        started.finish().map_err(io)?;
        Ok(samples)
    };
    let mut samples =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(decode)).map_err(|e| {
            let why = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "the codestream is corrupt".into());
            format!("JPEG: {why}")
        })??;
    if shape.samples == 3 && markers.ybr(shape) && markers.adobe_transform.is_none() {
        ybr_to_rgb(&mut samples);
    }
    Ok(samples)
}

/// What a JPEG's markers before its first scan say of its colour space.
struct ColourMarkers {
    /// The frame header names its components R, G, B (ASCII, either case).
    rgb_ids: bool,
    /// A JFIF APP0 marker (its components are Y, Cb, Cr).
    jfif: bool,
    /// An Adobe APP14 marker's transform (0 none, 1 YCbCr).
    adobe_transform: Option<u8>,
    /// The frame is 8-bit lossy (SOF0, SOF1 or SOF2 with precision 8).
    lossy_8_bit: bool,
}

impl ColourMarkers {
    /// Whether the components are Y, Cb, Cr, as pydicom conforms the
    /// header's colour space to the codestream: component ids R, G, B mean
    /// RGB, a JFIF marker YCbCr, else what the header says.
    fn ybr(&self, shape: FrameShape) -> bool {
        if self.rgb_ids && shape.ybr {
            false
        } else {
            self.jfif || shape.ybr
        }
    }
}

/// The markers before the first scan, walked by their lengths.
fn jpeg_colour_markers(data: &[u8]) -> ColourMarkers {
    let mut m = ColourMarkers {
        rgb_ids: false,
        jfif: false,
        adobe_transform: None,
        lossy_8_bit: false,
    };
    let mut pos = 2;
    while pos + 4 <= data.len() && data[pos] == 0xFF {
        let marker = data[pos + 1];
        let length = u16::from_be_bytes([data[pos + 2], data[pos + 3]]) as usize;
        let segment = data.get(pos + 4..pos + 2 + length).unwrap_or_default();
        match marker {
            0xE0 if segment.starts_with(b"JFIF\0") => m.jfif = true,
            0xEE if segment.starts_with(b"Adobe") && segment.len() >= 12 => {
                m.adobe_transform = Some(segment[11])
            }
            0xC0..=0xC3 => {
                m.lossy_8_bit = marker != 0xC3 && segment.first() == Some(&8);
                if segment.len() >= 6 + 9 && segment[5] == 3 {
                    let ids = [segment[6], segment[9], segment[12]];
                    m.rgb_ids = ids == *b"RGB" || ids == *b"rgb";
                }
            }
            0xDA => break,
            _ => {}
        }
        pos += 2 + length;
    }
    m
}

/// The image size a JPEG 2000 codestream's SIZ marker states, read before
/// OpenJPEG allocates (a JP2 file's codestream box is searched for it).
fn j2k_size(data: &[u8]) -> Result<(usize, usize, usize), String> {
    let start = if data.starts_with(&[0xFF, 0x4F]) {
        0
    } else {
        // JP2: find the contiguous codestream's SOC + SIZ.
        data.windows(4)
            .position(|w| w == [0xFF, 0x4F, 0xFF, 0x51])
            .ok_or("JPEG 2000: no codestream (SOC) found")?
    };
    let siz = data
        .get(start + 2..start + 2 + 40)
        .filter(|s| s[0] == 0xFF && s[1] == 0x51)
        .ok_or("JPEG 2000: the SIZ marker does not follow SOC")?;
    let u32_at =
        |k: usize| u32::from_be_bytes([siz[k], siz[k + 1], siz[k + 2], siz[k + 3]]) as usize;
    let (xsiz, ysiz, x0, y0) = (u32_at(6), u32_at(10), u32_at(14), u32_at(18));
    let components = u16::from_be_bytes([siz[38], siz[39]]) as usize;
    if x0 > xsiz || y0 > ysiz {
        return Err("JPEG 2000: the SIZ marker's offsets exceed its size".into());
    }
    Ok((xsiz - x0, ysiz - y0, components))
}

/// JPEG 2000 (lossless or lossy), one component.
fn jpeg_2000(data: &[u8], shape: FrameShape) -> Result<Vec<u8>, String> {
    let (width, height, components) = j2k_size(data)?;
    check_size(width, height, shape)?;
    if components != shape.samples {
        return Err(format!(
            "JPEG 2000: {components} components; the header's SamplesPerPixel is {}",
            shape.samples
        ));
    }
    let image = jpeg2k::Image::from_bytes(data).map_err(|e| format!("JPEG 2000: {e}"))?;
    let planes = image.components();
    if planes.len() != shape.samples {
        return Err(format!(
            "JPEG 2000: the decoder returned {} components for {}",
            planes.len(),
            shape.samples
        ));
    }
    for component in planes {
        check_size(
            component.width() as usize,
            component.height() as usize,
            shape,
        )?;
    }
    // Components interleaved per pixel (OpenJPEG has undone the codestream's
    // colour transform, if any).
    let mut out = Vec::with_capacity(shape.bytes());
    let pixels = shape.rows * shape.columns;
    for i in 0..pixels {
        for component in planes {
            let v = component.data()[i];
            match shape.voxel_type.bytes() {
                1 => out.push(v as u8),
                2 => out.extend_from_slice(&(v as u16).to_le_bytes()),
                _ => out.extend_from_slice(&(v as u32).to_le_bytes()),
            }
        }
    }
    Ok(out)
}

#[cfg(feature = "jpeg-ls")]
fn jpeg_ls(data: &[u8], shape: FrameShape) -> Result<Vec<u8>, String> {
    let mut codec = charls::CharLS::default();
    let info = codec
        .get_frame_info(data)
        .map_err(|e| format!("JPEG-LS: {e}"))?;
    check_size(info.width as usize, info.height as usize, shape)?;
    if info.component_count != 1 || shape.samples != 1 {
        return Err(format!(
            "JPEG-LS: {} components; greyscale is read",
            info.component_count
        ));
    }
    let bytes = if info.bits_per_sample > 8 { 2 } else { 1 };
    if bytes != shape.voxel_type.bytes() {
        return Err(format!(
            "JPEG-LS: {}-bit samples; the header says {}",
            info.bits_per_sample,
            8 * shape.voxel_type.bytes()
        ));
    }
    // A decoder reads its header once: a fresh one decodes.
    let mut out = charls::CharLS::default()
        .decode(data)
        .map_err(|e| format!("JPEG-LS: {e}"))?;
    if bytes == 2 {
        // CharLS writes 16-bit samples in the machine's order.
        for pair in out.chunks_exact_mut(2) {
            let v = u16::from_ne_bytes([pair[0], pair[1]]);
            pair.copy_from_slice(&v.to_le_bytes());
        }
    }
    Ok(out)
}

#[cfg(not(feature = "jpeg-ls"))]
fn jpeg_ls(_: &[u8], _: FrameShape) -> Result<Vec<u8>, String> {
    Err("JPEG-LS: this volshade is built without its decoder (build with --features jpeg-ls, which needs cmake)".into())
}

fn check_size(width: usize, height: usize, shape: FrameShape) -> Result<(), String> {
    if (width, height) != (shape.columns, shape.rows) {
        return Err(format!(
            "the codestream is {width} × {height}; the header says {} × {}",
            shape.columns, shape.rows
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(voxel_type: VoxelType, columns: usize, rows: usize) -> FrameShape {
        FrameShape {
            rows,
            columns,
            voxel_type,
            bits_stored: 8 * voxel_type.bytes() as u32,
            samples: 1,
            ybr: false,
        }
    }

    /// PackBits by hand: a literal run and a replicate run per segment.
    fn rle_frame(segments: &[Vec<u8>]) -> Vec<u8> {
        let mut header = vec![0u8; 64];
        header[..4].copy_from_slice(&(segments.len() as u32).to_le_bytes());
        let mut body = Vec::new();
        for (k, s) in segments.iter().enumerate() {
            let at = 64 + body.len() as u32;
            header[4 + 4 * k..8 + 4 * k].copy_from_slice(&at.to_le_bytes());
            body.extend_from_slice(s);
        }
        header.extend(body);
        header
    }

    #[test]
    fn rle_decodes_literal_and_replicate_runs_most_significant_segment_first() {
        // 2 × 2 16-bit samples 0x0102, 0x0304, 0x0505, 0x0505.
        let high = vec![1, 0x01, 0x03, (-1i8) as u8, 0x05]; // literal 1,3; replicate 5 twice
        let low = vec![1, 0x02, 0x04, (-1i8) as u8, 0x05];
        let frame = rle_frame(&[high, low]);
        let got = decode(Codec::Rle, &frame, shape(VoxelType::U16, 2, 2)).unwrap();
        assert_eq!(got, [0x02, 0x01, 0x04, 0x03, 0x05, 0x05, 0x05, 0x05]);
    }

    #[test]
    fn frames_that_decode_short_or_with_the_wrong_segments_are_refused() {
        let frame = rle_frame(&[vec![0, 7]]);
        let e = decode(Codec::Rle, &frame, shape(VoxelType::U8, 2, 2)).unwrap_err();
        assert!(e.contains("decodes to 1 of 4"), "{e}");
        let e = decode(Codec::Rle, &frame, shape(VoxelType::U16, 1, 1)).unwrap_err();
        assert!(e.contains("1 segments") && e.contains("need 2"), "{e}");
        let e = decode(Codec::Jpeg, &[0xFF, 0xD8, 0, 0], shape(VoxelType::U8, 1, 1)).unwrap_err();
        assert!(e.starts_with("JPEG: "), "{e}");
        let e = decode(
            Codec::Jpeg2000,
            &[0xFF, 0x4F, 0xFF],
            shape(VoxelType::U8, 1, 1),
        )
        .unwrap_err();
        assert!(e.contains("SIZ"), "{e}");
    }

    #[test]
    fn signed_samples_are_extended_from_their_stored_bits() {
        let mut samples = 0x0FFFu16.to_le_bytes().to_vec();
        let s = FrameShape {
            bits_stored: 12,
            samples: 1,
            ybr: false,
            ..shape(VoxelType::I16, 1, 1)
        };
        sign_extend(&mut samples, s);
        assert_eq!(i16::from_le_bytes([samples[0], samples[1]]), -1);
    }
}
