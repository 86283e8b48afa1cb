"""Checks that our FPFH is Open3D's `compute_fpfh_feature`, point by point.

Reads a PLY with positions and normals and our descriptors (a text matrix, one row per
point), recomputes FPFH with Open3D on exactly that cloud and those normals, and prints one
JSON object with the agreement.

    python3 bench/peers/open3d_fpfh_agreement.py --cloud C.ply --ours D.txt --radius 0.25 --max-nn 100
"""

import argparse
import json

import numpy as np
import open3d as o3d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cloud", required=True)
    ap.add_argument("--ours", required=True)
    ap.add_argument("--radius", type=float, required=True)
    ap.add_argument("--max-nn", type=int, default=100)
    args = ap.parse_args()
    pcd = o3d.io.read_point_cloud(args.cloud)
    assert pcd.has_normals(), "the cloud must carry normals"
    theirs = np.asarray(o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=args.radius, max_nn=args.max_nn)).data).T
    ours = np.loadtxt(args.ours, dtype=np.float64, ndmin=2)
    assert ours.shape == theirs.shape, (ours.shape, theirs.shape)
    diff = np.abs(ours - theirs)
    per_point = np.linalg.norm(ours - theirs, axis=1) / np.maximum(np.linalg.norm(theirs, axis=1), 1e-12)
    print(json.dumps({
        "points": int(ours.shape[0]),
        "max_abs_diff": float(diff.max()),
        "mean_abs_diff": float(diff.mean()),
        "median_relative_l2": float(np.median(per_point)),
        "p99_relative_l2": float(np.quantile(per_point, 0.99)),
        "fraction_within_1e-3_relative": float((per_point < 1e-3).mean()),
    }))


if __name__ == "__main__":
    main()
