//! From the pixel data's stored samples to a volume's: colour images
//! (SamplesPerPixel 3) to RGB and their luminance, 1-bit images unpacked.
//!
//! - **Colour.** RGB, YBR_FULL and YBR_FULL_422 uncompressed, either
//!   PlanarConfiguration; under a compressed transfer syntax the decoder's
//!   RGB (JPEG's and JPEG 2000's colour transforms undone by the decoder).
//!   YBR_FULL is turned into RGB as pydicom does (PS3.3 C.7.6.3.1.2, in
//!   single precision, rounded and clamped). The volume's samples are the
//!   luminance, ITU-R BT.601: `round(0.299 R + 0.587 G + 0.114 B)`, what
//!   surfaces, MIP and the gradient use; the RGB is kept beside them.
//! - **1 bit** (segmentations, BitsAllocated 1): bits packed least
//!   significant first across frames, unpacked to 0 and 255 with a rescale
//!   slope of 1/255, so physical values are the stored 0 and 1.

use crate::samples::luminance;
use crate::scalar_volume::VoxelType;

/// How a colour image's samples are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Photometric {
    /// One sample per pixel (MONOCHROME1/2, PALETTE COLOR's indices).
    Grey,
    Rgb,
    YbrFull,
    /// Two luma samples and one Cb, Cr pair per two pixels of a row.
    YbrFull422,
    /// What a JPEG 2000 codestream's colour transform gave (the decoder
    /// returns RGB).
    YbrReversibleOrIrreversible,
}

impl Photometric {
    pub fn parse(text: &str, samples: usize) -> Result<Photometric, String> {
        if samples == 1 {
            return Ok(Photometric::Grey);
        }
        match text.trim() {
            "RGB" => Ok(Photometric::Rgb),
            "YBR_FULL" => Ok(Photometric::YbrFull),
            "YBR_FULL_422" => Ok(Photometric::YbrFull422),
            "YBR_RCT" | "YBR_ICT" => Ok(Photometric::YbrReversibleOrIrreversible),
            other => Err(format!(
                "PhotometricInterpretation '{other}' with 3 samples (RGB, YBR_FULL, YBR_FULL_422, YBR_RCT and YBR_ICT are read)"
            )),
        }
    }
}

/// What a file's pixel data holds.
#[derive(Clone, Copy, Debug)]
pub struct PixelLayout {
    pub rows: usize,
    pub columns: usize,
    pub frames: usize,
    pub samples: usize,
    pub photometric: Photometric,
    /// PlanarConfiguration 1: each frame's R plane, then G, then B.
    pub planar: bool,
    pub bits_allocated: u16,
    pub voxel_type: VoxelType,
}

impl PixelLayout {
    fn pixels(&self) -> usize {
        self.rows * self.columns * self.frames
    }

    /// Bytes the uncompressed pixel data holds.
    pub fn stored_bytes(&self) -> usize {
        if self.bits_allocated == 1 {
            return self.pixels().div_ceil(8);
        }
        let per_pixel = match self.photometric {
            Photometric::YbrFull422 => 2,
            _ => self.samples,
        };
        self.pixels() * per_pixel * self.voxel_type.bytes()
    }

    /// The volume's samples (little-endian, `voxel_type`) and, for colour,
    /// the RGB interleaved per pixel: from the stored little-endian
    /// samples, or (`decoded`) from a decoder's interleaved RGB.
    pub fn unpack(&self, mut stored: Vec<u8>, decoded: bool) -> (Vec<u8>, Option<Vec<u8>>) {
        if !decoded {
            stored.truncate(self.stored_bytes());
        }
        if self.bits_allocated == 1 {
            let n = self.pixels();
            let grey = (0..n)
                .map(|i| ((stored[i / 8] >> (i % 8)) & 1) * 255)
                .collect();
            return (grey, None);
        }
        if self.samples == 1 {
            return (stored, None);
        }
        let rgb = if decoded {
            stored
        } else {
            self.native_rgb(&stored)
        };
        (luminance(&rgb, self.voxel_type), Some(rgb))
    }

