"""Triangulation and template fitting on hand-made geometry with known truth."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.params.perception import FitPosesParams, TriangulateParams
from tests import perception_synth as syn
from tptraj.geometry import (
    DegenerateMarkerSet,
    matrix_to_pose,
    ndq,
    pose_to_matrix,
    quat_about_axis,
    quat_angle,
    quat_normalise,
    quat_rotate,
    quat_slerp,
    rigid_fit,
    rigid_fit_batch,
)
from tptraj.perception.calibration import StereoCalibration
from tptraj.perception.dlc import DlcTable
from tptraj.perception.poses import (
    FitConfig,
    fill_gaps,
    fit_frames,
    initial_pose,
    resample_poses,
    tip_pose,
    tracker_clock,
)
from tptraj.perception.session import (
    fit_demos,
    read_demo_tracker,
    read_session,
    read_stereo_pair,
    triangulate_demos,
)
from tptraj.perception.triangulate import (
    CHEIRALITY,
    DEPTH,
    EPIPOLAR,
    JUMP,
    MISSING_LEFT,
    OK,
    REPROJ,
    TriangulationChecks,
    continuity_outliers,
    markers_frame,
    triangulate_views,
)

CALIB = StereoCalibration(
    syn.K, syn.D, syn.K, syn.D, syn.R_STEREO, syn.T_STEREO, syn.W, syn.H, False, "test"
)
CHECKS = TriangulationChecks(12.0, 10.0, 300.0, 3000.0)
CFG = FitConfig(0.05, 0.5, 1.0, 30.0)


def _tables(
    points: np.ndarray, extra_left: np.ndarray | None = None, lik: float = 0.99
) -> tuple[DlcTable, DlcTable]:
    """One frame per point (F, 3), one keypoint; optional second left candidate (F, 2)."""
    n = len(points)
    left = syn.project(points, "left")[:, None, None, :]
    right = syn.project(points, "right")[:, None, None, :]
    lik_l = np.full((n, 1, 1), lik)
    if extra_left is not None:
        left = np.concatenate([extra_left[:, None, None, :], left], axis=2)
        right = np.concatenate([right, np.full_like(right, np.nan)], axis=2)
        lik_l = np.concatenate([np.full((n, 1, 1), 1.0), lik_l], axis=2)
    lik_r = np.where(np.isfinite(right[..., 0]), lik, np.nan)
    frames, keys = np.arange(n), [("obj1", "m")]
    return (DlcTable("L", frames, keys, left, lik_l), DlcTable("R", frames, keys, right, lik_r))


def test_triangulation_is_exact_on_noise_free_distorted_pixels(rng: np.random.Generator) -> None:
    pts = np.column_stack(
        [rng.uniform(-300, 300, 200), rng.uniform(-200, 200, 200), rng.uniform(500, 2000, 200)]
    )
    tri = triangulate_views(CALIB, *_tables(pts), CHECKS)
    assert (tri.status == OK).all()
    # method A: undistort to normalised coordinates, [I|0] / [R|T], physical left frame
    # (cv2.undistortPoints iterates: ~1e-6 mm, far below any noise)
    assert np.abs(tri.points[:, 0] - pts).max() < 1e-4
    assert tri.reproj_px.max() < 1e-4 and tri.epipolar_px.max() < 1e-4


def test_triangulation_picks_the_pair_with_the_smallest_epipolar_error() -> None:
    pts = np.array([[0.0, 0.0, 1000.0], [50.0, 20.0, 900.0]])
    decoy = syn.project(pts, "left") + np.array([0.0, 40.0])  # off the epipolar line
    left, right = _tables(pts, extra_left=decoy)
    tri = triangulate_views(CALIB, left, right, CHECKS)
    assert (tri.status == OK).all()
    assert np.abs(tri.points[:, 0] - pts).max() < 1e-4
    # the decoy has the higher likelihood (1.0): the argmax rule would have taken it
    assert tri.likelihood[:, 0] == pytest.approx(0.99)


def test_triangulation_rejections_by_reason() -> None:
    pts = np.array(
        [
            [0.0, 0.0, 1000.0],
            [0.0, 0.0, 5000.0],
            [0.0, 0.0, -800.0],
            [10.0, 0.0, 1000.0],
            [20.0, 0.0, 1000.0],
            [30.0, 0.0, 1000.0],
        ]
    )
    left, right = _tables(pts)
    left.xy[3, 0, 0, 1] += 40.0  # far off the epipolar line
    left.xy[4, 0, 0, :] = np.nan  # missing in the left view
    tri = triangulate_views(CALIB, left, right, CHECKS)
    assert tri.status[:, 0].tolist() == [OK, DEPTH, CHEIRALITY, EPIPOLAR, MISSING_LEFT, OK]
    counts = tri.counts()
    assert counts["ok"] == 2 and counts["depth_range"] == 1 and counts["cheirality"] == 1
    # a vertical offset that passes a loose epipolar check still fails the reprojection check
    loose = TriangulationChecks(100.0, 10.0, 300.0, 3000.0)
    tri = triangulate_views(CALIB, left, right, loose)
    assert tri.status[3, 0] == REPROJ and np.isnan(tri.reproj_px[3, 0])
    table = markers_frame("d", left.frames, left.keys, tri)
    assert table["frame"].tolist() == [0, 5]  # rejected points are never rows


def test_continuity_rejects_spikes_not_fast_steady_motion() -> None:
    # one keypoint moving 80 mm a frame (1 m/s at 12.5 Hz), stopping dead at frame 12
    frames = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 20, 21])
    x = np.minimum(frames, 12) * 80.0
    points = np.stack([x, np.zeros_like(x), np.full_like(x, 1000.0)], axis=1)[:, None, :]
    points[5, 0, 2] += 150.0  # a wrong match along the epipolar line: depth off
    points[8, 0, 2] += 61.0  # just past the limit; its neighbours' lines bend by only 30.5
    points[15, 0, 2] += 500.0  # after a 6-frame gap and before the track's end: not judged
    ok = np.ones((len(frames), 1), dtype=bool)
    ok[10] = False  # a missing point: its neighbours are compared across it (2 frames)
    flagged = continuity_outliers(frames, points, ok, max_jump_mm=60.0, window=3)
    # frame 5's neighbours 4 and 6 lie 75 mm off their bent lines, but the spike goes first
    assert np.flatnonzero(flagged[:, 0]).tolist() == [5, 8]
    assert not continuity_outliers(frames, points, ok, max_jump_mm=160.0, window=3).any()
    # with a 1-frame window the gap at frame 10 leaves frames 9 and 11 unjudged: same answer
    assert np.flatnonzero(continuity_outliers(frames, points, ok, 60.0, 1)[:, 0]).tolist() == [
        5,
        8,
    ]


def test_triangulation_rejects_a_depth_jump_that_reprojects_perfectly() -> None:
    pts = np.column_stack([np.linspace(-100, 100, 9), np.zeros(9), np.full(9, 1000.0)])
    pts[4, 2] = 1250.0  # consistent in both views: passes epipolar and reprojection checks
    left, right = _tables(pts)
    assert (triangulate_views(CALIB, left, right, CHECKS).status == OK).all()
    tri = triangulate_views(CALIB, left, right, replace(CHECKS, max_jump_mm=60.0))
    assert tri.status[:, 0].tolist() == [OK] * 4 + [JUMP] + [OK] * 4
    assert tri.counts()["continuity"] == 1 and np.isnan(tri.points[4]).all()


def test_triangulation_noise_matches_the_stereo_depth_formula(rng: np.random.Generator) -> None:
    n, sigma_px, z = 4000, 2.0, 1000.0
    pts = np.column_stack([rng.uniform(-100, 100, n), rng.uniform(-100, 100, n), np.full(n, z)])
    left, right = _tables(pts)
    left.xy[...] += rng.normal(scale=sigma_px, size=left.xy.shape)
    right.xy[...] += rng.normal(scale=sigma_px, size=right.xy.shape)
    tri = triangulate_views(CALIB, left, right, TriangulationChecks(1e3, 1e3, 300, 3000))
    err_z = tri.points[:, 0, 2] - pts[:, 2]
    # formats.md §7: σ_Z = Z² σ_d / (f B), σ_d = √2 σ_px -> 16.8 mm at 1 m, 2 px, f 1400, B 120
    predicted = z**2 * np.sqrt(2) * sigma_px / (1400.0 * np.linalg.norm(syn.T_STEREO))
    assert np.std(err_z) == pytest.approx(predicted, rel=0.08)


# --- rigid fitting -----------------------------------------------------------------------------


@st.composite
def _fit_case(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_sets, n_markers = draw(st.integers(1, 12)), draw(st.integers(3, 8))
    p_visible = draw(st.floats(0.3, 1.0))
    template = rng.normal(scale=draw(st.floats(5.0, 200.0)), size=(n_markers, 3))
    while _ratio(template) < 0.2:
        template = rng.normal(scale=50.0, size=(n_markers, 3))
    masks = []
    for _ in range(n_sets):
        m = rng.random(n_markers) < p_visible
        for _ in range(1000):  # redraw until ≥ 3 non-collinear markers are visible
            if m.sum() >= 3 and _ratio(template[m]) > 0.05:
                break
            m = rng.random(n_markers) < max(p_visible, 0.5)
        else:
            m = np.ones(n_markers, bool)
        masks.append(m)
    q = quat_normalise(rng.normal(size=(n_sets, 4)))
    t = rng.uniform(-3000, 3000, size=(n_sets, 3))
    return template, np.array(masks), q, t, rng.normal(scale=1e3, size=(n_sets, n_markers, 3))


def _ratio(points: np.ndarray) -> float:
    sv = np.linalg.svd(points - points.mean(0), compute_uv=False)
    return float(sv[1] / sv[0])


@settings(max_examples=60, deadline=None)
@given(_fit_case())
def test_rigid_fit_batch_recovers_random_transforms_under_occlusion(case: tuple) -> None:
    template, mask, q, t, junk = case
    observed = quat_rotate(q[:, None], template[None]) + t[:, None]
    observed = np.where(mask[..., None], observed, junk)  # hidden markers hold garbage
    qf, tf, res, ok = rigid_fit_batch(template, observed, mask)
    assert ok.all()
    assert ndq(qf, q).max() < 1e-9
    assert np.abs(tf - t).max() < 1e-6
    assert np.nanmax(res) < 1e-6 and np.isnan(res[~mask]).all()
    for i in range(len(q)):  # the batched fit is the single fit of tptraj.geometry
        q1, t1, _ = rigid_fit(template[mask[i]], observed[i][mask[i]])
        assert np.abs(t1 - tf[i]).max() < 1e-6 and ndq(q1, qf[i]) < 1e-9


def test_degenerate_marker_sets_are_errors_for_that_frame() -> None:
    template = np.array([[0.0, 0, 0], [50, 0, 0], [100, 0.5, 0], [0, 60, 0], [0, 0, 40]])
    obs = np.tile(template, (4, 1, 1))
    mask = np.array([[1, 1, 1, 1, 1], [1, 1, 1, 0, 0], [1, 1, 0, 0, 0], [1, 0, 0, 1, 1]], bool)
    fits = fit_frames(template, obs, mask, np.arange(4), CFG)
    assert fits.ok.tolist() == [True, False, False, True]
    assert fits.reason.tolist() == ["", "degenerate", "too_few_markers", ""]
    with pytest.raises(DegenerateMarkerSet, match="3 visible markers"):
        rigid_fit(template[:3], obs[0, :3])


def test_leave_one_out_drops_an_outlier_marker(rng: np.random.Generator) -> None:
    template = syn.CUP_MARKERS
    q = quat_normalise(rng.normal(size=(20, 4)))
    obs = quat_rotate(q[:, None], template[None]) + np.array([0, 0, 1000.0])
    obs += rng.normal(scale=0.5, size=obs.shape)
    obs[:10, 2] += [30.0, -20.0, 25.0]  # marker 2 is off in the first 10 frames
    fits = fit_frames(template, obs, np.ones((20, 5), bool), np.arange(20), CFG)
    assert fits.dropped_marker[:10].tolist() == [2] * 10
    assert (fits.dropped_marker[10:] == -1).all()
    assert fits.n_used[:10].tolist() == [4] * 10 and fits.rms.max() < 2.0
    assert np.degrees(quat_angle(fits.q, q)).max() < 2.0


# --- gripper and initial pose ---------------------------------------------------------------------


def test_fill_gaps_interpolates_position_and_slerps_rotation() -> None:
    n = 30
    t = np.arange(n, dtype=float)
    p = np.column_stack([t * 5.0, 0.2 * t**2, np.full(n, -1800.0)])  # a smooth curve
    q = quat_about_axis(np.array([0.0, 1.0, 0.0]), np.linspace(0, 2.5, n))  # constant rate
    valid = np.ones(n, bool)
    valid[[0, 1]] = False  # leading gap: held at the first valid pose
    valid[10:14] = False  # short gap
    valid[20:28] = False  # long gap (8 > 6)
    pf, qf, long = fill_gaps(np.where(valid[:, None], p, np.nan), q, valid, max_gap=6)
    # a cubic through a quadratic is exact; the chord is not
    assert np.abs(pf[2:] - p[2:]).max() < 1e-6 and pf[0] == pytest.approx(p[2])
    assert ndq(qf[2:], q[2:]).max() < 1e-9
    assert long == [{"start": 20, "length": 8}]
    pl, _, _ = fill_gaps(p, q, valid, max_gap=6, position="linear")
    assert np.abs(pl[10:14, 1] - p[10:14, 1]).max() > 1.0
    assert np.abs(pl[:, 0] - np.r_[p[2, 0], p[2, 0], p[2:, 0]]).max() < 1e-9
    with pytest.raises(ValueError, match="no valid row"):
        fill_gaps(p, q, np.zeros(n, bool), 6)


def test_tracker_rows_resampled_at_the_camera_frames_by_their_timestamps(
    rng: np.random.Generator,
) -> None:
    """formats.md: frame i is at i / 12.5 s; the lab's LabVIEW logs run at 8-20 Hz, so their
    rows are placed by timestamp, not by count."""
    rate = 12.5
    # a tracker logged at ~10.5 Hz with jitter, 2 s late on the Unix clock; constant velocity
    # and constant angular rate, so lerp and slerp are exact at any time
    time = 1.7e9 + np.cumsum(np.r_[0.0, rng.uniform(0.08, 0.11, 40)])
    rel = time - time[0]
    p = np.column_stack([100.0 * rel, -30.0 * rel, np.full(len(rel), -1800.0)])
    q = quat_about_axis(np.array([0.0, 0.0, 1.0]), 0.8 * rel)
    valid = np.ones(len(time), bool)
    valid[20] = False
    at, report = tracker_clock(time, rate, "auto", 0.5, "log.txt")
    assert at is not None and report["clock"] == "timestamps"
    assert report["file_rows"] == 41 and report["frames"] == int(rel[-1] * rate) + 1
    assert report["max_row_offset_s"] > 0.5 / rate
    pr, qr, ok = resample_poses(rel, np.where(valid[:, None], p, np.nan), q, valid, at)
    frame_t = np.arange(len(at)) / rate
    assert at == pytest.approx(frame_t, abs=1e-12)
    expect_p = np.column_stack([100.0 * frame_t, -30.0 * frame_t, np.full(len(at), -1800.0)])
    # a frame needs both rows around it: the invalid row 20 costs the frames between 19 and 21
    lost = (at > rel[19]) & (at < rel[21])
    assert lost.any() and not ok[lost].any() and ok[~lost].all()
    assert np.abs(pr[ok] - expect_p[ok]).max() < 1e-9 and np.isnan(pr[~ok]).all()
    expect_q = quat_about_axis(np.array([0.0, 0.0, 1.0]), 0.8 * frame_t)
    assert ndq(qr[ok], expect_q[ok]).max() < 1e-9
    # a time on a row needs that row only, even next to an invalid one
    p1, _, ok1 = resample_poses(rel, p, q, valid, rel[[19, 21]])
    assert ok1.all() and np.abs(p1 - p[[19, 21]]).max() < 1e-9


def test_tracker_clock_keeps_rows_logged_once_per_frame(rng: np.random.Generator) -> None:
    rate = 12.5
    # the simulator's tracker: one row per camera frame, ±2 ms of timestamp jitter
    time = 1.7e9 + np.arange(50) / rate + rng.uniform(-0.002, 0.002, 50)
    at, report = tracker_clock(time, rate, "auto", 0.5, "gripper.csv")
    assert at is None and report["clock"] == "rows" and report["frames"] == 50
    assert 0 < report["max_row_offset_s"] < 0.005
    forced, rep = tracker_clock(time, rate, "timestamps", 0.5, "gripper.csv")
    assert forced is not None and rep["clock"] == "timestamps"
    # no timestamps (an NDI export without the Time column): rows, unless told otherwise
    none = np.full(50, np.nan)
    at, report = tracker_clock(none, rate, "auto", 0.5, "gripper.csv")
    assert at is None and report["max_row_offset_s"] is None
    with pytest.raises(ValueError, match=r"gripper\.csv: params fit_poses\.tracker_clock"):
        tracker_clock(none, rate, "timestamps", 0.5, "gripper.csv")


def test_tip_pose_is_tool_pose_times_tool_to_tip(rng: np.random.Generator) -> None:
    p = rng.normal(size=(5, 3)) * 100
    q = quat_normalise(rng.normal(size=(5, 4)))
    tp, tq = tip_pose(p, q, syn.T_TOOL_TIP)
    ep, eq = matrix_to_pose(pose_to_matrix(p, q) @ syn.T_TOOL_TIP)
    assert np.abs(tp - ep).max() < 1e-9 and ndq(tq, eq).max() < 1e-9


def test_initial_pose_uses_frames_before_the_gripper_arrives() -> None:
    n = 40
    template = syn.CUP_MARKERS
    p_obj = np.array([0.0, 0.0, 900.0])
    obs = np.tile(template + p_obj, (n, 1, 1))
    obs[25:] += np.array([0.0, 100.0, 0.0])  # the object is carried away after frame 25
    obs[5] += np.array([0.0, 0.0, 60.0])  # one bad frame (all markers shifted)
    fits = fit_frames(template, obs, np.ones((n, 5), bool), np.arange(n), CFG)
    T = np.eye(4)
    world = fits.t  # identity camera -> world
    tip = np.where(np.arange(n)[:, None] < 20, world + np.array([0.0, 0.0, -400.0]), world)
    pose = initial_pose(fits, T, tip, 150.0, 3, 3.0)
    assert pose is not None
    assert pose.report["reach_frame"] == 20 and pose.report["frames_used"] == 19
    assert pose.report["rejections"]["pose_outlier"] == 1
    assert np.abs(pose.p - p_obj).max() < 1e-6


# --- end to end on exact synthetic files ----------------------------------------------------------


def test_session_end_to_end_is_exact_on_noise_free_files(tmp_path: Path) -> None:
    truths = syn.write_lab(tmp_path, 3, seed=3, gaps={1: ((5, 9),), 2: ((10, 25),)})
    session = read_session(tmp_path)
    tp = TriangulateParams()
    pairs = {
        d.demo_id: read_stereo_pair(tmp_path, d, session.calibration, tp) for d in session.demos
    }
    markers, tri_report = triangulate_demos(pairs, session.calibration, tp)
    assert tri_report["totals"]["ok"] == 3 * 40 * 5 == len(markers)
    tracks = {d.demo_id: read_demo_tracker(tmp_path, d, session.tool) for d in session.demos}
    scenes, traj, index, report = fit_demos(markers, tracks, session, FitPosesParams())
    for i, truth in enumerate(truths):
        row = scenes.iloc[i]
        assert np.abs(row[["x", "y", "z"]].to_numpy(float) - truth.obj_p).max() < 0.01
        assert (
            np.degrees(quat_angle(row[["qx", "qy", "qz", "qw"]].to_numpy(float), truth.obj_q))
            < 0.01
        )
        tr = traj[traj["demo_id"] == f"d{i:02d}"]
        err = np.linalg.norm(tr[["x", "y", "z"]].to_numpy() - truth.tip_p, axis=1)
        assert np.median(err) < 1e-3
    assert [f["demo_id"] for f in report["flagged"]] == ["d02"]
    assert report["demos"]["d01"]["gripper"]["gap_rows"] == 4
    assert set(index["split"]) == {"unassigned"} and set(index["source"]) == {"recording"}
    clock = report["demos"]["d00"]["gripper"]["clock"]
    assert clock["clock"] == "rows" and clock["frames"] == 40 == clock["file_rows"]
    assert report["demos"]["d00"]["gripper"]["camera_frames_beyond"] == 0

    # the same tracker logged at 25 Hz (one row between every two camera frames): rows taken as
    # frames would play the demo at twice its speed; by their timestamps they are exact again
    slow = tracks["d00"]
    mid_p = 0.5 * (slow.p[:-1] + slow.p[1:])
    mid_q = quat_slerp(slow.q[:-1], slow.q[1:], 0.5)
    n_fast = 2 * len(slow.p) - 1
    fast = replace(
        slow,
        frame=np.arange(n_fast),
        time=slow.time[0] + np.arange(n_fast) / 25.0,
        p=np.insert(slow.p, np.arange(1, len(slow.p)), mid_p, axis=0),
        q=np.insert(slow.q, np.arange(1, len(slow.q)), mid_q, axis=0),
        valid=np.ones(n_fast, bool),
        error=np.full(n_fast, np.nan),
    )
    _, traj2, _, report2 = fit_demos(markers, {**tracks, "d00": fast}, session, FitPosesParams())
    clock = report2["demos"]["d00"]["gripper"]["clock"]
    assert clock["clock"] == "timestamps" and clock["file_rows"] == 79 and clock["frames"] == 40
    tr = traj2[traj2["demo_id"] == "d00"]
    assert np.linalg.norm(tr[["x", "y", "z"]].to_numpy() - truths[0].tip_p, axis=1).max() < 1e-3
    rows_rule = FitPosesParams(tracker_clock="rows")
    _, traj3, _, _ = fit_demos(markers, {**tracks, "d00": fast}, session, rows_rule)
    tr = traj3[traj3["demo_id"] == "d00"]
    assert len(tr) == 79 and np.abs(tr[["x", "y", "z"]].to_numpy()[:40] - truths[0].tip_p).max() > 1
