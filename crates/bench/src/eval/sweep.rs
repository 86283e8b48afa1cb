//! Robustness sweeps of `cargo xtask eval --sweep`: one evaluation per perturbation level
//! (rotation angle, density, overlap, noise), every level's pairs perturbed from the same
//! seed, and a table and charts of inlier ratio, FMR and success against the level with one
//! line per method (issue #20).
//!
//! Files, under `OUT/sweeps/`: `<prefix><sweep>/<method>/<level>.jsonl` (each level's
//! per-pair results, resumable like any run), `<prefix><sweep>/<method>.json` (the method's
//! summary per level), and beside them the table `<prefix><sweep>.md` and the charts
//! `<prefix><sweep>-{inliers,fmr,success}.{svg,png}` over every method swept into the same
//! folder.

use std::path::{Path, PathBuf};

use msreg_viz::plot::{Chart, Curve, LineChart, round_axis_max};
use serde::{Deserialize, Serialize};

use crate::error::ResultExt as _;
use crate::perturb::Perturbation;

use super::EvalConfig;

/// One level of a sweep: the perturbations added to the run's own, and where it sits on the
/// chart's x axis.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepLevel {
    /// `none`, or the perturbations as the command line writes them (`thin:0.3`).
    pub label: String,
    /// Added after the run's `--perturb` list.
    pub perturbations: Vec<Perturbation>,
    /// The x value of the charts.
    pub x: f64,
}

/// A named list of levels.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// File-name part and title (`rotation`, `density`, `overlap`, `noise`, or `custom`).
    pub name: String,
    /// What the x axis shows.
    pub x_label: String,
    /// The levels, in chart order.
    pub levels: Vec<SweepLevel>,
}

/// The named sweeps, as `--sweep` spells them.
pub const NAMED_SWEEPS: [&str; 4] = ["rotation", "density", "overlap", "noise"];

impl Sweep {
    /// A named sweep, or a comma-separated list of levels, each `none` or perturbations
    /// joined by `+` (`none,thin:0.5,so3+bands:2`):
    /// - `rotation`: a fixed angle about a random axis, 0–180° in steps of 30°;
    /// - `density`: random thinning to 30 %, sensor bands keeping 1 of 2, 3 and 4;
    /// - `overlap`: both clouds cropped to 30, 20, 15 and 10 % overlap;
    /// - `noise`: Gaussian noise of 0.5, 1 and 2 cm.
    ///
    /// Every named sweep starts with `none`, the unperturbed pairs.
    ///
    /// # Errors
    /// For an empty list or a level that does not parse.
    pub fn parse(spec: &str) -> crate::Result<Self> {
        let owned = |list: &[&str]| list.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
        let (name, x_label, labels, xs) = match spec.trim() {
            "rotation" => {
                let angles = [0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0];
                let labels = angles
                    .iter()
                    .map(|a| if *a == 0.0 { "none".into() } else { format!("rotate:{a}") })
                    .collect();
                (
                    "rotation",
                    "rotation of the source, degrees".to_owned(),
                    labels,
                    Some(angles.to_vec()),
                )
            }
            "density" => (
                "density",
                "level: 0 none, 1 thin:0.3, 2-4 bands:2-4 (1 of k sensor bands kept)".to_owned(),
                owned(&["none", "thin:0.3", "bands:2", "bands:3", "bands:4"]),
                None,
            ),
            "overlap" => (
                "overlap",
                "level: 0 full, 1-4 overlap 0.3, 0.2, 0.15, 0.1".to_owned(),
                owned(&["none", "overlap:0.3", "overlap:0.2", "overlap:0.15", "overlap:0.1"]),
                None,
            ),
            "noise" => (
                "noise",
                "Gaussian noise sigma, metres".to_owned(),
                owned(&["none", "noise:0.005", "noise:0.01", "noise:0.02"]),
                Some(vec![0.0, 0.005, 0.01, 0.02]),
            ),
            custom => {
                let labels: Vec<String> = custom
                    .split(',')
                    .map(|s| s.trim().to_owned())
                    .filter(|s| !s.is_empty())
                    .collect();
                crate::error::ensure!(!labels.is_empty(), "--sweep needs at least one level");
                let axis: Vec<String> =
                    labels.iter().enumerate().map(|(i, l)| format!("{i} {l}")).collect();
                ("custom", format!("level: {}", axis.join(", ")), labels, None)
            }
        };
        let levels = labels
            .iter()
            .enumerate()
            .map(|(i, label)| {
                let perturbations = if label == "none" {
                    Vec::new()
                } else {
                    label
                        .split('+')
                        .map(Perturbation::parse)
                        .collect::<Result<Vec<_>, _>>()
                        .with_context(|| format!("sweep level `{label}`"))?
                };
                let x = xs.as_ref().map_or(i as f64, |xs| xs[i]);
                Ok(SweepLevel { label: label.clone(), perturbations, x })
            })
            .collect::<crate::Result<Vec<_>>>()?;
        Ok(Self { name: name.to_owned(), x_label, levels })
    }
}

