//! `msreg scale-correction --model IN --scale A --out OUT`: a model whose learned correction
//! of its FPFH input is scaled by `A` (0: the untrained multi-scale FPFH input, 1: the model
//! as trained; `msreg_model::interpolate` says why in between can be better than both).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use candle_core::Device;
use clap::Args;
use msreg_model::interpolate::scale_correction;
use msreg_model::model_file::{read_model_file, write_model_file};

/// Arguments of `scale-correction`.
#[derive(Debug, Args)]
pub struct ScaleCorrectionArgs {
    /// A model file (or checkpoint) with the FPFH skip.
    #[arg(long)]
    model: PathBuf,
    /// The scale of the learned correction, in [0, 1].
    #[arg(long)]
    scale: f64,
    /// Where to write the model.
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run(args: &ScaleCorrectionArgs) -> anyhow::Result<ExitCode> {
    let file = read_model_file(&args.model, &Device::Cpu)?;
    msreg_model::model_file::check_tensors(&args.model, &file, &file.config)?;
    let mut scaled = scale_correction(&file, args.scale)?;
    scaled.provenance.notes.insert("scaled_from".into(), args.model.display().to_string());
    let tensors: BTreeMap<_, _> = scaled.tensors.into_iter().collect();
    write_model_file(&args.out, &scaled.config, &scaled.provenance, &tensors, None)?;
    println!("{}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
