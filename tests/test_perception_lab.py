"""Perception on the synthetic lab (`small_lab`, tptraj.sim) against its ground truth, and the two
stage scripts end to end."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

from schemas.demos import IndexRow, SceneRow, TrajectoryRow
from schemas.markers import MarkerRow
from schemas.params.perception import FitPosesParams, TriangulateParams
from schemas.perception_reports import PerceptionReport, TriangulateReport
from tptraj import io
from tptraj.perception import qc
from tptraj.perception.session import (
    fit_demos,
    read_demo_tracker,
    read_session,
    read_stereo_pair,
    triangulate_demos,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def perceived(small_lab: Any) -> dict[str, Any]:
    raw = Path(small_lab.raw)
    session = read_session(raw)
    tp, fp = TriangulateParams(), FitPosesParams()
    pairs = {d.demo_id: read_stereo_pair(raw, d, session.calibration, tp) for d in session.demos}
    markers, tri_report = triangulate_demos(pairs, session.calibration, tp)
    tracks = {d.demo_id: read_demo_tracker(raw, d, session.tool) for d in session.demos}
    scenes, traj, index, report = fit_demos(markers, tracks, session, fp)
    truth = Path(small_lab.truth)
    tm = pd.read_parquet(truth / "markers.parquet")
    td = pd.read_parquet(truth / "demos.parquet")
    mk = qc.marker_errors(markers, tm)
    cam = small_lab.params.camera
    sigma = qc.depth_sigma_mm(
        mk["z_true"].to_numpy(), cam.focal_px, cam.baseline_mm, small_lab.params.dlc.pixel_noise_px
    )
    objects = qc.object_errors(
        scenes, pd.read_parquet(truth / "objects.parquet"), small_lab.up_axis
    )
    grip = qc.gripper_errors(traj, pd.read_parquet(truth / "trajectories.parquet"))
    faulty = set(td.loc[td["faulty"], "demo_id"])
    return {
        "session": session,
        "pairs": pairs,
        "truth_markers": tm,
        "markers": markers,
        "tri_report": tri_report,
        "scenes": scenes,
        "traj": traj,
        "index": index,
        "report": report,
        "mk": mk,
        "objects": objects,
        "grip": grip,
        "tracks": tracks,
        "stats": qc.summary(mk, objects, grip, faulty, sigma),
        "faulty": faulty,
    }


def test_outputs_satisfy_their_schemas(perceived: dict[str, Any]) -> None:
    from schemas.contract import validate_frame

    validate_frame(perceived["markers"], MarkerRow)
    validate_frame(perceived["scenes"], SceneRow)
    validate_frame(perceived["traj"], TrajectoryRow)
    validate_frame(perceived["index"], IndexRow)
    TriangulateReport.model_validate(perceived["tri_report"])
    PerceptionReport.model_validate(perceived["report"])
    idx = perceived["index"]
    assert set(idx["split"]) == {"unassigned"} and set(idx["source"]) == {"simulate"}
    assert len(idx) == 30 and perceived["report"]["dropped"] == []
    for demo in perceived["tri_report"]["demos"].values():
        by_ind = demo["points_by_individual"].values()
        assert {k: sum(c[k] for c in by_ind) for k in demo["points"]} == demo["points"]
    n_ok = sum(d["points"]["ok"] for d in perceived["tri_report"]["demos"].values())
    assert n_ok == len(perceived["markers"])


def test_marker_error_matches_the_stereo_depth_formula(perceived: dict[str, Any]) -> None:
    s = perceived["stats"]
    # formats.md §7: depth error ~ N(0, Z² √2 σ_px / (f B)); |N(0,1)| has median 0.674, p95 1.96
    assert 0.60 < s["depth_error_over_sigma_median"] < 0.78
    assert 1.70 < s["depth_error_over_sigma_p95"] < 2.30
    # absolute figures at ~0.9 m, 2 px: σ_Z ≈ 13 mm -> median ≈ 8.8 mm (measured 8.9, p95 29)
    assert 7.0 < s["markers_clean_median_mm"] < 11.0
    assert s["markers_median_mm"] < 11.0 and s["markers_p95_mm"] < 40.0


def test_continuity_check_rejects_wrong_matches_not_good_points(
    perceived: dict[str, Any],
) -> None:
    off = TriangulateParams(max_jump_mm=None)
    markers_off, _ = triangulate_demos(perceived["pairs"], perceived["session"].calibration, off)
    wrong = {}
    for name, markers in (("off", markers_off), ("on", perceived["markers"])):
        mk = qc.marker_errors(markers, perceived["truth_markers"])
        clean = (mk["state_left"] == "visible") & (mk["state_right"] == "visible")
        wrong[name] = (int((~clean).sum()), int(clean.sum()), int((mk["err_mm"] > 50).sum()))
    rejected = perceived["tri_report"]["totals"]["continuity"]
    assert rejected == len(markers_off) - len(perceived["markers"]) > 0
    # measured on this lab: 73 % of the outliers and swaps that pass the other checks caught
    # (675 -> 183), 0.08 % of the clean points lost (29), points > 50 mm off 578 -> 91
    assert wrong["on"][0] < 0.4 * wrong["off"][0]
    assert wrong["off"][1] - wrong["on"][1] < 0.002 * wrong["off"][1]
    assert wrong["on"][2] < 0.3 * wrong["off"][2]


def test_quirks_never_produce_a_point(perceived: dict[str, Any]) -> None:
    mk = perceived["mk"]
    for view in ("state_left", "state_right"):
        states = set(mk[view])
        # missing / NaN with likelihood 1 / 0,0,0 / low confidence / outside: never a point
        assert states <= {"visible", "outlier", "swap"}, states
    counts = perceived["tri_report"]["demos"]
    zero = sum(d["normalised_missing"]["left"]["zero_triplet"] for d in counts.values())
    nan_l1 = sum(
        d["normalised_missing"]["left"]["nan_xy_likelihood_ge_cutoff"] for d in counts.values()
    )
    assert zero > 0 and nan_l1 > 0  # the lab does emit the quirks


def test_initial_object_poses(perceived: dict[str, Any]) -> None:
    s = perceived["stats"]
    assert s["objects_pos_median_mm"] <= 5.0 and s["objects_yaw_median_deg"] <= 5.0
    # pinned with margin (measured on small_lab: 1.4 mm, p95 5.5 mm; yaw 0.21°, p95 3.3°)
    assert s["objects_pos_median_mm"] < 2.5 and s["objects_yaw_median_deg"] < 1.0
    assert s["objects_pos_p95_mm"] < 9.0 and s["objects_yaw_p95_deg"] < 6.0
    rep = perceived["report"]["demos"]
    for demo_id, demo in rep.items():
        for inst, obj in demo["objects"].items():
            assert obj["frames_used"] >= 3, (demo_id, inst)
            assert (
                obj["last_frame"] < (obj["reach_frame"] or 10**9)
                or obj["reached_before_min_frames"]
            )


def test_gripper_trajectories_and_gaps(perceived: dict[str, Any]) -> None:
    s = perceived["stats"]
    # measured 0.27 mm, p95 0.52 mm (NDI noise 0.15 mm per axis + tremor-free truth)
    assert s["gripper_clean_median_mm"] <= 1.0 and s["gripper_clean_p95_mm"] < 1.0
    grip = perceived["grip"]
    tracks = perceived["tracks"]
    gap_err = np.concatenate(
        [
            grip[grip["demo_id"] == d]["err_mm"].to_numpy()[~t.valid]
            for d, t in tracks.items()
            if d not in perceived["faulty"]
        ]
    )
    assert len(gap_err) > 20  # the tracker does drop out
    # cubic-spline rows over drop-outs of smooth hand motion, gaps of every length included
    # (measured on small_lab seed 4242: median 0.9 mm, p95 16.6 mm — the p95 is set by the
    # few gaps of 8-14 frames during fast transport, which is why such gaps flag the demo)
    assert np.median(gap_err) < 2.0 and np.percentile(gap_err, 95) < 25.0
    flagged = {f["demo_id"] for f in perceived["report"]["flagged"]}
    longest = {
        d: max(np.diff(np.flatnonzero(np.diff(np.r_[0, ~t.valid, 0].astype(int))))[::2], default=0)
        for d, t in tracks.items()
    }
    assert flagged == {d for d, n in longest.items() if n > FitPosesParams().max_gap_frames}


def test_stages_run_end_to_end(small_lab: Any, tmp_path: Path) -> None:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["paths"] = {
        **params["paths"],
        "raw": str(small_lab.raw),
        "markers": str(tmp_path / "markers.parquet"),
        "demos": str(tmp_path / "demos"),
        "reports": str(tmp_path / "reports"),
    }
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    for stage in ("triangulate", "fit_poses"):
        run = subprocess.run(
            [sys.executable, "-m", f"stages.{stage}"],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        )
        assert run.returncode == 0, run.stderr
    assert len(io.read_table(tmp_path / "demos" / "index.parquet", IndexRow)) == 30
    io.read_table(tmp_path / "markers.parquet", MarkerRow)
    report = io.read_json(tmp_path / "reports" / "perception.json")
    assert {"flagged", "dropped", "demos", "gripper_gaps"} <= set(report)
    # every folder of recordings is listed in demos.csv: the report has no unlisted_folders
    assert "unlisted_folders" not in io.read_json(tmp_path / "reports" / "triangulate.json")
