//! The 8 × 8 bitmap font of every picture (`font8x8`: basic Latin, Latin-1 and Greek, so τ
//! prints), drawn straight into RGB images at an integer scale.

use font8x8::UnicodeFonts as _;
use image::{Rgb, RgbImage};

/// Width (and height) of one glyph at scale 1, pixels.
pub(crate) const GLYPH_PX: u32 = 8;

/// The bitmap of `ch`: row `r`, bit `c` (least significant first) set where the glyph is
/// inked; `None` for characters the font lacks (they are skipped, not boxed).
fn glyph(ch: char) -> Option<[u8; 8]> {
    font8x8::BASIC_FONTS
        .get(ch)
        .or_else(|| font8x8::LATIN_FONTS.get(ch))
        .or_else(|| font8x8::GREEK_FONTS.get(ch))
}

/// How many glyph cells `text` takes (characters the font lacks take none).
pub(crate) fn text_cells(text: &str) -> u32 {
    text.chars().filter(|&c| glyph(c).is_some()).count() as u32
}

/// Draws `text` with its top-left corner at `(x_px, y_px)`, each font pixel a `scale` ×
/// `scale` square; with `upward`, the text is turned a quarter counter-clockwise and runs up
/// from `(x_px, y_px)`, then its bottom-left corner. Pixels outside the image are clipped.
pub(crate) fn draw_text(
    image: &mut RgbImage,
    text: &str,
    (x_px, y_px): (i64, i64),
    scale: u32,
    rgb: [u8; 3],
    upward: bool,
) {
    let (w, h) = (i64::from(image.width()), i64::from(image.height()));
    let s = i64::from(scale);
    let cell = i64::from(GLYPH_PX) * s;
    for (k, bits) in text.chars().filter_map(glyph).enumerate() {
        for (row, line) in bits.iter().enumerate() {
            for col in 0..8 {
                if line >> col & 1 == 0 {
                    continue;
                }
                // (u along the text, v down the glyph), in image pixels.
                let (u, v) = (k as i64 * cell + col * s, row as i64 * s);
                for dy in 0..s {
                    for dx in 0..s {
                        let (x, y) = if upward {
                            (x_px + v + dy, y_px - u - dx)
                        } else {
                            (x_px + u + dx, y_px + v + dy)
                        };
                        if (0..w).contains(&x) && (0..h).contains(&y) {
                            image.put_pixel(x as u32, y as u32, Rgb(rgb));
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inked(image: &RgbImage) -> Vec<(u32, u32)> {
        image
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0 == [0, 0, 0])
            .map(|(x, y, _)| (x, y))
            .collect()
    }

    #[test]
    fn upward_text_is_the_upright_text_turned_a_quarter() {
        let mut upright = RgbImage::from_pixel(40, 40, Rgb([255; 3]));
        let mut turned = upright.clone();
        draw_text(&mut upright, "Fτ", (0, 0), 2, [0, 0, 0], false);
        draw_text(&mut turned, "Fτ", (0, 39), 2, [0, 0, 0], true);
        let a = inked(&upright);
        assert!(!a.is_empty() && a.iter().all(|&(x, y)| x < 32 && y < 16), "two glyphs of 16 px");
        // (x, y) upright lands at (y, 39 - x) turned.
        let mut expected: Vec<(u32, u32)> = a.iter().map(|&(x, y)| (y, 39 - x)).collect();
        let mut got = inked(&turned);
        expected.sort_unstable();
        got.sort_unstable();
        assert_eq!(got, expected);
        assert_eq!(text_cells("τ2 \u{2014}"), 3, "the em dash is not in the font");
    }
}
