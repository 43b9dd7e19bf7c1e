//! PNG output: 8-bit greyscale and RGB images.

use crate::error::FormatError;
use crate::output::{OutputPolicy, PendingOutput};
use std::path::Path;

/// Encode a greyscale image into `out`, which is committed by the caller.
pub fn encode_grey(
    out: &mut PendingOutput,
    width: usize,
    height: usize,
    pixels: &[u8],
) -> Result<(), FormatError> {
    encode(out, width, height, pixels, png::ColorType::Grayscale)
}

/// Encode an RGB image (three bytes a pixel, row by row) into `out`.
pub fn encode_rgb(
    out: &mut PendingOutput,
    width: usize,
    height: usize,
    rgb: &[[u8; 3]],
) -> Result<(), FormatError> {
    let bytes: Vec<u8> = rgb.iter().flatten().copied().collect();
    encode(out, width, height, &bytes, png::ColorType::Rgb)
}

fn encode(
    out: &mut PendingOutput,
    width: usize,
    height: usize,
    pixels: &[u8],
    colour: png::ColorType,
) -> Result<(), FormatError> {
    let path = out.path().to_path_buf();
    encode_into(out.writer(), width, height, pixels, colour).map_err(|reason| {
        FormatError::Unrepresentable {
            path: path.clone(),
            reason,
        }
    })
}

/// A frame's PNG file in memory: the bytes `render` writes for it
/// (`rgb`: three bytes a pixel, else grey).
pub fn encode_to_vec(
    width: usize,
    height: usize,
    pixels: &[u8],
    rgb: bool,
) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let colour = match rgb {
        true => png::ColorType::Rgb,
        false => png::ColorType::Grayscale,
    };
    encode_into(&mut out, width, height, pixels, colour)?;
    Ok(out)
}

/// The one encoder every PNG goes through.
fn encode_into(
    out: &mut dyn std::io::Write,
    width: usize,
    height: usize,
    pixels: &[u8],
    colour: png::ColorType,
) -> Result<(), String> {
    let channels = match colour {
        png::ColorType::Rgb => 3,
        _ => 1,
    };
    if pixels.len() != width * height * channels || width == 0 || height == 0 {
        return Err(format!(
            "{width}×{height} image with {} samples",
            pixels.len()
        ));
    }
    let mut encoder = png::Encoder::new(out, width as u32, height as u32);
    encoder.set_color(colour);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(pixels).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())
}

/// Write a greyscale PNG file atomically.
pub fn write_grey(
    path: &Path,
    policy: &OutputPolicy,
    width: usize,
    height: usize,
    pixels: &[u8],
) -> Result<(), FormatError> {
    let mut out = PendingOutput::create(path, policy)?;
    encode_grey(&mut out, width, height, pixels)?;
    out.commit()
}

/// Write an RGB PNG file atomically.
pub fn write_rgb(
    path: &Path,
    policy: &OutputPolicy,
    width: usize,
    height: usize,
    rgb: &[[u8; 3]],
) -> Result<(), FormatError> {
    let mut out = PendingOutput::create(path, policy)?;
    encode_rgb(&mut out, width, height, rgb)?;
    out.commit()
}

/// Decode an 8-bit RGB PNG (as written here): width, height, pixels.
pub fn read_rgb(path: &Path) -> Result<(usize, usize, Vec<[u8; 3]>), String> {
    let (w, h, colour, bytes) = read(path)?;
    if colour != png::ColorType::Rgb {
        return Err(format!("{}: not an 8-bit RGB PNG", path.display()));
    }
    Ok((
        w,
        h,
        bytes.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    ))
}

fn read(path: &Path) -> Result<(usize, usize, png::ColorType, Vec<u8>), String> {
    let file =
        std::fs::File::open(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder
        .read_info()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| format!("{}: image too large", path.display()))?;
    let mut buffer = vec![0; size];
    let info = reader
        .next_frame(&mut buffer)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if info.bit_depth != png::BitDepth::Eight {
        return Err(format!("{}: not an 8-bit PNG", path.display()));
    }
    buffer.truncate(info.buffer_size());
    Ok((
        info.width as usize,
        info.height as usize,
        info.color_type,
        buffer,
    ))
}

/// Decode a greyscale 8-bit PNG (as written here): width, height, pixels.
pub fn read_grey(path: &Path) -> Result<(usize, usize, Vec<u8>), String> {
    let (w, h, colour, bytes) = read(path)?;
    if colour != png::ColorType::Grayscale {
        return Err(format!("{}: not an 8-bit greyscale PNG", path.display()));
    }
    Ok((w, h, bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let path = std::env::temp_dir().join(format!("volshade-png-{}.png", std::process::id()));
        let pixels: Vec<u8> = (0..12).map(|i| i * 20).collect();
        write_grey(&path, &OutputPolicy::default(), 4, 3, &pixels).unwrap();
        assert_eq!(read_grey(&path).unwrap(), (4, 3, pixels));
        std::fs::remove_file(&path).unwrap();
    }
}
