//! Training: a tiny model overfits one pair; checkpoints resume bit for bit; model files
//! round-trip.
#![allow(
    clippy::unwrap_used,
    clippy::print_stderr,
    reason = "tests: a panic is a failure, and the measured figures are printed"
)]

mod common;

use std::sync::atomic::AtomicBool;

use common::{moved_copy_pair, room_scan, tiny_config};
use msreg_geometry::ports::{DescriptorExtractor, PairSource, TrainingPair};
use msreg_model::trainer::{TrainConfig, TrainEvent, Trainer};
use msreg_model::validation::{MatchTest, inlier_ratio};
use msreg_model::{FpfhInput, MsSvConvExtractor};

/// The same pair every time.
struct OnePair(TrainingPair);

impl PairSource for OnePair {
    type Error = std::convert::Infallible;
    fn len(&self) -> usize {
        1
    }
    fn pair(&self, _: usize, _: u64) -> Result<TrainingPair, Self::Error> {
        Ok(self.0.clone())
    }
}

/// One pair that the first `fails` draws do not give (as a UDGE crop that overlaps too
/// little for an unlucky seed), the seeds it was asked for recorded.
struct FlakyPair {
    pair: TrainingPair,
    fails: usize,
    seeds: std::sync::Mutex<Vec<u64>>,
}

impl PairSource for FlakyPair {
    type Error = std::io::Error;
    fn len(&self) -> usize {
        1
    }
    fn pair(&self, _: usize, seed: u64) -> Result<TrainingPair, Self::Error> {
        let mut seeds = self.seeds.lock().unwrap();
        seeds.push(seed);
        if seeds.len() <= self.fails {
            return Err(std::io::Error::other(format!(
                "draw {} of seed {seed} failed",
                seeds.len()
            )));
        }
        Ok(self.pair.clone())
    }
}

#[test]
fn a_pair_that_fails_is_drawn_again_with_other_seeds_then_ends_the_run() {
    let pair = moved_copy_pair(&room_scan(0.08));
    let never_stop = AtomicBool::new(false);
    let flaky = FlakyPair { pair: pair.clone(), fails: 3, seeds: Default::default() };
    let mut trainer = Trainer::new(&tiny_config(), quick_config(1)).unwrap();
    let summary = trainer.run(&flaky, &[], None, &never_stop, &mut |_| {}).unwrap();
    assert_eq!(summary.steps, 1);
    let seeds = flaky.seeds.lock().unwrap().clone();
    assert_eq!(seeds.len(), 4);
    let distinct: std::collections::HashSet<_> = seeds.iter().collect();
    assert_eq!(distinct.len(), 4, "each draw has its own seed: {seeds:?}");
    // The same draws again (a resumed run makes the same pairs).
    let again = FlakyPair { pair: pair.clone(), fails: 3, seeds: Default::default() };
    Trainer::new(&tiny_config(), quick_config(1))
        .unwrap()
        .run(&again, &[], None, &never_stop, &mut |_| {})
        .unwrap();
    assert_eq!(*again.seeds.lock().unwrap(), seeds);
    // A source that never gives the pair ends the run with its error.
    let broken = FlakyPair { pair, fails: usize::MAX, seeds: Default::default() };
    let mut trainer = Trainer::new(&tiny_config(), quick_config(1)).unwrap();
    let err = trainer.run(&broken, &[], None, &never_stop, &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("4 draws") && err.to_string().contains("failed"), "{err}");
}

