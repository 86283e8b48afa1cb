//! Pictures of registrations: the clouds before and after, splatted with depth shading, in
//! panels that share one camera, with the errors written in the image.
//!
//! ```
//! use msreg_bench::render::{RegistrationView, RenderConfig, render_registration};
//! use msreg_geometry::PointCloud;
//! use nalgebra::{Isometry3, Point3};
//!
//! let plane = PointCloud::new(
//!     (0..400).map(|i| Point3::new((i % 20) as f32 * 0.05, (i / 20) as f32 * 0.05, 0.0)).collect(),
//! );
//! let view = RegistrationView {
//!     src: &plane,
//!     tgt: &plane,
//!     t_tgt_from_src_estimate: Isometry3::identity(),
//!     t_tgt_from_src_truth: None,
//!     caption: vec!["a plane on itself".into()],
//! };
//! let image = render_registration(&view, &RenderConfig::standard())?;
//! assert_eq!(image.width(), 2 * RenderConfig::standard().panel_width_px);
//! # Ok::<(), msreg_bench::Error>(())
//! ```

mod camera;
mod canvas;

use std::path::Path;

use image::RgbImage;
use msreg_geometry::PointCloud;
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use nalgebra::{Isometry3, Point3};

use crate::error::{Error, Result};
use camera::Camera;
use canvas::Canvas;

/// Source colour: Okabe–Ito orange (colour-blind safe against the blue).
pub const SOURCE_RGB: [u8; 3] = [230, 159, 0];
/// Target colour: Okabe–Ito blue.
pub const TARGET_RGB: [u8; 3] = [0, 114, 178];
const BACKGROUND_RGB: [u8; 3] = [255, 255, 255];
const TEXT_RGB: [u8; 3] = [20, 20, 20];
const SEPARATOR_RGB: [u8; 3] = [180, 180, 180];

/// Image layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderConfig {
    /// Width of one panel, pixels.
    pub panel_width_px: u32,
    /// Height of one panel, pixels.
    pub panel_height_px: u32,
    /// Half-size of a point's square splat, pixels (0: one pixel).
    pub point_radius_px: u32,
    /// Scale of the 8×8 bitmap font.
    pub text_scale: u32,
}

impl RenderConfig {
    /// 640 × 480 panels, 3 × 3 splats, 16-pixel text.
    pub fn standard() -> Self {
        Self { panel_width_px: 640, panel_height_px: 480, point_radius_px: 1, text_scale: 2 }
    }
}

/// What to draw: two clouds, the estimated transform and optionally the true one.
#[derive(Debug, Clone)]
pub struct RegistrationView<'a> {
    /// The source cloud, in its own frame.
    pub src: &'a PointCloud,
    /// The target cloud.
    pub tgt: &'a PointCloud,
    /// The estimate.
    pub t_tgt_from_src_estimate: Isometry3<f64>,
    /// The ground truth, if known: adds a third panel and the errors.
    pub t_tgt_from_src_truth: Option<Isometry3<f64>>,
    /// Lines written under the panels (e.g. the inlier count).
    pub caption: Vec<String>,
}

