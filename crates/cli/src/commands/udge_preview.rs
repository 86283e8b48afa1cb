//! `cargo xtask udge-preview --scans DIR --preset P --out DIR`: write a few UDGE pairs as PLY
//! files and one PNG per pair (positives coloured) so a user can see what the network will
//! train on.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use msreg_io::read_cloud;
use msreg_udge::presets::UdgeConfig;
use msreg_udge::preview::preview_pairs;
use msreg_udge::sources::{ScanOptions, SensorPosition, UnlabelledScans};
use msreg_viz::render::{RenderConfig, render_coloured_panels, save_png};

use super::PresetArg;

/// Arguments of `udge-preview`.
#[derive(Debug, Args)]
pub struct UdgePreviewArgs {
    /// Folder of unlabelled scans (any supported format, not recursive).
    #[arg(long)]
    scans: PathBuf,
    /// Parameters of the pair generation.
    #[arg(long, value_enum)]
    preset: PresetArg,
    /// Where to write `pair_NNN_{src,tgt}.ply`.
    #[arg(long)]
    out: PathBuf,
    /// Number of pairs.
    #[arg(long, default_value_t = 4)]
    pairs: usize,
    /// Seed of the generation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub(crate) fn run(args: &UdgePreviewArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.pairs > 0, "--pairs must be positive");
    let (preset, normalization) = (args.preset.preset(), args.preset.normalization());
    let options = ScanOptions { sensor: SensorPosition::Origin, normalization, cache_scans: 4 };
    let source = UnlabelledScans::from_dir(&args.scans, UdgeConfig::preset(preset)?, options)?;
    std::fs::create_dir_all(&args.out)?;
    let files = preview_pairs(&source, args.pairs, args.seed, &args.out)?;
    for (k, sides) in files.chunks(2).enumerate() {
        for f in sides {
            println!("{}", f.display());
        }
        if let [src, tgt] = sides {
            let (src, tgt) = (read_cloud(src)?, read_cloud(tgt)?);
            let caption = [format!(
                "UDGE pair {k} ({} preset): positives share a colour, other points grey",
                args.preset.preset().name()
            )];
            let image = render_coloured_panels(
                &[("source", &src), ("target", &tgt)],
                &caption,
                &RenderConfig::standard(),
            )?;
            let png = args.out.join(format!("pair_{k:03}.png"));
            save_png(&image, &png)?;
            println!("{}", png.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
