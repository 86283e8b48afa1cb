//! Chart → marks: every line, box and label of a chart in logical pixels, shared by the SVG
//! and the raster back ends so that both show the same picture.

use super::{BarChart, Chart, LineChart};
use crate::error::{Error, Result};

/// Okabe–Ito colours (distinguishable with the common colour-vision deficiencies), in the
/// order series take them.
pub(crate) const PALETTE: [[u8; 3]; 7] = [
    [0, 114, 178],
    [230, 159, 0],
    [0, 158, 115],
    [213, 94, 0],
    [86, 180, 233],
    [204, 121, 167],
    [0, 0, 0],
];
const INK: [u8; 3] = [20, 20, 20];
const GRID: [u8; 3] = [225, 225, 225];

/// Width of the whole chart, logical pixels.
pub(crate) const WIDTH: f64 = 720.0;
/// Width one character of small text takes (the bitmap font's cell: layouts that fit it fit
/// the narrower SVG font too).
pub(crate) const CHAR_W: f64 = 8.0;
const LEGEND_W: f64 = 180.0;
const TOP: f64 = 44.0;
const BOTTOM: f64 = 56.0;
const TICKS: u32 = 5;
const LEGEND_CHARS: usize = 18;
const CATEGORY_CHARS: usize = 28;

/// Where a label's anchor point lies along it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Anchor {
    /// The anchor is the label's start.
    Start,
    /// Its centre.
    Middle,
    /// Its end.
    End,
}

/// Small (ticks, legend) or large (title) text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum TextSize {
    /// 8 logical pixels high.
    Small,
    /// 12 logical pixels high.
    Large,
}

/// One thing to draw, in logical pixels with y down.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Mark {
    /// A polyline, solid or dashed (`dash`: alternating on / off lengths).
    Line { points: Vec<(f64, f64)>, rgb: [u8; 3], width: f64, dash: Option<[f64; 2]> },
    /// A filled axis-aligned box.
    Rect { x: f64, y: f64, w: f64, h: f64, rgb: [u8; 3] },
    /// A label centred vertically on `y`, anchored horizontally at `x`; `upward` turns it a
    /// quarter counter-clockwise about `(x, y)`.
    Text {
        x: f64,
        y: f64,
        text: String,
        size: TextSize,
        anchor: Anchor,
        upward: bool,
        rgb: [u8; 3],
    },
}

/// A chart's size and marks, back to front.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Layout {
    pub(crate) width: f64,
    pub(crate) height: f64,
    pub(crate) marks: Vec<Mark>,
}

/// The dash of the `k`-th curve: solid, then ever shorter dashes, so that curves that
/// coincide (two estimators on one descriptor share its FMR) all stay visible.
fn dash(k: usize) -> Option<[f64; 2]> {
    match k {
        0 => None,
        k => Some([12.0 / k as f64, 4.0 + 2.0 * k as f64]),
    }
}

/// A light grid line behind the data.
fn grid_line(from: (f64, f64), to: (f64, f64)) -> Mark {
    Mark::Line { points: vec![from, to], rgb: GRID, width: 1.0, dash: None }
}

/// The centre height and colour of the `k`-th legend entry.
fn legend_row(top: f64, k: usize) -> (f64, [u8; 3]) {
    (top + 8.0 + 18.0 * k as f64, PALETTE[k % PALETTE.len()])
}

fn invalid(reason: String) -> Error {
    Error::InvalidInput { what: "chart", reason }
}

fn text(x: f64, y: f64, s: &str, anchor: Anchor) -> Mark {
    Mark::Text { x, y, text: s.into(), size: TextSize::Small, anchor, upward: false, rgb: INK }
}

/// `s` cut to `max` characters, ".." marking the cut.
fn clip(s: &str, max: usize) -> String {
    if s.chars().count() <= max {
        s.into()
    } else {
        s.chars().take(max - 2).collect::<String>() + ".."
    }
}

fn tick_label(v: f64, top: f64) -> String {
    if top >= 2.0 {
        format!("{v:.0}")
    } else if top >= 0.5 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// Lays `chart` out.
pub(crate) fn lay_out(chart: &Chart) -> Result<Layout> {
    match chart {
        Chart::Lines(c) => lines(c),
        Chart::Bars(c) => bars(c),
    }
}

fn check_top(v: f64, what: &str) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(format!("{what} must be positive, got {v}")))
    }
}

/// Title, legend and the two axis lines shared by both kinds.
fn frame(
    title: &str,
    labels: &[(String, Mark)],
    (left, right, top, bottom): (f64, f64, f64, f64),
) -> Vec<Mark> {
    let mut marks = vec![Mark::Text {
        x: (left + right) / 2.0,
        y: 20.0,
        text: title.into(),
        size: TextSize::Large,
        anchor: Anchor::Middle,
        upward: false,
        rgb: INK,
    }];
    for (k, (label, swatch)) in labels.iter().enumerate() {
        let (y, _) = legend_row(top, k);
        marks.push(swatch.clone());
        marks.push(text(right + 48.0, y, &clip(label, LEGEND_CHARS), Anchor::Start));
    }
    marks.push(Mark::Line {
        points: vec![(left, top), (left, bottom), (right, bottom)],
        rgb: INK,
        width: 1.0,
        dash: None,
    });
    marks
}