fn temp_path(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("msreg-model-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("model.safetensors")
}

fn quick_config(steps: u64) -> TrainConfig {
    TrainConfig { batch_pairs: 1, ..TrainConfig::from_scratch(steps, 7) }
}

/// Runs `trainer` to its end on `source`: the steps run and the mean loss of the first and
/// of the last five steps.
fn fit(trainer: &mut Trainer, source: &OnePair) -> (u64, f64, f64) {
    let mut losses = Vec::new();
    let summary = trainer
        .run(source, &[], None, &AtomicBool::new(false), &mut |e| {
            if let TrainEvent::Step(s) = e {
                losses.push(s.loss);
            }
        })
        .unwrap();
    let mean = |l: &[f64]| l.iter().sum::<f64>() / l.len() as f64;
    (summary.steps, mean(&losses[..5]), mean(&losses[losses.len() - 5..]))
}

/// A tiny model fitted to one pair: an irregular procedural shape and a copy of it rotated
/// by 20° and shifted off the grid.
///
/// The 10× loss fall and inlier ratio above 0.9 are met on a sparse pair (the next
/// test); neither is reachable with the reference loss on this dense pair (docs/model.md,
/// "Overfitting one pair"): the hardest negative among 256 random candidates is often a spatial neighbour whose
/// descriptor is necessarily close, and the final LeakyReLU keeps descriptors near the
/// positive orthant, where the 1.4 margin is barely attainable. Measured here: 1.51 → 0.30
/// (5.0×) and 0.006 → 0.22 in 150 steps; 600 steps at twice the width plateau at 0.26 and
/// 0.12. This test pins what the trainer does achieve, so a broken gradient, optimiser or
/// BatchNorm fails it.
#[test]
fn a_tiny_model_learns_one_pair() {
    let pair = common::moved_copy_pair_by(&common::shape_cloud(1, 0.1), 20.0);
    let source = OnePair(pair.clone());
    let model = msreg_model::ModelConfig { width: 0.25, ..tiny_config() };
    let mut config = quick_config(150);
    config.sgd.lr = 1.0;
    let mut trainer = Trainer::new(&model, config).unwrap();
    let test = MatchTest::default();
    let before = inlier_ratio(&trainer.extractor(), &pair, &test).unwrap();
    let (steps, first, last) = fit(&mut trainer, &source);
    assert_eq!(steps, 150);
    let after = inlier_ratio(&trainer.extractor(), &pair, &test).unwrap();
    eprintln!(
        "{} points: loss {first:.4} → {last:.4}; inlier ratio {before:.3} → {after:.3}",
        pair.src.len()
    );
    assert!(last * 4.0 <= first, "loss fell only from {first} to {last}");
    assert!(after >= 0.15 && after >= 5.0 * before, "inlier ratio {before} → {after}");
}

/// Descriptors computed as the training loss sees them: BatchNorm with the batch's statistics
/// (one cloud per batch, as the trainer forwards a one-pair batch's source, then its target).
/// A training-mode forward also moves the running statistics, so this runs after every
/// evaluation-mode measurement.
struct TrainModeDescriptors<'a>(&'a msreg_model::MsSvConv);

impl DescriptorExtractor for TrainModeDescriptors<'_> {
    type Error = msreg_model::Error;
    fn name(&self) -> &str {
        "msvconv-batch-statistics"
    }
    fn describe(
        &self,
        cloud: &msreg_geometry::PointCloud,
    ) -> Result<msreg_geometry::Descriptors, Self::Error> {
        let features = self.0.forward_t(&[cloud.positions()], true)?;
        let dim = features.dims2().map_err(msreg_model::Error::from)?.1;
        let data = features.flatten_all().and_then(|f| f.to_vec1::<f32>());
        Ok(msreg_geometry::Descriptors::new(dim, data.map_err(msreg_model::Error::from)?)?)
    }
}

