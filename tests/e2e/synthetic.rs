use msreg::{PipelineConfig, classical, evaluate};
use msreg_geometry::synthetic::demo_pair;

#[test]
fn demo_pair_registers_within_a_degree() {
    for seed in [2021, 7] {
        let pair = demo_pair(seed).unwrap();
        let config = PipelineConfig::for_base_voxel(0.025, seed);
        let outcome = classical(&config).unwrap().run(&pair.src, &pair.tgt, &config).unwrap();
        let eval = evaluate(&outcome, &pair.t_tgt_from_src, config.inlier_distance_m());
        assert!(outcome.valid, "seed {seed}: no valid estimate");
        assert!(eval.rre_deg < 1.0 && eval.rte_m < 0.03, "seed {seed}: {eval:?}");
    }
}
