"""Open3D's side of `cargo xtask bench classical`: the same stages on the same input.

Voxel downsample + normals + FPFH on both clouds, then feature-matching RANSAC (mutual filter,
n = 3, edge length 0.9, distance 1.5 voxels, 100k iterations, confidence 0.999), then
point-to-plane ICP. Prints one JSON object with the stage times (median of --repeats) and the
errors against the ground truth.

    pip install open3d   # and: apt-get install libusb-1.0-0
    OMP_NUM_THREADS=2 python3 bench/peers/open3d_classical.py --src A.ply --tgt B.ply --gt T.txt
"""

import argparse
import json
import statistics
import time

import numpy as np
import open3d as o3d


def rotation_error_deg(a, b):
    r = a[:3, :3] @ b[:3, :3].T
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def preprocess(pcd, voxel):
    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    return down, fpfh


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--src", required=True)
    ap.add_argument("--tgt", required=True)
    ap.add_argument("--gt", required=True, help="4x4 text matrix T_tgt_from_src")
    ap.add_argument("--voxel", type=float, default=0.05, help="FPFH voxel, metres")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    o3d.utility.random.seed(args.seed)
    src = o3d.io.read_point_cloud(args.src)
    tgt = o3d.io.read_point_cloud(args.tgt)
    gt = np.loadtxt(args.gt, comments="#")
    reg = o3d.pipelines.registration
    distance = 1.5 * args.voxel
    t_pre, t_ransac, t_icp, runs = [], [], [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        s_down, s_f = preprocess(src, args.voxel)
        t_down, t_f = preprocess(tgt, args.voxel)
        t1 = time.perf_counter()
        result = reg.registration_ransac_based_on_feature_matching(
            s_down, t_down, s_f, t_f, True, distance,
            reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
             reg.CorrespondenceCheckerBasedOnDistance(distance)],
            reg.RANSACConvergenceCriteria(100000, 0.999))
        t2 = time.perf_counter()
        icp = reg.registration_icp(
            s_down, t_down, 0.4 * args.voxel, result.transformation,
            reg.TransformationEstimationPointToPlane())
        t3 = time.perf_counter()
        t_pre.append(t1 - t0)
        t_ransac.append(t2 - t1)
        t_icp.append(t3 - t2)
        runs.append((result.transformation, icp.transformation))
    ransac_t, icp_t = runs[-1]
    print(json.dumps({
        "peer": "open3d " + o3d.__version__,
        "fpfh_voxel_m": args.voxel,
        "n_src_down": len(s_down.points), "n_tgt_down": len(t_down.points),
        "preprocess_s": statistics.median(t_pre),
        "ransac_s": statistics.median(t_ransac),
        "icp_s": statistics.median(t_icp),
        "ransac_rre_deg": [rotation_error_deg(r, gt) for r, _ in runs],
        "ransac_rte_m": [float(np.linalg.norm(r[:3, 3] - gt[:3, 3])) for r, _ in runs],
        "icp_rre_deg": rotation_error_deg(icp_t, gt),
        "icp_rte_m": float(np.linalg.norm(icp_t[:3, 3] - gt[:3, 3])),
    }))


if __name__ == "__main__":
    main()