/// The model issue's overfit target, met on a sparse pair: the same procedural shape at a
/// 0.45 m voxel (32 points, one per 0.45 m cell, so that most see no other point within the
/// reach of the 8 cm grid's first convolutions) and its copy turned by 20°. There the loss
/// reaches zero — every hardest negative beyond the 1.4 margin — and the inlier ratio of the
/// descriptors the loss was computed on (batch statistics) is above 0.9.
///
/// In evaluation mode (running statistics, as a user extracts) the ratio is lower and depends
/// on the training trajectory: BatchNorm's running variance is the unbiased one over the 2–4
/// voxels of the deepest level, and the f32 rounding of the kernels decides where a step at
/// lr 0.3 lands (the `gemm` and the fused AVX2 forward agree to 1e-7 on the first loss and
/// to 2e-6 on the second, then part; both reach zero loss, with evaluation-mode ratios of
/// 0.958 and 0.609; docs/model.md, "Overfitting one pair"). The evaluation-mode figure is
/// asserted above 0.5, the lowest of the sparse-pair probes there.
#[test]
fn a_tiny_model_overfits_a_sparse_pair() {
    let pair = common::moved_copy_pair_by(&common::shape_cloud(1, 0.45), 20.0);
    assert_eq!(pair.src.len(), 32);
    let mut config = quick_config(150);
    config.sgd.lr = 0.3;
    let mut trainer = Trainer::new(&tiny_config(), config).unwrap();
    let test = MatchTest::default();
    let (_, first, last) = fit(&mut trainer, &OnePair(pair.clone()));
    let extractor = trainer.extractor();
    let eval_mode = inlier_ratio(&extractor, &pair, &test).unwrap();
    let fitted = inlier_ratio(&TrainModeDescriptors(extractor.model()), &pair, &test).unwrap();
    eprintln!(
        "sparse pair: loss {first:.4} → {last:.4}; inlier ratio {fitted:.3} with batch \
         statistics, {eval_mode:.3} in evaluation mode"
    );
    assert!(last * 10.0 <= first, "loss fell only from {first} to {last}");
    assert!(fitted > 0.9, "inlier ratio with batch statistics {fitted}");
    assert!(eval_mode > 0.5, "inlier ratio in evaluation mode {eval_mode}");
}