    /// Uncompressed colour samples as interleaved RGB.
    fn native_rgb(&self, stored: &[u8]) -> Vec<u8> {
        let b = self.voxel_type.bytes();
        let frame_pixels = self.rows * self.columns;
        match self.photometric {
            Photometric::YbrFull422 => {
                // Y0 Y1 Cb Cr for each two pixels (8-bit only: checked).
                let mut out = Vec::with_capacity(self.pixels() * 3);
                for quad in stored.chunks_exact(4) {
                    for &y in &quad[..2] {
                        out.extend(ybr_full_to_rgb([y, quad[2], quad[3]]));
                    }
                }
                out.truncate(self.pixels() * 3);
                out
            }
            _ => {
                let mut interleaved = if self.planar {
                    let mut out = vec![0u8; stored.len()];
                    for (f, frame) in stored.chunks_exact(frame_pixels * 3 * b).enumerate() {
                        let base = f * frame_pixels * 3 * b;
                        for c in 0..3 {
                            for p in 0..frame_pixels {
                                let from = (c * frame_pixels + p) * b;
                                let to = base + (p * 3 + c) * b;
                                out[to..to + b].copy_from_slice(&frame[from..from + b]);
                            }
                        }
                    }
                    out
                } else {
                    stored.to_vec()
                };
                if self.photometric == Photometric::YbrFull && b == 1 {
                    for px in interleaved.chunks_exact_mut(3) {
                        let rgb = ybr_full_to_rgb([px[0], px[1], px[2]]);
                        px.copy_from_slice(&rgb);
                    }
                }
                interleaved
            }
        }
    }
}

/// YBR_FULL to RGB as pydicom computes it: in f32, rounded, clamped.
pub(super) fn ybr_full_to_rgb([y, cb, cr]: [u8; 3]) -> [u8; 3] {
    let (y, cb, cr) = (y as f32, cb as f32 - 128.0, cr as f32 - 128.0);
    let g_cb = -0.114f32 * 1.772 / 0.587;
    let g_cr = -0.299f32 * 1.402 / 0.587;
    let r = y + 1.402f32 * cr;
    let g = y + g_cb * cb + g_cr * cr;
    let b = y + 1.772f32 * cb;
    [r, g, b].map(|v| (v + 0.5).floor().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(photometric: Photometric, planar: bool, columns: usize) -> PixelLayout {
        PixelLayout {
            rows: 1,
            columns,
            frames: 1,
            samples: 3,
            photometric,
            planar,
            bits_allocated: 8,
            voxel_type: VoxelType::U8,
        }
    }

    #[test]
    fn planar_and_interleaved_rgb_give_one_image_and_its_luminance() {
        let interleaved = vec![255, 0, 0, 0, 255, 0, 0, 0, 255, 10, 20, 30];
        let planar = vec![255, 0, 0, 10, 0, 255, 0, 20, 0, 0, 255, 30];
        let (y1, c1) = layout(Photometric::Rgb, false, 4).unpack(interleaved.clone(), false);
        let (y2, c2) = layout(Photometric::Rgb, true, 4).unpack(planar, false);
        assert_eq!(c1.as_deref(), Some(&interleaved[..]));
        assert_eq!(c1, c2);
        assert_eq!(y1, y2);
        // 0.299·255 = 76.2, 0.587·255 = 149.7, 0.114·255 = 29.1,
        // 0.299·10 + 0.587·20 + 0.114·30 = 18.1.
        assert_eq!(y1, vec![76, 150, 29, 18]);
    }

    #[test]
    fn ybr_full_and_422_turn_into_the_rgb_they_encode() {
        // Grey has no chroma: Cb = Cr = 128.
        let (y, c) = layout(Photometric::YbrFull, false, 1).unpack(vec![90, 128, 128], false);
        assert_eq!((y, c), (vec![90], Some(vec![90, 90, 90])));
        // Pure red in full-range BT.601: Y 76, Cb 85, Cr 255.
        let (_, c) = layout(Photometric::YbrFull, false, 1).unpack(vec![76, 85, 255], false);
        let c = c.unwrap();
        assert!(c[0] >= 253 && c[1] <= 2 && c[2] <= 2, "{c:?}");
        let (y, c) =
            layout(Photometric::YbrFull422, false, 2).unpack(vec![40, 200, 128, 128], false);
        assert_eq!(y, vec![40, 200]);
        assert_eq!(c, Some(vec![40, 40, 40, 200, 200, 200]));
    }

    #[test]
    fn one_bit_pixels_unpack_least_significant_first_across_frames() {
        let l = PixelLayout {
            rows: 1,
            columns: 5,
            frames: 2,
            samples: 1,
            photometric: Photometric::Grey,
            planar: false,
            bits_allocated: 1,
            voxel_type: VoxelType::U8,
        };
        assert_eq!(l.stored_bytes(), 2);
        let (grey, colour) = l.unpack(vec![0b1000_0101, 0b0000_0010], false);
        assert_eq!(grey, vec![255, 0, 255, 0, 0, 0, 0, 255, 0, 255]);
        assert!(colour.is_none());
    }
}