/// One method's figures at one level, over all its pairs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelSummary {
    /// The level's label.
    pub level: String,
    /// Its x value.
    pub x: f64,
    /// Pairs evaluated.
    pub pairs: usize,
    /// Pairs that could not be evaluated (a perturbation that left no point, an overlap the
    /// pair does not have).
    pub failed: usize,
    /// Mean inlier ratio of the mutual matches.
    pub inlier_ratio: f64,
    /// Feature-match recall at the run's τ2.
    pub fmr: f64,
    /// Fraction of pairs registered within the success thresholds.
    pub success_rate: f64,
    /// Pairs registered.
    pub successes: usize,
    /// Pairs with a cloud the model trained on (transductive, not held out).
    #[serde(default)]
    pub seen_in_training: usize,
}

/// One method's sweep, as stored in `<method>.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSweep {
    /// The method (descriptor, estimator, refinement).
    pub method: String,
    /// The run's own perturbations, applied under every level.
    pub base_perturbation: String,
    /// One entry per level.
    pub levels: Vec<LevelSummary>,
}

/// A file-name form of a level label.
fn slug(label: &str) -> String {
    label.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect()
}

/// The folder of one sweep of one dataset folder: `OUT/sweeps/<prefix><sweep>`.
pub fn sweep_dir(out: &Path, prefix: &str, sweep: &Sweep) -> PathBuf {
    out.join("sweeps").join(format!("{prefix}{}", sweep.name))
}

/// Evaluates every level of `sweep` with `base` (its perturbations under each level's),
/// writing each level's results under `dir/<method>/` and the method's summary to
/// `dir/<method>.json`.
///
/// # Errors
/// Those of [`super::run`]; a level with no evaluated pair is an error.
pub fn run_sweep(
    base: &EvalConfig,
    sweep: &Sweep,
    dir: &Path,
    method: &str,
    progress: &dyn super::Progress,
) -> crate::Result<MethodSweep> {
    let mut levels = Vec::with_capacity(sweep.levels.len());
    for level in &sweep.levels {
        let mut config = base.clone();
        config.perturbations.extend(level.perturbations.iter().copied());
        config.json_path = dir.join(method).join(format!("{}.jsonl", slug(&level.label)));
        tracing::info!(level = %level.label, "sweep level");
        let report = super::run_with(&config, progress)?;
        let summary = report.summary.as_ref().with_context(|| {
            format!(
                "sweep level {}: no pair was evaluated ({} failed)",
                level.label,
                report.failed.len()
            )
        })?;
        let all = &summary.all_pairs;
        levels.push(LevelSummary {
            level: level.label.clone(),
            x: level.x,
            pairs: all.pairs,
            failed: report.failed.len(),
            inlier_ratio: all.inlier_ratio,
            fmr: all.fmr,
            success_rate: all.success_rate,
            successes: report.results.iter().filter(|r| r.success).count(),
            seen_in_training: report.results.iter().filter(|r| r.seen_in_training).count(),
        });
    }
    let result = MethodSweep {
        method: method.to_owned(),
        base_perturbation: base.perturbation_label(),
        levels,
    };
    let path = dir.join(format!("{method}.json"));
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    std::fs::write(&path, serde_json::to_string_pretty(&result)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(result)
}

/// Every method's summary in `dir` (`*.json`), sorted by method.
///
/// # Errors
/// If the folder or a summary cannot be read.
pub fn gather(dir: &Path) -> crate::Result<Vec<MethodSweep>> {
    let mut methods = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "json") {
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            methods.push(
                serde_json::from_str::<MethodSweep>(&text)
                    .with_context(|| format!("parsing {}", path.display()))?,
            );
        }
    }
    methods.sort_by(|a, b| a.method.cmp(&b.method));
    Ok(methods)
}

/// A Markdown table: one row per level and method (inlier ratio, FMR, successes).
pub fn table(sweep: &Sweep, methods: &[MethodSweep]) -> String {
    let mut s = format!(
        "### Sweep `{}`\n\n| level | method | under | pairs | inlier ratio | FMR | registered | \
         seen in training |\n| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |\n",
        sweep.name
    );
    for level in &sweep.levels {
        for m in methods {
            if let Some(l) = m.levels.iter().find(|l| l.level == level.label) {
                s += &format!(
                    "| {} | {} | {} | {}{} | {:.3} | {:.3} | {} / {} | {} |\n",
                    l.level,
                    m.method,
                    m.base_perturbation,
                    l.pairs,
                    if l.failed > 0 { format!(" ({} failed)", l.failed) } else { String::new() },
                    l.inlier_ratio,
                    l.fmr,
                    l.successes,
                    l.pairs,
                    l.seen_in_training
                );
            }
        }
    }
    s
}

