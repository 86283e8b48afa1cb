//! An RGB canvas with a depth buffer: depth-shaded point splats and bitmap text.

use image::{Rgb, RgbImage};

use super::camera::Projected;

/// Pixels and, per pixel, the nearness of the splat that painted it.
pub(crate) struct Canvas {
    image: RgbImage,
    nearness: Vec<f64>,
    background: [u8; 3],
}

impl Canvas {
    /// A canvas filled with `background`.
    pub(crate) fn new(width_px: u32, height_px: u32, background: [u8; 3]) -> Self {
        Self {
            image: RgbImage::from_pixel(width_px, height_px, Rgb(background)),
            nearness: vec![f64::NEG_INFINITY; width_px as usize * height_px as usize],
            background,
        }
    }

    /// Paints a square splat of half-size `radius_px` in `color` shaded by `shade` (0 dark, 1
    /// full colour), unless something nearer is already there.
    pub(crate) fn splat(&mut self, p: &Projected, color: [u8; 3], shade: f64, radius_px: i64) {
        let (w, h) = (i64::from(self.image.width()), i64::from(self.image.height()));
        let (cx, cy) = (p.x_px.floor() as i64, p.y_px.floor() as i64);
        let shaded = color.map(|c| (f64::from(c) * shade.clamp(0.0, 1.0)).round() as u8);
        for y in (cy - radius_px).max(0)..=(cy + radius_px).min(h - 1) {
            for x in (cx - radius_px).max(0)..=(cx + radius_px).min(w - 1) {
                let k = (y * w + x) as usize;
                if p.nearness_m > self.nearness[k] {
                    self.nearness[k] = p.nearness_m;
                    self.image.put_pixel(x as u32, y as u32, Rgb(shaded));
                }
            }
        }
    }

    /// Writes `text` with its top-left corner at `(x_px, y_px)` on a background-coloured box
    /// (so it stays legible over points), each 8×8 glyph scaled by `scale`; characters outside
    /// the font are skipped.
    pub(crate) fn text(&mut self, text: &str, x_px: u32, y_px: u32, scale: u32, color: [u8; 3]) {
        let pad = scale;
        let box_w = crate::glyphs::GLYPH_PX * scale * crate::glyphs::text_cells(text) + 2 * pad;
        for y in y_px.saturating_sub(pad)..(y_px + 8 * scale + pad).min(self.image.height()) {
            for x in
                x_px.saturating_sub(pad)..(x_px.saturating_sub(pad) + box_w).min(self.image.width())
            {
                self.image.put_pixel(x, y, Rgb(self.background));
            }
        }
        crate::glyphs::draw_text(
            &mut self.image,
            text,
            (i64::from(x_px), i64::from(y_px)),
            scale,
            color,
            false,
        );
    }

    /// Draws a one-pixel vertical line at column `x_px` (panel separators).
    pub(crate) fn vertical_rule(&mut self, x_px: u32, color: [u8; 3]) {
        if x_px < self.image.width() {
            for y in 0..self.image.height() {
                self.image.put_pixel(x_px, y, Rgb(color));
            }
        }
    }

    /// The painted image.
    pub(crate) fn into_image(self) -> RgbImage {
        self.image
    }
}
