//! The comparison charts of `cargo xtask eval`: every method evaluated on one dataset folder,
//! side by side — feature-match recall against τ2, registration success per scene, and the
//! histogram of per-pair inlier ratios — one line (or bar) per method.
//!
//! A method is one results file: runs of one dataset folder write
//! `<dataset>-<folder>-<method>.jsonl` into the same output folder, so the charts gather
//! every such file there and take the latest run of each.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use msreg_viz::plot::{
    BarChart, BarSeries, Chart, Curve, LineChart, histogram_curve, round_axis_max,
};

use crate::error::ResultExt as _;
use crate::report::{PairResult, Summary, SummaryConfig, summarize};

use super::results::read_latest_run;

/// Bins of the inlier-ratio histogram over [0, 1].
pub const HISTOGRAM_BINS: usize = 20;

/// One evaluated method: its label (descriptor and estimator) and its per-pair results.
#[derive(Debug, Clone)]
pub struct Method {
    /// Legend label.
    pub label: String,
    /// Per-pair results.
    pub results: Vec<PairResult>,
}

/// The methods of the results files `<prefix><method>.jsonl` in `dir` other than `exclude`
/// (the current run, whose results the caller holds), labelled by `<method>`, each with its
/// file's latest run; files with no readable result are left out.
///
/// # Errors
/// If `dir` or a matching file cannot be read.
pub fn methods_beside(dir: &Path, prefix: &str, exclude: &Path) -> crate::Result<Vec<Method>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("listing {}", dir.display())),
    };
    let exclude = exclude.canonicalize().unwrap_or_else(|_| exclude.to_path_buf());
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for entry in entries {
        let path = entry.with_context(|| format!("listing {}", dir.display()))?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else { continue };
        let Some(label) = name.strip_prefix(prefix).and_then(|n| n.strip_suffix(".jsonl")) else {
            continue;
        };
        let is_current = path.canonicalize().unwrap_or_else(|_| path.clone()) == exclude;
        if !label.is_empty() && !is_current {
            files.push((label.to_owned(), path));
        }
    }
    files.sort();
    let mut methods = Vec::new();
    for (label, path) in files {
        let results = read_latest_run(&path)?;
        if !results.is_empty() {
            methods.push(Method { label, results });
        }
    }
    Ok(methods)
}

/// Methods with their summaries, computed once for the charts and the table.
#[derive(Debug, Clone)]
pub struct Comparison {
    methods: Vec<Method>,
    summaries: Vec<Summary>,
    tau2: f64,
}

impl Comparison {
    /// Summarises each of `methods` (at least one, each with results) under `config`, which
    /// gives τ2, the FMR curve's τ2 values and the success thresholds (already applied in
    /// each result's `success`).
    ///
    /// # Errors
    /// For no method, a method without results, or a summary that cannot be computed.
    pub fn new(methods: Vec<Method>, config: &SummaryConfig) -> crate::Result<Self> {
        crate::error::ensure!(!methods.is_empty(), "no method to plot");
        let config = SummaryConfig { skipped_per_scene: Default::default(), ..config.clone() };
        let mut summaries = Vec::with_capacity(methods.len());
        for m in &methods {
            crate::error::ensure!(!m.results.is_empty(), "method {} has no results", m.label);
            summaries.push(summarize(&m.results, config.clone())?);
        }
        Ok(Self { methods, summaries, tau2: config.tau2 })
    }

    /// A Markdown table with one row per method, over all of its pairs: pairs, FMR at τ2,
    /// mean inlier ratio, success rate, median RRE / RTE — the numbers behind the charts.
    pub fn table(&self) -> String {
        let mut s = format!(
            "| method | pairs | FMR (τ2 = {}) | inlier ratio | success | RRE median (°) | RTE median (m) |\n\
             | --- | ---: | ---: | ---: | ---: | ---: | ---: |\n",
            self.tau2
        );
        for (m, summary) in self.methods.iter().zip(&self.summaries) {
            let r = &summary.all_pairs;
            s += &format!(
                "| {} | {} | {:.3} | {:.3} | {:.3} | {:.2} | {:.3} |\n",
                m.label,
                r.pairs,
                r.fmr,
                r.inlier_ratio,
                r.success_rate,
                r.rre_median_deg,
                r.rte_median_m
            );
        }
        s
    }

    /// The three charts, named `fmr`, `success` and `inliers`, under `title`.
    ///
    /// # Errors
    /// If a histogram cannot be built (a non-finite inlier ratio).
    pub fn charts(&self, title: &str) -> crate::Result<Vec<(&'static str, Chart)>> {
        let (methods, summaries) = (&self.methods, self.summaries.as_slice());
        let fmr = Chart::Lines(LineChart {
            title: format!("Feature-match recall against τ2: {title}"),
            x_label: "τ2 (inlier-ratio threshold)".into(),
            y_label: "feature-match recall".into(),
            y_max: 1.0,
            curves: methods
                .iter()
                .zip(summaries)
                .map(|(m, s)| Curve {
                    label: m.label.clone(),
                    points: s.fmr_curve.iter().map(|p| (p.tau2, p.over_pairs)).collect(),
                })
                .collect(),
        });
        let scenes: BTreeSet<&str> =
            summaries.iter().flat_map(|s| s.scenes.iter().map(|r| r.label.as_str())).collect();
        let mut categories: Vec<String> = scenes.iter().map(|s| (*s).to_owned()).collect();
        categories.push("all pairs".into());
        let success = Chart::Bars(BarChart {
            title: format!("Registration success per scene: {title}"),
            value_label: "fraction of pairs registered".into(),
            value_max: 1.0,
            series: methods
                .iter()
                .zip(summaries)
                .map(|(m, s)| BarSeries {
                    label: m.label.clone(),
                    values: categories
                        .iter()
                        .map(|c| {
                            if c == "all pairs" {
                                Some(s.all_pairs.success_rate)
                            } else {
                                s.scenes.iter().find(|r| &r.label == c).map(|r| r.success_rate)
                            }
                        })
                        .collect(),
                })
                .collect(),
            categories,
        });
        let histograms = methods
            .iter()
            .map(|m| {
                let ratios: Vec<f64> = m.results.iter().map(|r| r.inlier_ratio).collect();
                histogram_curve(&m.label, &ratios, HISTOGRAM_BINS)
            })
            .collect::<Result<Vec<Curve>, _>>()?;
        let top = histograms.iter().flat_map(|c| c.points.iter().map(|p| p.1)).fold(0.0, f64::max);
        let inliers = Chart::Lines(LineChart {
            title: format!("Per-pair inlier ratio: {title}"),
            x_label: "inlier ratio of the mutual matches".into(),
            y_label: "fraction of pairs".into(),
            y_max: round_axis_max(top),
            curves: histograms,
        });
        Ok(vec![("fmr", fmr), ("success", success), ("inliers", inliers)])
    }
}
