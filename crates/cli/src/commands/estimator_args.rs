//! The flags of the compatibility-based estimators' parameters, shared by `register` and
//! `eval` so both take the same names with the same defaults (`msreg::estimator`).

use clap::Args;
use msreg::estimator::{MacOverrides, Sc2Overrides};

/// SC²-PCR's parameters as flags; each left out keeps the paper's 3DMatch value, lengths
/// scaled by the base voxel / 0.025 (`msreg::estimator::sc2_config`).
#[derive(Debug, Clone, Args)]
pub(crate) struct Sc2Args {
    /// SC²-PCR: two matches are compatible when their points' distances differ by less than
    /// this, metres (the paper's d_thr; default 0.1 scaled).
    #[arg(long)]
    sc2_compatibility_m: Option<f64>,
    /// SC²-PCR: a match is an inlier of a motion within this, metres (default 0.1 scaled).
    #[arg(long)]
    sc2_inlier_distance_m: Option<f64>,
    /// SC²-PCR: seeds, at most this fraction of the matches (default 0.1).
    #[arg(long)]
    sc2_seed_ratio: Option<f64>,
    /// SC²-PCR: matches in a seed's consensus set, the seed included (default 20).
    #[arg(long)]
    sc2_consensus_size: Option<usize>,
    /// SC²-PCR: non-maximum suppression radius of the seeds, metres (default 0.1 scaled).
    #[arg(long)]
    sc2_nms_radius_m: Option<f64>,
}

impl Sc2Args {
    /// The flags given, as changes to the defaults.
    pub(crate) fn overrides(&self) -> Sc2Overrides {
        Sc2Overrides {
            compatibility_m: self.sc2_compatibility_m,
            inlier_distance_m: self.sc2_inlier_distance_m,
            seed_ratio: self.sc2_seed_ratio,
            consensus_size: self.sc2_consensus_size,
            nms_radius_m: self.sc2_nms_radius_m,
        }
    }
}

/// MAC's parameters as flags; each left out keeps the paper's 3DMatch value, lengths scaled
/// by the base voxel / 0.025 (`msreg::estimator::mac_config`).
#[derive(Debug, Clone, Args)]
pub(crate) struct MacArgs {
    /// MAC: two matches are compatible when their points' distances differ by less than this,
    /// metres (default 0.1 scaled).
    #[arg(long)]
    mac_compatibility_m: Option<f64>,
    /// MAC: a match is an inlier of a motion within this, metres (default 0.1 scaled).
    #[arg(long)]
    mac_inlier_distance_m: Option<f64>,
    /// MAC: at most this many matches enter the graph, the best by second-order degree
    /// (default 1000).
    #[arg(long)]
    mac_max_graph_nodes: Option<usize>,
    /// MAC: bit-set words the clique search may touch before it stops with the cliques found,
    /// its time bound (default 2·10⁷).
    #[arg(long)]
    mac_max_search_words: Option<usize>,
}

impl MacArgs {
    /// The flags given, as changes to the defaults.
    pub(crate) fn overrides(&self) -> MacOverrides {
        MacOverrides {
            compatibility_m: self.mac_compatibility_m,
            inlier_distance_m: self.mac_inlier_distance_m,
            max_graph_nodes: self.mac_max_graph_nodes,
            max_search_words: self.mac_max_search_words,
        }
    }
}
