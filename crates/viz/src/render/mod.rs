//! Pictures of registrations: the clouds before and after, splatted with depth shading, in
//! panels that share one camera, with the errors written in the image.
//!
//! ```
//! use msreg_viz::render::{RegistrationView, RenderConfig, render_registration};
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
//! # Ok::<(), msreg_viz::Error>(())
//! ```

mod camera;
mod canvas;

use std::path::Path;

use image::RgbImage;
use msreg_geometry::PointCloud;
use msreg_geometry::transform::{rotation_error_deg, translation_error_m};
use nalgebra::{Isometry3, Point3};

use crate::error::{Error, Result};
use camera::{Camera, Projected};
use canvas::Canvas;

/// Source colour: Okabe–Ito orange (colour-blind safe against the blue).
pub const SOURCE_RGB: [u8; 3] = [230, 159, 0];
/// Target colour: Okabe–Ito blue.
pub const TARGET_RGB: [u8; 3] = [0, 114, 178];
const BACKGROUND_RGB: [u8; 3] = [255, 255, 255];
const TEXT_RGB: [u8; 3] = [20, 20, 20];
const SEPARATOR_RGB: [u8; 3] = [180, 180, 180];
const GREY_RGB: [u8; 3] = [150, 150, 150];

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
    let canvases = panels
        .iter()
        .map(|(title, src)| {
            let mut canvas = Canvas::new(w, h, BACKGROUND_RGB);
            for (points, color) in [(&tgt, TARGET_RGB), (src, SOURCE_RGB)] {
                for p in points.iter() {
                    let q = camera.project(p);
                    // Nearer points are brighter: 45 % at the far end of the fitted range.
                    let shade = 0.45 + 0.55 * ((q.nearness_m - lo) / depth_span).clamp(0.0, 1.0);
                    canvas.splat(&q, color, shade, i64::from(config.point_radius_px));
                }
            }
            (*title, canvas)
        })
        .collect();
    Ok(compose(canvases, &caption_lines(view), config))
}

/// Lays `panels` out side by side with their titles and separators, and `caption` under them.
fn compose(panels: Vec<(&str, Canvas)>, caption: &[String], config: &RenderConfig) -> RgbImage {
    let (w, h, ts) = (config.panel_width_px, config.panel_height_px, config.text_scale);
    let line_h = 10 * ts;
    let footer_h = line_h * caption.len() as u32 + ts * 4;
    let mut out =
        RgbImage::from_pixel(w * panels.len() as u32, h + footer_h, image::Rgb(BACKGROUND_RGB));
    for (k, (title, mut canvas)) in panels.into_iter().enumerate() {
        canvas.text(title, ts * 4, ts * 4, ts, TEXT_RGB);
        if k > 0 {
            canvas.vertical_rule(0, SEPARATOR_RGB);
        }
        image::imageops::overlay(&mut out, &canvas.into_image(), i64::from(w) * k as i64, 0);
    }
    let mut footer = Canvas::new(out.width(), footer_h, BACKGROUND_RGB);
    for (i, line) in caption.iter().enumerate() {
        footer.text(line, ts * 4, ts * 2 + line_h * i as u32, ts, TEXT_RGB);
    }
    image::imageops::overlay(&mut out, &footer.into_image(), 0, i64::from(h));
    out
}

