//! What the viewer draws over the rendering: the settings line with the
//! frame rate, and the help panel. Text is the public-domain 8×8 bitmap font
//! of `font8x8` (ASCII), drawn on a darkened band so it reads on any image.
//! The overlay is drawn into the window's buffer only; frames and
//! screenshots hold the rendering alone.

use font8x8::legacy::BASIC_LEGACY;

/// Glyph cell in pixels.
pub const GLYPH: usize = 8;
/// Pixels between lines.
const LEADING: usize = 2;

/// A window buffer: 0x00RRGGBB pixels, row by row.
pub struct Canvas<'a> {
    pub pixels: &'a mut [u32],
    pub width: usize,
    pub height: usize,
}

impl Canvas<'_> {
    /// Copy a grey frame into the canvas at the top left, black elsewhere.
    pub fn blit_grey(&mut self, grey: &[u8], width: usize, height: usize) {
        for (y, row) in self.pixels.chunks_exact_mut(self.width).enumerate() {
            if y >= height {
                row.fill(0);
                continue;
            }
            let source = &grey[y * width..][..width];
            for (x, p) in row.iter_mut().enumerate() {
                *p = source.get(x).map_or(0, |&g| {
                    let g = g as u32;
                    (g << 16) | (g << 8) | g
                });
            }
        }
    }

    /// Copy a colour frame into the canvas at the top left, black elsewhere.
    pub fn blit_rgb(&mut self, rgb: &[[u8; 3]], width: usize, height: usize) {
        for (y, row) in self.pixels.chunks_exact_mut(self.width).enumerate() {
            if y >= height {
                row.fill(0);
                continue;
            }
            let source = &rgb[y * width..][..width];
            for (x, p) in row.iter_mut().enumerate() {
                *p = source.get(x).map_or(0, |c| {
                    ((c[0] as u32) << 16) | ((c[1] as u32) << 8) | c[2] as u32
                });
            }
        }
    }

    /// Halve the brightness of a rectangle (clipped to the canvas).
    fn darken(&mut self, x0: usize, y0: usize, w: usize, h: usize) {
        for y in y0..(y0 + h).min(self.height) {
            let row = &mut self.pixels[y * self.width..][..self.width];
            for p in &mut row[x0.min(self.width)..(x0 + w).min(self.width)] {
                *p = (*p >> 1) & 0x7f7f7f;
            }
        }
    }

    /// Draw one line of ASCII text with its top left at (x, y), clipped.
    pub fn text(&mut self, x: usize, y: usize, line: &str, colour: u32) {
        for (k, c) in line.chars().enumerate() {
            let glyph = BASIC_LEGACY[if c.is_ascii() {
                c as usize
            } else {
                b'?' as usize
            }];
            for (row, bits) in glyph.iter().enumerate() {
                let py = y + row;
                if py >= self.height {
                    break;
                }
                for col in 0..GLYPH {
                    let px = x + k * GLYPH + col;
                    if px < self.width && bits & (1 << col) != 0 {
                        self.pixels[py * self.width + px] = colour;
                    }
                }
            }
        }
    }

    /// Lines of text on a darkened panel from (x, y).
    pub fn panel(&mut self, x: usize, y: usize, lines: &[String], colour: u32) {
        let widest = lines.iter().map(|l| l.chars().count()).max().unwrap_or(0);
        let step = GLYPH + LEADING;
        self.darken(
            x,
            y,
            widest * GLYPH + 2 * LEADING,
            lines.len() * step + LEADING,
        );
        for (k, line) in lines.iter().enumerate() {
            self.text(x + LEADING, y + LEADING + k * step, line, colour);
        }
    }

    /// Height of a panel of `lines` lines.
    pub fn panel_height(lines: usize) -> usize {
        lines * (GLYPH + LEADING) + LEADING
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blit_copies_grey_and_clears_the_rest() {
        let mut pixels = vec![0xffffffu32; 4 * 3];
        let mut canvas = Canvas {
            pixels: &mut pixels,
            width: 4,
            height: 3,
        };
        canvas.blit_grey(&[1, 2, 3, 4, 5, 6], 3, 2);
        assert_eq!(&pixels[0..4], &[0x010101, 0x020202, 0x030303, 0]);
        assert_eq!(&pixels[4..8], &[0x040404, 0x050505, 0x060606, 0]);
        assert_eq!(&pixels[8..12], &[0, 0, 0, 0]);
    }

    #[test]
    fn text_sets_the_glyph_bits_and_clips() {
        let mut pixels = vec![0u32; 20 * 10];
        let mut canvas = Canvas {
            pixels: &mut pixels,
            width: 20,
            height: 10,
        };
        canvas.text(0, 0, "I", 0xff0000);
        let lit: usize = pixels.iter().filter(|&&p| p == 0xff0000).count();
        let expected: u32 = BASIC_LEGACY[b'I' as usize]
            .iter()
            .map(|b| b.count_ones())
            .sum();
        assert_eq!(lit, expected as usize);
        // Far off the canvas: nothing drawn, no panic.
        let mut canvas = Canvas {
            pixels: &mut pixels,
            width: 20,
            height: 10,
        };
        canvas.text(18, 8, "WWWW", 0x00ff00);
        canvas.panel(15, 5, &["long line of help".into()], 0xffffff);
    }
}