fn lines(c: &LineChart) -> Result<Layout> {
    if c.curves.is_empty() || c.curves.iter().any(|k| k.points.is_empty()) {
        return Err(invalid("a line chart needs curves with points".into()));
    }
    if c.curves.iter().flat_map(|k| &k.points).any(|p| !p.0.is_finite() || !p.1.is_finite()) {
        return Err(invalid("every point must be finite".into()));
    }
    check_top(c.y_max, "y_max")?;
    let x_max = c.curves.iter().flat_map(|k| k.points.iter().map(|p| p.0)).fold(0.0, f64::max);
    let x_max = if x_max > 0.0 { x_max } else { 1.0 };
    let height = 400.0;
    let (left, right, top, bottom) = (64.0, WIDTH - LEGEND_W, TOP, height - BOTTOM);
    let px = |x: f64| left + x.clamp(0.0, x_max) / x_max * (right - left);
    let py = |y: f64| bottom - y.clamp(0.0, c.y_max) / c.y_max * (bottom - top);
    let mut marks = Vec::new();
    for i in 0..=TICKS {
        let f = f64::from(i) / f64::from(TICKS);
        let (xv, yv) = (f * x_max, f * c.y_max);
        if i > 0 {
            marks.push(grid_line((left, py(yv)), (right, py(yv))));
        }
        marks.push(text(left - 6.0, py(yv), &tick_label(yv, c.y_max), Anchor::End));
        marks.push(text(px(xv), bottom + 12.0, &tick_label(xv, x_max), Anchor::Middle));
    }
    let legend: Vec<(String, Mark)> = c
        .curves
        .iter()
        .enumerate()
        .map(|(k, curve)| {
            let (y, rgb) = legend_row(top, k);
            let swatch = vec![(right + 16.0, y), (right + 42.0, y)];
            (curve.label.clone(), Mark::Line { points: swatch, rgb, width: 3.0, dash: dash(k) })
        })
        .collect();
    marks.extend(frame(&c.title, &legend, (left, right, top, bottom)));
    for (k, curve) in c.curves.iter().enumerate() {
        let points = curve.points.iter().map(|&(x, y)| (px(x), py(y))).collect();
        marks.push(Mark::Line {
            points,
            rgb: PALETTE[k % PALETTE.len()],
            width: 2.0,
            dash: dash(k),
        });
    }
    marks.push(text((left + right) / 2.0, height - 18.0, &c.x_label, Anchor::Middle));
    marks.push(Mark::Text {
        x: 16.0,
        y: (top + bottom) / 2.0,
        text: c.y_label.clone(),
        size: TextSize::Small,
        anchor: Anchor::Middle,
        upward: true,
        rgb: INK,
    });
    Ok(Layout { width: WIDTH, height, marks })
}

/// Bar thickness and the gap between rows, logical pixels.
const BAR_H: f64 = 12.0;
const ROW_GAP: f64 = 10.0;