/// The three charts (`inliers`, `fmr`, `success`) against the level, one line per method.
pub fn charts(sweep: &Sweep, methods: &[MethodSweep], title: &str) -> Vec<(&'static str, Chart)> {
    let chart = |metric: &str, value: fn(&LevelSummary) -> f64| {
        let curves: Vec<Curve> = methods
            .iter()
            .map(|m| Curve {
                label: if m.base_perturbation == "none" {
                    m.method.clone()
                } else {
                    format!("{} ({})", m.method, m.base_perturbation)
                },
                points: m.levels.iter().map(|l| (l.x, value(l))).collect(),
            })
            .collect();
        let top = curves.iter().flat_map(|c| c.points.iter().map(|p| p.1)).fold(0.0, f64::max);
        Chart::Lines(LineChart {
            title: format!("{metric} under the {} sweep: {title}", sweep.name),
            x_label: sweep.x_label.clone(),
            y_label: metric.to_owned(),
            y_max: round_axis_max(top),
            curves,
        })
    };
    vec![
        ("inliers", chart("inlier ratio", |l| l.inlier_ratio)),
        ("fmr", chart("feature-match recall", |l| l.fmr)),
        ("success", chart("fraction registered", |l| l.success_rate)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_and_custom_sweeps_parse() {
        for name in NAMED_SWEEPS {
            let s = Sweep::parse(name).unwrap();
            assert_eq!(s.name, name);
            assert_eq!(s.levels[0].label, "none");
            assert!(s.levels[0].perturbations.is_empty());
            assert!(s.levels[1..].iter().all(|l| !l.perturbations.is_empty()));
            assert!(s.levels.windows(2).all(|w| w[0].x < w[1].x), "{name}: x increases");
        }
        let rotation = Sweep::parse("rotation").unwrap();
        assert_eq!(rotation.levels.last().unwrap().x, 180.0);
        assert_eq!(
            rotation.levels.last().unwrap().perturbations,
            [Perturbation::Rotation { angle_deg: 180.0 }]
        );
        let custom = Sweep::parse("none, so3+thin:0.5 ,bands:2").unwrap();
        assert_eq!(custom.name, "custom");
        assert_eq!(custom.levels.len(), 3);
        assert_eq!(custom.levels[1].perturbations.len(), 2);
        assert_eq!(custom.levels[2].x, 2.0);
        assert!(Sweep::parse("").is_err());
        assert!(Sweep::parse("none,spin:3").is_err());
        assert_eq!(slug("so3+thin:0.5"), "so3_thin_0_5");
    }

    #[test]
    fn the_table_and_charts_have_a_row_and_a_line_per_method() {
        let sweep = Sweep::parse("none,thin:0.5").unwrap();
        let level = |level: &str, x: f64, ir: f64| LevelSummary {
            level: level.into(),
            x,
            pairs: 2,
            failed: 0,
            inlier_ratio: ir,
            fmr: 1.0,
            success_rate: 0.5,
            successes: 1,
            seen_in_training: 0,
        };
        let methods = vec![
            MethodSweep {
                method: "fpfh-ransac".into(),
                base_perturbation: "so3".into(),
                levels: vec![level("none", 0.0, 0.2), level("thin:0.5", 1.0, 0.1)],
            },
            MethodSweep {
                method: "msvconv-teaser".into(),
                base_perturbation: "none".into(),
                levels: vec![level("none", 0.0, 0.4)],
            },
        ];
        let t = table(&sweep, &methods);
        assert_eq!(t.lines().filter(|l| l.starts_with("| none |")).count(), 2);
        assert_eq!(t.lines().filter(|l| l.starts_with("| thin:0.5 |")).count(), 1);
        assert!(t.contains("| 0.400 |") && t.contains("| 1 / 2 | 0 |"));
        let charts = charts(&sweep, &methods, "t");
        assert_eq!(charts.len(), 3);
        let Chart::Lines(inliers) = &charts[0].1 else { panic!("a line chart") };
        assert_eq!(inliers.curves.len(), 2);
        assert_eq!(inliers.curves[0].label, "fpfh-ransac (so3)");
        assert_eq!(inliers.curves[0].points, [(0.0, 0.2), (1.0, 0.1)]);
        assert_eq!(inliers.y_max, 0.4);
    }
}
