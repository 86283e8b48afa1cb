//! `cargo xtask model-info (--config FILE | --model FILE) [--json]`: a model's configuration,
//! its parameter count and, for a model file, its provenance.

use std::path::PathBuf;
use std::process::ExitCode;

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use clap::Args;
use msreg_model::model_file::read_model_file;
use msreg_model::params::count_parameters;
use msreg_model::{ModelConfig, MsSvConv};
use serde_json::json;

/// Arguments of `model-info`.
#[derive(Debug, Args)]
pub struct ModelInfoArgs {
    /// A model configuration (TOML, as under configs/model/).
    #[arg(long, conflicts_with = "model")]
    config: Option<PathBuf>,
    /// A model file (safetensors written by msreg).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub(crate) fn run(args: &ModelInfoArgs) -> anyhow::Result<ExitCode> {
    let (config, provenance) = match (&args.config, &args.model) {
        (Some(path), _) => (ModelConfig::from_toml_file(path)?, None),
        (None, Some(path)) => {
            let file = read_model_file(path, &Device::Cpu)?;
            msreg_model::model_file::check_tensors(path, &file, &file.config)?;
            (file.config, Some(file.provenance))
        }
        (None, None) => anyhow::bail!("give --config FILE or --model FILE"),
    };
    let varmap = VarMap::new();
    MsSvConv::new(&config, VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu))?;
    let params = count_parameters(&varmap);
    let channels = config.channels();
    let report = json!({
        "name": config.name,
        "params": params,
        "heads": config.num_heads(),
        "grid_sizes_m": config.grid_sizes_m,
        "shared_weights": config.shared_weights,
        "width": config.width,
        "descriptor_dim": config.descriptor_dim,
        "encoder_channels": channels.encoder,
        "decoder_channels": channels.decoder,
        "unet": config.has_unet(),
        "fpfh_input": config.fpfh_input,
        "provenance": provenance,
    });
    if args.json {
        println!("{report}");
    } else {
        println!("{}", config.name);
        println!("  parameters      {params}");
        if config.has_unet() {
            println!(
                "  heads           {} ({} weights), grids {:?} m",
                config.num_heads(),
                if config.shared_weights { "shared" } else { "independent" },
                config.grid_sizes_m
            );
            println!(
                "  width           {} (encoder {:?}, decoder {})",
                config.width, channels.encoder, channels.decoder
            );
        } else {
            println!("  heads           none (histogram only), grids {:?} m", config.grid_sizes_m);
        }
        if let Some(input) = &config.fpfh_input {
            println!("  fpfh input      {} columns, {input:?}", config.fpfh_columns());
        }
        println!("  descriptor      {}-d", config.descriptor_dim);
        if let Some(p) = &report["provenance"].as_object() {
            println!("  provenance      {}", serde_json::Value::Object((*p).clone()));
        }
    }
    Ok(ExitCode::SUCCESS)
}