/// Renders each `(title, cloud)` in its own panel, side by side, each with its own camera
/// (clouds in unrelated frames, such as the two sides of a UDGE pair), points in the cloud's
/// own colours (grey without colours); grey points are depth-shaded, and points of any other
/// colour are highlighted: drawn on top, a pixel larger, unshaded. `caption` lines go under
/// the panels.
///
/// # Errors
/// [`Error::Render`] for no panel, an empty layout, or a cloud with fewer than 3 points.
pub fn render_coloured_panels(
    panels: &[(&str, &PointCloud)],
    caption: &[String],
    config: &RenderConfig,
) -> Result<RgbImage> {
    let (w, h) = (config.panel_width_px, config.panel_height_px);
    if panels.is_empty() || w == 0 || h == 0 {
        return Err(Error::Render("need at least one panel of at least one pixel".into()));
    }
    let mut canvases = Vec::with_capacity(panels.len());
    for (title, cloud) in panels {
        let points: Vec<Point3<f64>> = cloud.positions().iter().map(|p| p.cast::<f64>()).collect();
        let camera = Camera::fit(&points, &points, &Point3::origin(), w, h).ok_or_else(|| {
            Error::Render(format!("panel {title}: need at least 3 points, got {}", cloud.len()))
        })?;
        let projected: Vec<_> = points.iter().map(|p| camera.project(p)).collect();
        let (lo, hi) = projected.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| {
            (lo.min(q.nearness_m), hi.max(q.nearness_m))
        });
        let span = (hi - lo).max(1e-9);
        let mut canvas = Canvas::new(w, h, BACKGROUND_RGB);
        let is_grey = |c: &[u8; 3]| c[0] == c[1] && c[1] == c[2];
        let color_of = |i: usize| cloud.colors().map_or(GREY_RGB, |c| c[i]);
        for (i, q) in projected.iter().enumerate().filter(|(i, _)| is_grey(&color_of(*i))) {
            let shade = 0.45 + 0.55 * ((q.nearness_m - lo) / span).clamp(0.0, 1.0);
            canvas.splat(q, color_of(i), shade, i64::from(config.point_radius_px));
        }
        // Coloured points are the highlighted ones: on top of the grey ones, a pixel larger.
        for (i, q) in projected.iter().enumerate().filter(|(i, _)| !is_grey(&color_of(*i))) {
            let on_top = Projected { nearness_m: f64::INFINITY, ..*q };
            canvas.splat(&on_top, color_of(i), 1.0, i64::from(config.point_radius_px) + 1);
        }
        canvases.push((*title, canvas));
    }
    Ok(compose(canvases, caption, config))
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

#[cfg(test)]
mod tests {
    use super::*;

    fn square(n: usize, color: Option<[u8; 3]>) -> PointCloud {
        let c = PointCloud::new(
            (0..n * n)
                .map(|i| Point3::new((i % n) as f32 * 0.01, (i / n) as f32 * 0.01, 0.0))
                .collect(),
        );
        match color {
            Some(rgb) => c.with_colors(vec![rgb; n * n]).unwrap(),
            None => c,
        }
    }

    #[test]
    fn coloured_panels_use_the_clouds_colours() {
        let red = square(30, Some([255, 0, 0]));
        let plain = square(30, None);
        let config = RenderConfig {
            panel_width_px: 80,
            panel_height_px: 60,
            point_radius_px: 0,
            text_scale: 1,
        };
        let img =
            render_coloured_panels(&[("a", &red), ("b", &plain)], &["x".into()], &config).unwrap();
        assert_eq!(img.dimensions(), (160, 60 + 14));
        let reddish = |x0: u32| {
            (x0..x0 + 80)
                .flat_map(|x| (0..60).map(move |y| (x, y)))
                .filter(|&(x, y)| {
                    let p = img.get_pixel(x, y).0;
                    p[0] > 100 && p[1] == 0 && p[2] == 0
                })
                .count()
        };
        assert!(reddish(0) > 500, "the red cloud is drawn in red");
        assert_eq!(reddish(80), 0, "the plain cloud is grey");
        assert!(render_coloured_panels(&[], &[], &config).is_err());
        assert!(render_coloured_panels(&[("tiny", &square(1, None))], &[], &config).is_err());
    }

    #[test]
    fn registration_needs_points() {
        let c = square(1, None);
        let view = RegistrationView {
            src: &c,
            tgt: &c,
            t_tgt_from_src_estimate: Isometry3::identity(),
            t_tgt_from_src_truth: None,
            caption: vec![],
        };
        assert!(render_registration(&view, &RenderConfig::standard()).is_err());
    }
}
