//! Marks → an RGB image: shapes antialiased by tiny-skia, labels in the bitmap font.

use image::RgbImage;
use tiny_skia::{Paint, PathBuilder, Pixmap, Rect, Stroke, StrokeDash, Transform};

use super::layout::{Anchor, Layout, Mark, TextSize};
use crate::error::{Error, Result};
use crate::glyphs::{GLYPH_PX, draw_text, text_cells};

/// Image pixels per logical pixel: the bitmap font's 8-pixel glyphs become 16 pixels, about
/// the SVG's 11-pixel text at screen resolution.
pub(super) const DEVICE_SCALE: u32 = 2;

fn paint(rgb: [u8; 3]) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
    p.anti_alias = true;
    p
}

/// Draws `layout` at `scale` image pixels per logical pixel on white.
pub(super) fn to_image(layout: &Layout, scale: u32) -> Result<RgbImage> {
    let (w, h) = (
        (layout.width * f64::from(scale)).ceil() as u32,
        (layout.height * f64::from(scale)).ceil() as u32,
    );
    let mut pixmap = Pixmap::new(w, h)
        .ok_or_else(|| Error::Render(format!("cannot allocate a {w} × {h} chart")))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    let transform = Transform::from_scale(scale as f32, scale as f32);
    // Shapes first, in order; labels go on top, where the shapes cannot cover them.
    for mark in &layout.marks {
        match mark {
            Mark::Line { points, rgb, width, dash } => {
                let mut pb = PathBuilder::new();
                for (k, &(x, y)) in points.iter().enumerate() {
                    if k == 0 {
                        pb.move_to(x as f32, y as f32);
                    } else {
                        pb.line_to(x as f32, y as f32);
                    }
                }
                if let Some(path) = pb.finish() {
                    let dash = dash
                        .and_then(|[on, off]| StrokeDash::new(vec![on as f32, off as f32], 0.0));
                    let stroke = Stroke { width: *width as f32, dash, ..Stroke::default() };
                    pixmap.stroke_path(&path, &paint(*rgb), &stroke, transform, None);
                }
            }
            // A zero bar has no area: tiny-skia accepts its rect but warns when filling it.
            Mark::Rect { w, h, .. } if !(*w > 0.0 && *h > 0.0) => {}
            Mark::Rect { x, y, w, h, rgb } => {
                if let Some(rect) = Rect::from_xywh(*x as f32, *y as f32, *w as f32, *h as f32) {
                    pixmap.fill_rect(rect, &paint(*rgb), transform, None);
                }
            }
            Mark::Text { .. } => {}
        }
    }
    // Opaque white underneath everything, so the premultiplied RGB is the colour itself.
    let rgb: Vec<u8> = pixmap.data().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    let mut image = RgbImage::from_raw(w, h, rgb)
        .ok_or_else(|| Error::Render("chart buffer has the wrong size".into()))?;
    for mark in &layout.marks {
        if let Mark::Text { x, y, text, size, anchor, upward, rgb } = mark {
            let glyph_scale = match size {
                TextSize::Small => scale,
                TextSize::Large => scale * 3 / 2,
            };
            let (cx, cy) = ((x * f64::from(scale)) as i64, (y * f64::from(scale)) as i64);
            let length = i64::from(GLYPH_PX * glyph_scale * text_cells(text));
            let half_height = i64::from(GLYPH_PX * glyph_scale / 2);
            let along = match anchor {
                Anchor::Start => 0,
                Anchor::Middle => length / 2,
                Anchor::End => length,
            };
            let origin = if *upward {
                (cx - half_height, cy + along)
            } else {
                (cx - along, cy - half_height)
            };
            draw_text(&mut image, text, origin, glyph_scale, *rgb, *upward);
        }
    }
    Ok(image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_and_labels_land_where_the_layout_puts_them() {
        let layout = Layout {
            width: 60.0,
            height: 40.0,
            marks: vec![
                Mark::Rect { x: 10.0, y: 10.0, w: 20.0, h: 10.0, rgb: [255, 0, 0] },
                Mark::Line {
                    points: vec![(0.0, 30.0), (60.0, 30.0)],
                    rgb: [0, 0, 255],
                    width: 2.0,
                    dash: None,
                },
                Mark::Text {
                    x: 50.0,
                    y: 10.0,
                    text: "I".into(),
                    size: TextSize::Small,
                    anchor: Anchor::End,
                    upward: false,
                    rgb: [0, 0, 0],
                },
            ],
        };
        let image = to_image(&layout, 2).unwrap();
        assert_eq!(image.dimensions(), (120, 80));
        assert_eq!(image.get_pixel(40, 30).0, [255, 0, 0], "inside the box");
        assert_eq!(image.get_pixel(70, 30).0, [255, 255, 255], "right of the box");
        assert_eq!(image.get_pixel(5, 60).0, [0, 0, 255], "on the line");
        assert_eq!(image.get_pixel(5, 50).0, [255, 255, 255], "above the line");
        // "I" ends at x = 100 and is centred on y = 20: ink only in x 84..100, y 12..28.
        let ink: Vec<(u32, u32)> = image
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0 == [0, 0, 0])
            .map(|(x, y, _)| (x, y))
            .collect();
        assert!(!ink.is_empty());
        assert!(
            ink.iter().all(|&(x, y)| (84..100).contains(&x) && (12..28).contains(&y)),
            "{ink:?}"
        );
    }
}