#[test]
fn save_load_gives_identical_descriptors() {
    let cloud = room_scan(0.08);
    let pair = moved_copy_pair(&cloud);
    let mut trainer = Trainer::new(&tiny_config(), quick_config(3)).unwrap();
    trainer.run(&OnePair(pair), &[], None, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let path = temp_path("save-load");
    trainer.provenance_mut().training_data.push("synthetic room".into());
    trainer.save_model(&path).unwrap();
    let direct = trainer.extractor().describe(&cloud).unwrap();
    let (loaded, file) = MsSvConvExtractor::from_file(&path).unwrap();
    assert_eq!(file.provenance.steps, 3);
    assert_eq!(file.provenance.training_data, vec!["synthetic room".to_string()]);
    assert_eq!(file.config, tiny_config());
    assert_eq!(loaded.describe(&cloud).unwrap().as_slice(), direct.as_slice());
    // A model fine-tuned from this one has seen what it saw (eval's held-out check).
    let child = Trainer::from_model_file(&path, None, quick_config(1)).unwrap();
    assert_eq!(child.provenance().training_data, vec!["synthetic room".to_string()]);
}

#[test]
fn adding_fpfh_input_keeps_the_parent_descriptors_then_learns_to_use_them() {
    let cloud = room_scan(0.08);
    let pair = moved_copy_pair(&cloud);
    let mut parent = Trainer::new(&tiny_config(), quick_config(2)).unwrap();
    parent.run(&OnePair(pair.clone()), &[], None, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let path = temp_path("fpfh-parent");
    parent.save_model(&path).unwrap();
    let before = parent.extractor().describe(&cloud).unwrap();

    let input = FpfhInput::default();
    let mut child = Trainer::adding_fpfh_input(&path, None, input, quick_config(3)).unwrap();
    assert_eq!(child.model().config().fpfh_input, Some(input));
    // The new columns start at zero: the child describes as its parent does.
    let start = child.extractor().describe(&cloud).unwrap();
    let max_diff = before
        .as_slice()
        .iter()
        .zip(start.as_slice())
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(max_diff < 1e-5, "descriptors moved by {max_diff} before any step");
    // Training moves them: the FPFH inputs now change the descriptors.
    child.run(&OnePair(pair), &[], None, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let weight = fusion_fpfh_columns(&child);
    assert!(weight > 0.0, "the FPFH columns are still zero after 3 steps");
    // Its file round-trips, and a second addition is refused.
    let child_path = temp_path("fpfh-child");
    child.save_model(&child_path).unwrap();
    let (loaded, file) = MsSvConvExtractor::from_file(&child_path).unwrap();
    assert_eq!(file.config.fpfh_input, Some(input));
    let direct = child.extractor().describe(&cloud).unwrap();
    assert_eq!(loaded.describe(&cloud).unwrap().as_slice(), direct.as_slice());
    let again = Trainer::adding_fpfh_input(&child_path, None, input, quick_config(1));
    assert!(again.unwrap_err().to_string().contains("already reads FPFH"));
}

#[test]
fn the_fpfh_skip_starts_as_the_histogram_then_opens_the_learned_branch() {
    let cloud = room_scan(0.08);
    let pair = moved_copy_pair(&cloud);
    let parent = Trainer::new(&tiny_config(), quick_config(1)).unwrap();
    let path = temp_path("fpfh-skip-parent");
    parent.save_model(&path).unwrap();
    let input = FpfhInput { skip: true, ..FpfhInput::default() };
    let mut child = Trainer::adding_fpfh_input(&path, None, input, quick_config(3)).unwrap();
    // At step 0 the descriptor is the histogram's first 32 bins, renormalised.
    let start = child.extractor().describe(&cloud).unwrap();
    let finest_m = tiny_config().grid_sizes_m[0];
    let rows =
        msreg_model::fpfh_input::fpfh_input_rows(cloud.positions(), finest_m, &input).unwrap();
    let dim = msreg_model::fpfh_input::FPFH_INPUT_DIM;
    for (i, row) in rows.chunks(dim).enumerate().step_by(17) {
        let kept = &row[..32];
        let norm = kept.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-20);
        for (a, b) in start.row(i).iter().zip(kept) {
            assert!((a - b / norm).abs() < 1e-5, "point {i}: {a} against {}", b / norm);
        }
    }
    // Training opens the gate of the learned branch.
    child.run(&OnePair(pair), &[], None, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let data = child.varmap().data().lock().unwrap();
    let gate = data["fpfh_skip.gate"].as_tensor().to_vec1::<f32>().unwrap()[0];
    assert!(gate != 0.0, "the gate is still closed after 3 steps");
}

#[test]
fn a_bounded_gate_keeps_the_descriptor_near_the_histogram() {
    let cloud = room_scan(0.08);
    let parent = Trainer::new(&tiny_config(), quick_config(1)).unwrap();
    let path = temp_path("fpfh-gate-parent");
    parent.save_model(&path).unwrap();
    let finest_m = tiny_config().grid_sizes_m[0];
    let dim = msreg_model::fpfh_input::FPFH_INPUT_DIM;
    // The smallest cosine between a point's descriptor and its histogram's first 32 bins,
    // with the gate forced wide open.
    let min_cosine = |gate_bound: Option<f64>| {
        let input = FpfhInput { skip: true, gate_bound, ..FpfhInput::default() };
        let child = Trainer::adding_fpfh_input(&path, None, input, quick_config(1)).unwrap();
        {
            let data = child.varmap().data().lock().unwrap();
            let gate = &data["fpfh_skip.gate"];
            gate.set(&gate.as_tensor().ones_like().unwrap().affine(100.0, 0.0).unwrap()).unwrap();
        }
        let d = child.extractor().describe(&cloud).unwrap();
        let rows =
            msreg_model::fpfh_input::fpfh_input_rows(cloud.positions(), finest_m, &input).unwrap();
        rows.chunks(dim)
            .enumerate()
            .filter_map(|(i, row)| {
                let norm = row[..32].iter().map(|v| v * v).sum::<f32>().sqrt();
                (norm > 0.0).then(|| {
                    d.row(i).iter().zip(&row[..32]).map(|(a, b)| a * b / norm).sum::<f32>()
                })
            })
            .fold(f32::INFINITY, f32::min)
    };
    // A weight of at most 0.5 on a unit vector beside the kept bins (nearly all of a unit
    // histogram): within about 30° (cos 0.866), 37° if the dropped bin held a third of it.
    let bounded = min_cosine(Some(0.5));
    assert!(bounded >= 0.8, "bounded: {bounded}");
    let free = min_cosine(None);
    assert!(free < bounded, "free gate {free} vs bounded {bounded}");
}

/// The histogram-only, multi-scale input of docs/model.md: the learned branch reads one
/// FPFH per grid and nothing else.
fn histogram_only_config() -> msreg_model::ModelConfig {
    let input = FpfhInput {
        skip: true,
        interpolate: true,
        per_grid: true,
        histogram_only: true,
        ..FpfhInput::default()
    };
    msreg_model::ModelConfig { fpfh_input: Some(input), ..tiny_config() }
}

#[test]
fn a_histogram_only_network_has_no_unet_and_describes_a_turned_cloud_alike() {
    let config = histogram_only_config();
    assert_eq!(config.fpfh_columns(), 2 * msreg_model::fpfh_input::FPFH_INPUT_DIM);
    let cloud = room_scan(0.08);
    let mut trainer = Trainer::new(&config, quick_config(3)).unwrap();
    trainer
        .run(&OnePair(moved_copy_pair(&cloud)), &[], None, &AtomicBool::new(false), &mut |_| {})
        .unwrap();
    {
        let data = trainer.varmap().data().lock().unwrap();
        assert!(data.keys().all(|k| !k.starts_with("heads.")), "{:?}", data.keys());
        assert_eq!(data["fusion.0.linear.weight"].as_tensor().dims(), [32, 2 * 33]);
        let gate = data["fpfh_skip.gate"].as_tensor().to_vec1::<f32>().unwrap()[0];
        assert!(gate != 0.0, "the learned branch is still shut after 3 steps");
    }
    // A quarter turn about z (exact in floating point) off the grid's lattice: the grids
    // voxelise the turned cloud into the turned voxels, and every input is invariant, so
    // the descriptors agree point for point up to rounding (a U-Net's would not).
    let shift = nalgebra::Translation3::new(0.0123, 0.0371, 0.0057);
    let placed = cloud.transformed(&shift.into());
    let turned = msreg_geometry::PointCloud::new(
        placed.positions().iter().map(|p| nalgebra::Point3::new(-p.y, p.x, p.z)).collect(),
    );
    let a = trainer.extractor().describe(&placed).unwrap();
    let b = trainer.extractor().describe(&turned).unwrap();
    let cosines: Vec<f32> = (0..placed.len())
        .map(|i| a.row(i).iter().zip(b.row(i)).map(|(x, y)| x * y).sum::<f32>())
        .collect();
    let close = cosines.iter().filter(|&&c| c > 0.99).count();
    assert!(close * 100 >= placed.len() * 98, "{close} of {} points within cos 0.99", placed.len());
    // Each point's descriptor reads its own inputs only, so a subset is described alone,
    // row for row as the whole cloud's (the learned pipeline describes what it matches).
    let at: Vec<u32> = (0..placed.len() as u32).rev().step_by(2).collect();
    // More than one of the fusion's 512-row blocks, so their seams are checked too.
    assert!(at.len() > 2 * 512, "{} points", at.len());
    let subset = trainer.extractor().describe_points(&placed, &at).unwrap().unwrap();
    assert_eq!(subset.len(), at.len());
    for (k, &i) in at.iter().enumerate() {
        let gap = subset.row(k).iter().zip(a.row(i as usize)).map(|(x, y)| (x - y).abs());
        assert!(gap.fold(0f32, f32::max) < 1e-5, "point {i} described apart differs");
    }
    assert_eq!(trainer.extractor().describe_points(&placed, &[]).unwrap().unwrap().len(), 0);
    let past = [placed.len() as u32];
    assert!(trainer.extractor().describe_points(&placed, &past).unwrap().is_err());
    let unet = Trainer::new(&tiny_config(), quick_config(1)).unwrap();
    assert!(unet.extractor().describe_points(&placed, &at).is_none(), "a U-Net sees all");
    // It keeps nothing of a U-Net model, so it is not grown from one.
    let path = temp_path("histogram-only-parent");
    Trainer::new(&tiny_config(), quick_config(1)).unwrap().save_model(&path).unwrap();
    let input = histogram_only_config().fpfh_input.unwrap();
    let grown = Trainer::adding_fpfh_input(&path, None, input, quick_config(1));
    assert!(grown.unwrap_err().to_string().contains("histogram-only"));
}

#[test]
fn a_scaled_correction_interpolates_between_the_input_and_the_trained_model() {
    use msreg_model::interpolate::scale_correction;
    use msreg_model::model_file::{load_for_inference, read_model_file, write_model_file};
    let cloud = room_scan(0.08);
    let mut trainer = Trainer::new(&histogram_only_config(), quick_config(3)).unwrap();
    trainer
        .run(&OnePair(moved_copy_pair(&cloud)), &[], None, &AtomicBool::new(false), &mut |_| {})
        .unwrap();
    let trained = temp_path("correction-trained");
    trainer.save_model(&trained).unwrap();
    let file = read_model_file(&trained, &candle_core::Device::Cpu).unwrap();
    let describe = |alpha: f64| {
        let scaled = scale_correction(&file, alpha).unwrap();
        let path = temp_path(&format!("correction-{alpha}"));
        let tensors = scaled.tensors.clone().into_iter().collect();
        write_model_file(&path, &scaled.config, &scaled.provenance, &tensors, None).unwrap();
        let (model, back) = load_for_inference(&path, &candle_core::Device::Cpu).unwrap();
        assert_eq!(back.provenance.notes["correction_scale"], alpha.to_string());
        MsSvConvExtractor::new(model).describe(&cloud).unwrap()
    };
    let as_trained = trainer.extractor().describe(&cloud).unwrap();
    let (none, half, all) = (describe(0.0), describe(0.5), describe(1.0));
    assert_eq!(all.as_slice(), as_trained.as_slice(), "a scale of 1 keeps the model");
    // A scale of 0 is the untrained input: the finest histogram alone.
    let untrained = Trainer::new(&histogram_only_config(), quick_config(1)).unwrap();
    let input = untrained.extractor().describe(&cloud).unwrap();
    let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>();
    let mut moved = 0;
    for i in 0..cloud.len() {
        assert!(dot(none.row(i), input.row(i)) > 1.0 - 1e-5, "point {i}: scale 0 is not the input");
        // Halfway lies between the two ends on the great circle through them: the angles
        // from each end add up to the whole.
        let angle = |a: &[f32], b: &[f32]| dot(a, b).clamp(-1.0, 1.0).acos();
        let whole = angle(none.row(i), all.row(i));
        let parts = angle(none.row(i), half.row(i)) + angle(half.row(i), all.row(i));
        assert!((parts - whole).abs() < 1e-3, "point {i}: {parts} vs {whole}");
        moved += usize::from(whole > 1e-3 && angle(none.row(i), half.row(i)) > 1e-4);
    }
    assert!(moved * 2 > cloud.len(), "the correction moved only {moved} points");
    assert!(scale_correction(&file, 1.5).is_err());
    let unet = temp_path("correction-unet");
    Trainer::new(&tiny_config(), quick_config(1)).unwrap().save_model(&unet).unwrap();
    let unet = read_model_file(&unet, &candle_core::Device::Cpu).unwrap();
    assert!(scale_correction(&unet, 0.5).unwrap_err().to_string().contains("FPFH skip"));
}

#[test]
fn per_grid_histograms_widen_the_input_and_start_as_the_finest() {
    let cloud = room_scan(0.08);
    let single = FpfhInput { skip: true, interpolate: true, ..FpfhInput::default() };
    let describe = |input: FpfhInput| {
        let config = msreg_model::ModelConfig { fpfh_input: Some(input), ..tiny_config() };
        let trainer = Trainer::new(&config, quick_config(1)).unwrap();
        let weight_dims = {
            let data = trainer.varmap().data().lock().unwrap();
            data["fusion.0.linear.weight"].as_tensor().dims().to_vec()
        };
        (trainer.extractor().describe(&cloud).unwrap(), weight_dims)
    };
    let (one, one_dims) = describe(single);
    let (per_grid, per_grid_dims) = describe(FpfhInput { per_grid: true, ..single });
    // Two heads of 32 columns, then one or two histograms.
    assert_eq!(one_dims, [32, 2 * 32 + 33]);
    assert_eq!(per_grid_dims, [32, 2 * 32 + 2 * 33]);
    // With Δ and the gate at zero both describe with the finest histogram alone.
    assert_eq!(one.as_slice(), per_grid.as_slice());
}

/// The largest magnitude in the first fusion block's FPFH columns.
fn fusion_fpfh_columns(trainer: &Trainer) -> f32 {
    let data = trainer.varmap().data().lock().unwrap();
    let w = data["fusion.0.linear.weight"].as_tensor();
    let cols = w.dim(1).unwrap();
    let fpfh = w
        .narrow(
            1,
            cols - msreg_model::fpfh_input::FPFH_INPUT_DIM,
            msreg_model::fpfh_input::FPFH_INPUT_DIM,
        )
        .unwrap();
    fpfh.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap()
}

#[test]
fn resume_continues_bit_for_bit() {
    let pair = moved_copy_pair(&room_scan(0.08));
    let source = OnePair(pair);
    let never_stop = AtomicBool::new(false);
    let mut straight = Trainer::new(&tiny_config(), quick_config(6)).unwrap();
    let mut straight_losses = Vec::new();
    straight
        .run(&source, &[], None, &never_stop, &mut |e| {
            if let TrainEvent::Step(s) = e {
                straight_losses.push(s.loss);
            }
        })
        .unwrap();

    let path = temp_path("resume");
    let mut first = Trainer::new(&tiny_config(), quick_config(6)).unwrap();
    let stop = AtomicBool::new(false);
    let mut losses = Vec::new();
    let summary = first
        .run(&source, &[], Some(&path), &stop, &mut |e| {
            if let TrainEvent::Step(s) = e {
                losses.push(s.loss);
                if s.step == 3 {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            }
        })
        .unwrap();
    assert!(summary.interrupted);
    assert_eq!(summary.steps, 3);
    let mut resumed = Trainer::resume(&path).unwrap();
    assert_eq!(resumed.step(), 3);
    resumed
        .run(&source, &[], Some(&path), &never_stop, &mut |e| {
            if let TrainEvent::Step(s) = e {
                losses.push(s.loss);
            }
        })
        .unwrap();
    assert_eq!(losses, straight_losses, "a resumed run must repeat the straight run exactly");
    let a = msreg_model::model_file::varmap_tensors(straight.varmap());
    let b = msreg_model::model_file::varmap_tensors(resumed.varmap());
    for (name, t) in &a {
        let diff =
            (t - &b[name]).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert_eq!(diff, 0.0, "{name} differs after resume");
    }
}

#[test]
fn mismatched_weights_fail_clearly() {
    let path = temp_path("mismatch");
    Trainer::new(&tiny_config(), quick_config(1)).unwrap().save_model(&path).unwrap();
    let file = msreg_model::model_file::read_model_file(&path, &candle_core::Device::Cpu).unwrap();
    let wider = msreg_model::ModelConfig { width: 0.25, ..tiny_config() };
    let err = msreg_model::model_file::check_tensors(&path, &file, &wider).unwrap_err().to_string();
    assert!(err.contains("has shape") && err.contains("expects"), "{err}");
    let unshared = msreg_model::ModelConfig { shared_weights: false, ..tiny_config() };
    let err =
        msreg_model::model_file::check_tensors(&path, &file, &unshared).unwrap_err().to_string();
    assert!(err.contains("missing"), "{err}");
    std::fs::write(&path, b"not a model").unwrap();
    let err = MsSvConvExtractor::from_file(&path).unwrap_err().to_string();
    assert!(err.contains("not a safetensors file"), "{err}");
    let err = MsSvConvExtractor::from_file(&path.with_extension("absent")).unwrap_err();
    assert!(matches!(err, msreg_model::Error::Io { .. }), "{err}");
}