fn bars(c: &BarChart) -> Result<Layout> {
    if c.categories.is_empty() || c.series.is_empty() {
        return Err(invalid("a bar chart needs categories and series".into()));
    }
    if let Some(s) = c.series.iter().find(|s| s.values.len() != c.categories.len()) {
        return Err(invalid(format!(
            "series {} has {} values for {} categories",
            s.label,
            s.values.len(),
            c.categories.len()
        )));
    }
    if c.series.iter().flat_map(|s| &s.values).flatten().any(|v| !v.is_finite()) {
        return Err(invalid("every value must be finite".into()));
    }
    check_top(c.value_max, "value_max")?;
    let label_chars =
        c.categories.iter().map(|s| s.chars().count().min(CATEGORY_CHARS)).max().unwrap_or(0);
    let left = 16.0 + CHAR_W * label_chars as f64;
    let right = (WIDTH - LEGEND_W).max(left + 200.0);
    let row_h = BAR_H * c.series.len() as f64 + ROW_GAP;
    let (top, bottom) = (TOP, TOP + ROW_GAP + row_h * c.categories.len() as f64);
    let height = bottom + BOTTOM;
    let width = right + LEGEND_W;
    let px = |v: f64| left + v.clamp(0.0, c.value_max) / c.value_max * (right - left);
    let mut marks = Vec::new();
    for i in 0..=TICKS {
        let v = f64::from(i) / f64::from(TICKS) * c.value_max;
        if i > 0 {
            marks.push(grid_line((px(v), top), (px(v), bottom)));
        }
        marks.push(text(px(v), bottom + 12.0, &tick_label(v, c.value_max), Anchor::Middle));
    }
    let legend: Vec<(String, Mark)> = c
        .series
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let (y, rgb) = legend_row(top, k);
            (s.label.clone(), Mark::Rect { x: right + 20.0, y: y - 4.0, w: 20.0, h: 8.0, rgb })
        })
        .collect();
    marks.extend(frame(&c.title, &legend, (left, right, top, bottom)));
    for (row, category) in c.categories.iter().enumerate() {
        let y0 = top + ROW_GAP + row_h * row as f64;
        marks.push(text(
            left - 6.0,
            y0 + row_h / 2.0 - ROW_GAP / 2.0,
            &clip(category, CATEGORY_CHARS),
            Anchor::End,
        ));
        for (k, s) in c.series.iter().enumerate() {
            let Some(v) = s.values[row] else { continue };
            let y = y0 + BAR_H * k as f64;
            marks.push(Mark::Rect {
                x: left,
                y,
                w: px(v) - left,
                h: BAR_H - 2.0,
                rgb: PALETTE[k % PALETTE.len()],
            });
            // The value after the bar, or inside its end in white where it would run into
            // the legend.
            let label = tick_label(v, 0.0);
            let y_mid = y + BAR_H / 2.0 - 1.0;
            if px(v) + 4.0 + CHAR_W * label.len() as f64 <= right + 12.0 {
                marks.push(text(px(v) + 4.0, y_mid, &label, Anchor::Start));
            } else {
                marks.push(Mark::Text {
                    x: px(v) - 4.0,
                    y: y_mid,
                    text: label,
                    size: TextSize::Small,
                    anchor: Anchor::End,
                    upward: false,
                    rgb: [255, 255, 255],
                });
            }
        }
    }
    marks.push(text((left + right) / 2.0, height - 18.0, &c.value_label, Anchor::Middle));
    Ok(Layout { width, height, marks })
}

#[cfg(test)]
mod tests {
    use super::super::{BarSeries, Curve};
    use super::*;

    #[test]
    fn line_points_map_onto_the_axes() {
        let chart = Chart::Lines(LineChart {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            y_max: 0.5,
            curves: vec![Curve {
                label: "a".into(),
                points: vec![(0.0, 0.0), (2.0, 0.5), (1.0, 9.0)],
            }],
        });
        let layout = lay_out(&chart).unwrap();
        let data = layout
            .marks
            .iter()
            .rev()
            .find_map(|m| match m {
                Mark::Line { points, width, .. } if *width == 2.0 => Some(points.clone()),
                _ => None,
            })
            .unwrap();
        // x 0 → 64, 2 (the largest) → 540; y 0 → 344, 0.5 (and above) → 44.
        assert_eq!(data, vec![(64.0, 344.0), (540.0, 44.0), (302.0, 44.0)]);
        assert!(layout.marks.iter().any(|m| matches!(m, Mark::Text { text, .. } if text == "0.5")));
    }

    #[test]
    fn bars_get_one_row_per_category_and_skip_missing_values() {
        let chart = Chart::Bars(BarChart {
            title: "t".into(),
            value_label: "v".into(),
            value_max: 1.0,
            categories: vec!["kitchen".into(), "all".into()],
            series: vec![
                BarSeries { label: "a".into(), values: vec![Some(0.5), Some(1.0)] },
                BarSeries { label: "b".into(), values: vec![None, Some(0.25)] },
            ],
        });
        let layout = lay_out(&chart).unwrap();
        let bars: Vec<(f64, f64)> = layout
            .marks
            .iter()
            .filter_map(|m| match m {
                Mark::Rect { y, w, h, .. } if (*h - (BAR_H - 2.0)).abs() < 1e-9 => Some((*y, *w)),
                _ => None,
            })
            .collect();
        // left = 16 + 8·7 = 72, right = 540: the full bar is 468 px.
        assert_eq!(bars, vec![(54.0, 234.0), (88.0, 468.0), (100.0, 117.0)]);
        assert_eq!(layout.height, 44.0 + 10.0 + 34.0 * 2.0 + 56.0);
        let bad = Chart::Bars(BarChart {
            series: vec![BarSeries { label: "a".into(), values: vec![Some(0.5)] }],
            ..match chart {
                Chart::Bars(b) => b,
                Chart::Lines(_) => unreachable!(),
            }
        });
        assert!(lay_out(&bad).is_err());
    }

    #[test]
    fn empty_or_non_finite_charts_are_errors() {
        let mut c = LineChart {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            y_max: 1.0,
            curves: vec![],
        };
        assert!(lay_out(&Chart::Lines(c.clone())).is_err());
        c.curves.push(Curve { label: "a".into(), points: vec![(0.0, f64::INFINITY)] });
        assert!(lay_out(&Chart::Lines(c.clone())).is_err());
        c.curves[0].points = vec![(0.0, 0.5)];
        c.y_max = 0.0;
        assert!(lay_out(&Chart::Lines(c)).is_err());
    }
}