/// Renders the panels side by side: "as given" (both clouds in their own frames, overlaid),
/// "estimate" (the source moved by the estimate) and, with a ground truth, "ground truth".
/// Every panel uses one camera: its axes are the principal axes of the target and the aligned
/// source, it looks from the target's frame origin (the sensor, for scans in their sensor
/// frame), and it frames what every panel shows.
///
/// # Errors
/// [`Error::Render`] if either cloud has fewer than 3 points or the layout is empty.
pub fn render_registration(view: &RegistrationView<'_>, config: &RenderConfig) -> Result<RgbImage> {
    if config.panel_width_px == 0 || config.panel_height_px == 0 {
        return Err(Error::Render("panels must be at least one pixel wide and high".into()));
    }
    let to_f64 = |c: &PointCloud, t: &Isometry3<f64>| -> Vec<Point3<f64>> {
        c.positions().iter().map(|p| t * p.cast::<f64>()).collect()
    };
    let tgt = to_f64(view.tgt, &Isometry3::identity());
    let mut panels = vec![
        ("as given", to_f64(view.src, &Isometry3::identity())),
        ("estimate", to_f64(view.src, &view.t_tgt_from_src_estimate)),
    ];
    if let Some(truth) = &view.t_tgt_from_src_truth {
        panels.push(("ground truth", to_f64(view.src, truth)));
    }
    let fit_points: Vec<Point3<f64>> = tgt.iter().chain(&panels[1].1).copied().collect();
    if view.src.len() < 3 || view.tgt.len() < 3 {
        return Err(Error::Render(format!(
            "need at least 3 points per cloud, got {} and {}",
            view.src.len(),
            view.tgt.len()
        )));
    }
    let (w, h) = (config.panel_width_px, config.panel_height_px);
    let framed: Vec<Point3<f64>> =
        tgt.iter().chain(panels.iter().flat_map(|(_, p)| p.iter())).copied().collect();
    let camera = Camera::fit(&fit_points, &framed, &Point3::origin(), w, h)
        .ok_or_else(|| Error::Render("cannot fit a camera to the clouds".into()))?;
    let (lo, hi) = fit_points
        .iter()
        .map(|p| camera.project(p).nearness_m)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| (lo.min(d), hi.max(d)));
    let depth_span = (hi - lo).max(1e-9);
    let line_h = 10 * config.text_scale;
    let caption_lines = caption_lines(view);
    let footer_h = line_h * caption_lines.len() as u32 + config.text_scale * 4;
    let mut out =
        RgbImage::from_pixel(w * panels.len() as u32, h + footer_h, image::Rgb(BACKGROUND_RGB));
    for (k, (title, src)) in panels.iter().enumerate() {
        let mut canvas = Canvas::new(w, h, BACKGROUND_RGB);
        for (points, color) in [(&tgt, TARGET_RGB), (src, SOURCE_RGB)] {
            for p in points.iter() {
                let q = camera.project(p);
                // Nearer points are brighter: 45 % at the far end of the fitted range.
                let shade = 0.45 + 0.55 * ((q.nearness_m - lo) / depth_span).clamp(0.0, 1.0);
                canvas.splat(&q, color, shade, i64::from(config.point_radius_px));
            }
        }
        canvas.text(
            title,
            config.text_scale * 4,
            config.text_scale * 4,
            config.text_scale,
            TEXT_RGB,
        );
        if k > 0 {
            canvas.vertical_rule(0, SEPARATOR_RGB);
        }
        image::imageops::overlay(&mut out, &canvas.into_image(), i64::from(w) * k as i64, 0);
    }
    let mut footer = Canvas::new(out.width(), footer_h, BACKGROUND_RGB);
    for (i, line) in caption_lines.iter().enumerate() {
        footer.text(
            line,
            config.text_scale * 4,
            config.text_scale * 2 + line_h * i as u32,
            config.text_scale,
            TEXT_RGB,
        );
    }
    image::imageops::overlay(&mut out, &footer.into_image(), 0, i64::from(h));
    Ok(out)
}

fn caption_lines(view: &RegistrationView<'_>) -> Vec<String> {
    let mut lines = vec![format!(
        "source (orange) {} points, target (blue) {} points",
        view.src.len(),
        view.tgt.len()
    )];
    if let Some(truth) = &view.t_tgt_from_src_truth {
        lines.push(format!(
            "rotation error {:.2} deg, translation error {:.3} m",
            rotation_error_deg(&view.t_tgt_from_src_estimate, truth),
            translation_error_m(&view.t_tgt_from_src_estimate, truth)
        ));
    }
    lines.extend(view.caption.iter().cloned());
    lines
}

/// Writes `image` as a PNG file.
///
/// # Errors
/// [`Error::Io`] if the file cannot be written.
pub fn save_png(image: &RgbImage, path: &Path) -> Result<()> {
    image
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| Error::Io { path: path.to_path_buf(), source: std::io::Error::other(e) })
}
