"""Benchmark: triangulate + fit_poses on the default synthetic lab (120 demos).

    python benchmarks/perception.py [--raw data/raw --truth data/truth] [--threads 2]

Without --raw the default lab is simulated into a temporary directory first (not timed).
Prints the seconds and rows/s of each phase (goal: ≤ 10 s in total on 2 cores), the speed-up
over a per-point / per-frame Python loop measured in the same run on a few demos (cv2 per
point, `tptraj.geometry.rigid_fit` per frame), and the errors against the simulator's truth.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from tptraj.cli import positive_int  # argparse only: the thread limits below still come first


def _limit_threads(n: int) -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(n)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--raw", type=Path)
    parser.add_argument("--truth", type=Path)
    parser.add_argument("--threads", type=positive_int, default=2)
    parser.add_argument("--reference-demos", type=positive_int, default=3)
    args = parser.parse_args()
    _limit_threads(args.threads)

    import cv2
    import numpy as np
    import pandas as pd

    from schemas.params.perception import FitPosesParams, TriangulateParams
    from schemas.params.simulate import SimulateParams
    from tptraj.geometry import DegenerateMarkerSet, rigid_fit
    from tptraj.perception import qc
    from tptraj.perception.poses import observed_markers
    from tptraj.perception.session import (
        fit_demos,
        read_demo_tracker,
        read_session,
        read_stereo_pair,
        triangulate_demos,
    )

    cv2.setNumThreads(args.threads)
    tmp = None
    sim = SimulateParams()
    if args.raw is None:
        from tptraj.sim.lab import simulate_lab, write_lab

        tmp = tempfile.TemporaryDirectory(prefix="bench_perception_")
        args.raw, args.truth = Path(tmp.name) / "raw", Path(tmp.name) / "truth"
        t = time.perf_counter()
        write_lab(simulate_lab(sim, np.random.default_rng(sim.seed)), args.raw, args.truth)
        print(f"simulated the default lab in {time.perf_counter() - t:.1f} s (not timed)")

    tp, fp = TriangulateParams(), FitPosesParams()
    clock = {}
    t0 = time.perf_counter()
    session = read_session(args.raw)
    pairs = {
        d.demo_id: read_stereo_pair(args.raw, d, session.calibration, tp, session.templates)
        for d in session.demos
    }
    clock["read DLC CSVs"] = time.perf_counter() - t0
    t = time.perf_counter()
    markers, tri_report = triangulate_demos(pairs, session.calibration, tp)
    clock["triangulate"] = time.perf_counter() - t
    t = time.perf_counter()
    tracks = {d.demo_id: read_demo_tracker(args.raw, d, session.tool) for d in session.demos}
    clock["read NDI CSVs"] = time.perf_counter() - t
    t = time.perf_counter()
    scenes, traj, _index, report = fit_demos(markers, tracks, session, fp)
    clock["fit_poses"] = time.perf_counter() - t
    total = time.perf_counter() - t0
    n_kp = sum(tri_report["totals"].values())
    n_frames = sum(len(p.left.frames) for p in pairs.values())
    print(
        f"\n{len(session.demos)} demos, {n_frames} frames, {n_kp} keypoint entries, "
        f"{len(markers)} markers, {len(traj)} trajectory rows"
    )
    for name, sec in clock.items():
        print(f"  {name:<14} {sec:6.2f} s")
    print(
        f"  {'total':<14} {total:6.2f} s  ({n_kp / total:,.0f} keypoints/s; goal ≤ 10 s: "
        f"{'met' if total <= 10 else 'NOT met'})"
    )

    # reference: the same work with Python loops, on a few demos, scaled per item
    ids = [d.demo_id for d in session.demos[: args.reference_demos]]
    calib = session.calibration
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = np.hstack([calib.R, calib.T[:, None]])
    t = time.perf_counter()
    n_loop = 0
    for demo_id in ids:
        left, right = pairs[demo_id].left, pairs[demo_id].right
        for f in range(left.xy.shape[0]):
            for k in range(left.xy.shape[1]):
                a, b = left.xy[f, k, 0], right.xy[f, k, 0]
                if np.isfinite(a).all() and np.isfinite(b).all():
                    na = cv2.undistortPoints(a.reshape(1, 1, 2), calib.K1, calib.D1).reshape(2, 1)
                    nb = cv2.undistortPoints(b.reshape(1, 1, 2), calib.K2, calib.D2).reshape(2, 1)
                    cv2.triangulatePoints(P1, P2, na, nb)
                n_loop += 1
    loop_tri = (time.perf_counter() - t) / max(n_loop, 1)
    vec_tri = clock["triangulate"] / n_kp
    t = time.perf_counter()
    n_fits = 0
    by_demo = dict(tuple(markers.groupby("demo_id", sort=False)))
    for demo in session.demos[: args.reference_demos]:
        n = len(tracks[demo.demo_id].valid)
        for inst, otype in demo.individuals.items():
            names = list(session.templates[otype])
            tpl = np.stack([session.templates[otype][m] for m in names])
            obs, mask = observed_markers(by_demo[demo.demo_id], inst, names, n)
            for f in range(n):
                try:
                    rigid_fit(tpl[mask[f]], obs[f][mask[f]])
                except DegenerateMarkerSet:
                    pass
                n_fits += 1
    loop_fit = (time.perf_counter() - t) / max(n_fits, 1)
    n_all_fits = sum(len(tracks[d.demo_id].valid) * len(d.individuals) for d in session.demos)
    vec_fit = clock["fit_poses"] / n_all_fits
    print(
        f"\nreference loops ({len(ids)} demos): triangulation {loop_tri * 1e6:.1f} µs/keypoint "
        f"vs {vec_tri * 1e6:.2f} vectorised (×{loop_tri / vec_tri:.0f}); rigid fit "
        f"{loop_fit * 1e6:.0f} µs/frame (without leave-one-out) vs {vec_fit * 1e6:.1f} "
        f"vectorised with leave-one-out (×{loop_fit / vec_fit:.1f})"
    )

    if args.truth is not None and (args.truth / "markers.parquet").exists():
        mk = qc.marker_errors(markers, pd.read_parquet(args.truth / "markers.parquet"))
        calib_f = float(calib.K1[0, 0])
        sigma = qc.depth_sigma_mm(
            mk["z_true"].to_numpy(), calib_f, float(np.linalg.norm(calib.T)), sim.dlc.pixel_noise_px
        )
        td = pd.read_parquet(args.truth / "demos.parquet")
        stats = qc.summary(
            mk,
            qc.object_errors(scenes, pd.read_parquet(args.truth / "objects.parquet"), "y"),
            qc.gripper_errors(traj, pd.read_parquet(args.truth / "trajectories.parquet")),
            set(td.loc[td["faulty"], "demo_id"]),
            sigma,
        )
        print("\naccuracy vs truth (targets: objects ≤ 5 mm and ≤ 5° yaw median; gripper ≤ 1 mm):")
        print(json.dumps({k: round(v, 3) for k, v in stats.items()}, indent=1))
        print(
            f"flagged {len(report['flagged'])}, dropped {len(report['dropped'])}, rejected "
            f"points { {k: v for k, v in tri_report['totals'].items() if k != 'ok'} }"
        )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
