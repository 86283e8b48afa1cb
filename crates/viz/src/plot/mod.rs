//! Charts of evaluation results, drawn from one layout as SVG (for documents) and as PNG
//! (for anything that shows images): line charts (feature-match recall against τ2, histograms
//! drawn as step lines so that several methods overlay) and horizontal grouped bar charts
//! (success rate per scene, one bar per method).
//!
//! ```
//! use msreg_viz::plot::{Chart, Curve, LineChart};
//!
//! let chart = Chart::Lines(LineChart {
//!     title: "FMR against τ2".into(),
//!     x_label: "τ2".into(),
//!     y_label: "FMR".into(),
//!     y_max: 1.0,
//!     curves: vec![Curve { label: "fpfh".into(), points: vec![(0.0, 1.0), (0.2, 0.4)] }],
//! });
//! assert!(chart.to_svg()?.contains("<polyline"));
//! let png = chart.to_image()?;
//! assert_eq!(png.width(), 2 * 720);
//! # Ok::<(), msreg_viz::Error>(())
//! ```

mod layout;
mod raster;
mod svg;

use std::path::Path;

use image::RgbImage;

use crate::error::{Error, Result};

/// One line: a legend label and its `(x, y)` points in drawing order.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Legend text.
    pub label: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
}

/// A chart of lines over x from 0 to the largest x and y from 0 to `y_max`.
#[derive(Debug, Clone, PartialEq)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// Top of the vertical axis (values above are drawn at the top).
    pub y_max: f64,
    /// The lines, one legend entry each.
    pub curves: Vec<Curve>,
}

/// One method's bars of a [`BarChart`]: one value per category, `None` where the method has
/// no value (no bar is drawn, which is not the same as a zero).
#[derive(Debug, Clone, PartialEq)]
pub struct BarSeries {
    /// Legend text.
    pub label: String,
    /// One value per category.
    pub values: Vec<Option<f64>>,
}

/// Horizontal grouped bars: one row per category, one bar per series in each row, values
/// from 0 to `value_max`.
#[derive(Debug, Clone, PartialEq)]
pub struct BarChart {
    /// Title above the plot.
    pub title: String,
    /// Label of the value axis.
    pub value_label: String,
    /// Right end of the value axis.
    pub value_max: f64,
    /// Row labels, top to bottom.
    pub categories: Vec<String>,
    /// The series, one legend entry each.
    pub series: Vec<BarSeries>,
}

/// A chart of either kind.
#[derive(Debug, Clone, PartialEq)]
pub enum Chart {
    /// Lines.
    Lines(LineChart),
    /// Horizontal grouped bars.
    Bars(BarChart),
}

impl Chart {
    /// The chart as an SVG document (text in the viewer's sans-serif font).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if the chart is empty or holds a non-finite value, a series
    /// whose length differs from the categories, or a non-positive axis maximum.
    pub fn to_svg(&self) -> Result<String> {
        Ok(svg::to_svg(&layout::lay_out(self)?))
    }

    /// The chart as an RGB image at twice the SVG's size (text in the 8 × 8 bitmap font).
    ///
    /// # Errors
    /// As [`Chart::to_svg`].
    pub fn to_image(&self) -> Result<RgbImage> {
        raster::to_image(&layout::lay_out(self)?, raster::DEVICE_SCALE)
    }

    /// Writes `<stem>.svg` and `<stem>.png` (creating the folder) and returns both paths.
    /// The extensions are appended, so a stem with dots keeps them.
    ///
    /// # Errors
    /// As [`Chart::to_svg`], and [`Error::Io`] if a file cannot be written.
    pub fn save(&self, stem: &Path) -> Result<[std::path::PathBuf; 2]> {
        // Appended, not `with_extension`: a stem may hold dots ("scans.v2-fmr").
        let with_ext = |ext: &str| {
            let mut name = stem.as_os_str().to_owned();
            name.push(ext);
            std::path::PathBuf::from(name)
        };
        let (svg_path, png_path) = (with_ext(".svg"), with_ext(".png"));
        if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|source| Error::Io { path: dir.to_path_buf(), source })?;
        }
        std::fs::write(&svg_path, self.to_svg()?)
            .map_err(|source| Error::Io { path: svg_path.clone(), source })?;
        crate::render::save_png(&self.to_image()?, &png_path)?;
        Ok([svg_path, png_path])
    }
}

/// The histogram of `values` over `bins` equal bins of [0, 1] as a step line: y is the
/// fraction of values in each bin (values outside [0, 1] count in the end bins), so curves
/// of methods evaluated on different numbers of pairs compare.
///
/// # Errors
/// [`Error::InvalidInput`] for no values, zero bins or a non-finite value.
pub fn histogram_curve(label: &str, values: &[f64], bins: usize) -> Result<Curve> {
    let invalid = |reason: &str| Error::InvalidInput { what: "histogram", reason: reason.into() };
    if values.is_empty() || bins == 0 {
        return Err(invalid("needs at least one value and one bin"));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(invalid("values must be finite"));
    }
    let mut counts = vec![0usize; bins];
    for v in values {
        let k = (v.clamp(0.0, 1.0) * bins as f64).floor() as usize;
        counts[k.min(bins - 1)] += 1;
    }
    let width = 1.0 / bins as f64;
    let mut points = Vec::with_capacity(2 * bins + 2);
    points.push((0.0, 0.0));
    for (k, &n) in counts.iter().enumerate() {
        let y = n as f64 / values.len() as f64;
        points.push((k as f64 * width, y));
        points.push(((k + 1) as f64 * width, y));
    }
    points.push((1.0, 0.0));
    Ok(Curve { label: label.into(), points })
}

/// The smallest of 0.1, 0.2, …, 1.0 (then whole numbers) at or above `v`: an axis top that
/// keeps the ticks round.
pub fn round_axis_max(v: f64) -> f64 {
    if !v.is_finite() || v <= 0.0 {
        return 1.0;
    }
    if v <= 1.0 { ((v * 10.0 - 1e-9).ceil() / 10.0).max(0.1) } else { (v - 1e-9).ceil() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_fractions_sum_to_one_and_the_steps_follow_the_bins() {
        let c = histogram_curve("m", &[0.0, 0.05, 0.12, 0.99, 1.0, 1.5, -0.2], 10).unwrap();
        assert_eq!(c.points.len(), 22);
        let per_bin: Vec<f64> = c.points[1..21].chunks(2).map(|p| p[0].1).collect();
        assert!((per_bin.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((per_bin[0] - 3.0 / 7.0).abs() < 1e-12, "0, 0.05 and -0.2");
        assert!((per_bin[1] - 1.0 / 7.0).abs() < 1e-12);
        assert!((per_bin[9] - 3.0 / 7.0).abs() < 1e-12, "0.99, 1 and 1.5");
        assert_eq!((c.points[3].0, c.points[4].0), (0.1, 0.2));
        assert!(histogram_curve("m", &[], 10).is_err());
        assert!(histogram_curve("m", &[f64::NAN], 10).is_err());
        assert!(histogram_curve("m", &[0.5], 0).is_err());
    }

    #[test]
    fn axis_tops_are_round() {
        assert_eq!(round_axis_max(0.23), 0.3);
        assert_eq!(round_axis_max(0.3), 0.3);
        assert_eq!(round_axis_max(0.01), 0.1);
        assert_eq!(round_axis_max(1.0), 1.0);
        assert_eq!(round_axis_max(2.5), 3.0);
        assert_eq!(round_axis_max(0.0), 1.0);
        assert_eq!(round_axis_max(f64::NAN), 1.0);
    }
}
