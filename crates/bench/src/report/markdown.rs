//! The Markdown table of a [`Summary`], laid out like the paper's tables: one row per scene,
//! FMR / inlier ratio / SRE / success / RR / time, then the pooled and the per-scene mean
//! rows, then the mean time per stage.

use std::fmt::Write as _;

use super::summary::{Row, Summary};

/// Column headers, in order.
pub const COLUMNS: [&str; 11] = [
    "scene",
    "pairs",
    "skipped",
    "FMR",
    "inlier ratio",
    "SRE (median)",
    "success",
    "RRE median (°)",
    "RTE median (m)",
    "RR (gt.info)",
    "time / pair (s)",
];

/// The cells of one row, formatted as in the table (also what a test compares against).
pub fn row_cells(row: &Row) -> [String; 11] {
    let rr = match (row.registration_recall, row.rr_counts) {
        (Some(r), Some((s, e))) => format!("{r:.3} ({s}/{e})"),
        (Some(r), None) => format!("{r:.3}"),
        _ => "–".to_owned(),
    };
    [
        row.label.clone(),
        row.pairs.to_string(),
        row.skipped.to_string(),
        format!("{:.3}", row.fmr),
        format!("{:.3}", row.inlier_ratio),
        format!("{:.4}", row.sre_median),
        format!("{:.3}", row.success_rate),
        format!("{:.2}", row.rre_median_deg),
        format!("{:.3}", row.rte_median_m),
        rr,
        format!("{:.2}", row.time_s),
    ]
}

fn table_line(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

/// The report: `title` as a heading, a caption with the protocol, the table and the stage
/// times.
pub fn render_markdown(title: &str, summary: &Summary) -> String {
    let c = &summary.config;
    let mut out = format!("### {title}\n\n");
    let _ = writeln!(
        out,
        "FMR at τ2 = {}; success: RRE < {}° and RTE < {} m; RR: official 3DMatch recall \
         (non-consecutive pairs, ξᵀΣξ/Σ₀₀ ≤ 0.2²); SRE: Fontana's scaled registration error.\n",
        c.tau2, c.thresholds.rotation_deg, c.thresholds.translation_m
    );
    out += &table_line(&COLUMNS.map(str::to_owned));
    out += &table_line(&COLUMNS.map(|h| if h == "scene" { "---".into() } else { "---:".into() }));
    for row in &summary.scenes {
        out += &table_line(&row_cells(row));
    }
    for row in [&summary.all_pairs, &summary.mean_of_scenes] {
        let mut cells = row_cells(row);
        cells[0] = format!("**{}**", cells[0]);
        out += &table_line(&cells);
    }
    out += "\nMean time per pair and stage (s):\n\n";
    let stages = summary.stage_means.stages();
    out += &table_line(&stages.map(|(name, _)| name.to_owned()));
    out += &table_line(&stages.map(|_| "---:".to_owned()));
    out += &table_line(&stages.map(|(_, s)| format!("{s:.3}")));
    out
}
