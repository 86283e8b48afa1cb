//! `cargo xtask fixtures`: regenerate the small synthetic fixtures committed under
//! `fixtures/`, with the project's own code (the golden tests check they are up to date).

use std::path::Path;
use std::process::ExitCode;

use anyhow::Context as _;
use msreg_geometry::transform::matrix_rows;
use msreg_io::write_ply;

/// Writes `fixtures/synthetic-pair/{src.ply, tgt.ply, T_tgt_from_src.txt}` and
/// `fixtures/render/synthetic-pair.png`.
pub(crate) fn run() -> anyhow::Result<ExitCode> {
    let dir = super::project_root().join("fixtures/synthetic-pair");
    write_synthetic_pair(&dir)?;
    println!("wrote {}/{{src.ply, tgt.ply, T_tgt_from_src.txt}}", dir.display());
    let png = super::project_root().join("fixtures/render/synthetic-pair.png");
    let parent = png.parent().unwrap_or(&dir);
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    msreg_viz::render::save_png(&msreg_bench::fixtures::synthetic_render()?, &png)?;
    println!("wrote {}", png.display());
    Ok(ExitCode::SUCCESS)
}

/// The demo scan pair of seed [`msreg_bench::fixtures::SYNTHETIC_PAIR_SEED`], voxelised at [`msreg_bench::fixtures::SYNTHETIC_PAIR_VOXEL_M`].
fn write_synthetic_pair(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let pair = msreg_bench::fixtures::synthetic_pair()?;
    write_ply(&dir.join("src.ply"), &pair.src)?;
    write_ply(&dir.join("tgt.ply"), &pair.tgt)?;
    let text: String = std::iter::once(
        "# T_tgt_from_src of the synthetic pair (cargo xtask fixtures)\n".to_string(),
    )
    .chain(
        matrix_rows(&pair.t_tgt_from_src)
            .iter()
            .map(|r| r.iter().map(|v| format!("{v:.17e}")).collect::<Vec<_>>().join(" ") + "\n"),
    )
    .collect();
    let path = dir.join("T_tgt_from_src.txt");
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}
