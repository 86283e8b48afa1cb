//! End-to-end registration of the real pairs with ground truth in ../shared/data, and of the
//! synthetic demo pair, with the classical pipeline (FPFH + RANSAC + ICP).

mod real_pairs;
mod synthetic;
