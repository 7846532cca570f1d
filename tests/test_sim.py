"""The synthetic lab: real formats read back, checked against the simulator's ground truth."""

from __future__ import annotations

import csv
import filecmp
import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from schemas.contract import ArtifactRow
from schemas.demos import TrajectoryRow
from schemas.params.simulate import SimulateParams
from schemas.truth import TruthDemoRow, TruthMarkerRow, TruthObjectRow, TruthWarpRow
from tptraj.geometry import (
    axis_vector,
    invert_transform,
    pose_to_matrix,
    quat_from_scalar_first,
    quat_rotate,
)
from tptraj.io import read_table
from tptraj.opencv_json import parse_matrix_node
from tptraj.sim.lab import simulate_lab, write_lab
from tptraj.sim.scene import TABLE_HEIGHT

SIGMA_PX = 2.0


def _files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


def _tiny(seed: int, out: Path, up_axis: str = "y") -> tuple[Path, Path]:
    params = SimulateParams(seed=seed, demos_per_task=3, fault_fraction=0.34)
    lab = simulate_lab(params, np.random.default_rng(params.seed), up_axis=up_axis)
    write_lab(lab, out / "raw", out / "truth")
    return out / "raw", out / "truth"


@pytest.fixture(scope="module")
def default_lab():
    """The default-size lab (40 demos per task), in memory only."""
    params = SimulateParams()
    return simulate_lab(params, np.random.default_rng(params.seed))


def read_dlc(path: Path) -> pd.DataFrame:
    """A DLC CSV read the way formats.md §1.2 says (header sniffed, then 4 header rows)."""
    with open(path, encoding="utf-8") as handle:
        first = [next(handle).split(",", 1)[0] for _ in range(4)]
    assert first == ["scorer", "individuals", "bodyparts", "coords"], f"{path}: {first}"
    return pd.read_csv(path, header=[0, 1, 2, 3], index_col=0)


def read_ndi(path: Path) -> dict[str, np.ndarray]:
    """The pose columns of a one-tool NDI Track CSV, located by header name (formats.md §4a)."""
    with open(path, encoding="utf-8", newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    col = {
        name: header.index(name)
        for name in (
            "Frame",
            "Time [sec]",
            "State",
            "Q0",
            "Qx",
            "Qy",
            "Qz",
            "Tx",
            "Ty",
            "Tz",
            "Error",
        )
    }
    get = lambda name: np.array([float(r[col[name]]) for r in body])  # noqa: E731
    return {
        "tools": np.array([r[0] for r in body]),
        "label": np.array([r[1] for r in body]),
        "header_label": np.array(header[1]),
        "frame": np.array([int(r[col["Frame"]]) for r in body]),
        "time": get("Time [sec]"),
        "state": np.array([r[col["State"]] for r in body]),
        "q": quat_from_scalar_first(np.stack([get(k) for k in ("Q0", "Qx", "Qy", "Qz")], 1)),
        "t": np.stack([get(k) for k in ("Tx", "Ty", "Tz")], 1),
        "error": get("Error"),
    }


def load_truth(truth: Path) -> dict[str, pd.DataFrame]:
    models: dict[str, type[ArtifactRow]] = {
        "demos": TruthDemoRow,
        "objects": TruthObjectRow,
        "markers": TruthMarkerRow,
        "trajectories": TrajectoryRow,
        "warp": TruthWarpRow,
    }
    return {name: read_table(truth / f"{name}.parquet", m) for name, m in models.items()}


@pytest.fixture(scope="module")
def truth(small_lab) -> dict[str, pd.DataFrame]:
    return load_truth(small_lab.truth)


# --- determinism --------------------------------------------------------------------------


def test_same_seed_gives_identical_bytes_and_other_seed_differs(tmp_path):
    raw_a, truth_a = _tiny(11, tmp_path / "a")
    raw_b, truth_b = _tiny(11, tmp_path / "b")
    raw_c, _ = _tiny(12, tmp_path / "c")
    for a, b in ((raw_a, raw_b), (truth_a, truth_b)):
        assert _files(a) == _files(b)
        mismatch = [f for f in _files(a) if not filecmp.cmp(a / f, b / f, shallow=False)]
        assert mismatch == []
    assert _files(raw_a) == _files(raw_c)
    differ = [f for f in _files(raw_a) if not filecmp.cmp(raw_a / f, raw_c / f, shallow=False)]
    # every per-demo recording and the calibration change with the seed (the rig's pose,
    # the templates, the tool and the demo list do not)
    per_demo = [f for f in _files(raw_a) if f.parent != Path(".") and f.parent.name != "session"]
    assert set(differ) == set(per_demo) | {Path("session/calibration.json")}


# --- DLC files ----------------------------------------------------------------------------


def test_dlc_csv_follows_deeplabcut_conventions(small_lab):
    raw = small_lab.raw
    demos = pd.read_csv(raw / "demos.csv")
    assert list(demos.columns) == ["demo_id", "task", "individuals", "notes"]
    templates = json.loads((raw / "session" / "templates.json").read_text())["templates"]
    calib = json.loads((raw / "session" / "calibration.json").read_text())
    w, h = calib["image_width"], calib["image_height"]
    for row in demos.itertuples():
        individuals = dict(p.split("=") for p in str(row.individuals).split(";"))
        truth_frames = None
        for side in ("left", "right"):
            df = read_dlc(raw / row.demo_id / f"{side}.csv")
            assert list(df.columns.names) == ["scorer", "individuals", "bodyparts", "coords"]
            assert pd.api.types.is_integer_dtype(df.index.dtype)
            assert np.array_equal(df.index.to_numpy(), np.arange(len(df)))
            assert set(df.columns.get_level_values("scorer")) == {
                "DLC_resnet50_tptrajsimJan29shuffle1_100000"
            }
            coords = df.columns.get_level_values("coords").to_numpy().reshape(-1, 3)
            assert (coords == ["x", "y", "likelihood"]).all()
            pairs = list(
                dict.fromkeys(
                    zip(
                        df.columns.get_level_values("individuals"),
                        df.columns.get_level_values("bodyparts"),
                        strict=True,
                    )
                )
            )
            expected = [(ind, bp) for ind, kind in individuals.items() for bp in templates[kind]]
            assert pairs == expected
            lik = df.xs("likelihood", axis=1, level="coords").to_numpy()
            assert np.all((lik >= 0) & (lik <= 1))
            x = df.xs("x", axis=1, level="coords").to_numpy()
            y = df.xs("y", axis=1, level="coords").to_numpy()
            ok = ~np.isnan(x)
            assert np.all((x[ok] >= -5) & (x[ok] <= w + 5) & (y[ok] >= -5) & (y[ok] <= h + 5))
            truth_frames = truth_frames or len(df)
            assert len(df) == truth_frames  # left and right agree


def _camera(raw: Path):
    calib = json.loads((raw / "session" / "calibration.json").read_text())
    node = lambda k: parse_matrix_node(calib[k], k, "calibration.json")  # noqa: E731
    c2w = json.loads((raw / "session" / "camera_to_world.json").read_text())
    T_world_cam = parse_matrix_node(c2w["T_world_cam"], "T_world_cam", "camera_to_world.json")
    return node("K1"), node("D1"), node("K2"), node("D2"), node("R"), node("T"), T_world_cam


def test_projecting_true_markers_reproduces_dlc_within_injected_noise(small_lab, truth):
    """Visible entries: residual = the AR(1) noise (σ 2 px per axis, ρ 0.6): per-axis std
    within 2 ± 0.2 px, |mean| < 0.15 px, lag-1 autocorrelation 0.6 ± 0.08, every residual
    < 6σ = 12 px. Outliers are 10-50 px off, placeholders 0,0,0, nan_l1 empty with 1.0."""
    K1, D1, K2, D2, R, T, T_world_cam = _camera(small_lab.raw)
    markers = truth["markers"]
    res: dict[str, list[np.ndarray]] = {"visible": [], "outlier": []}
    lag: list[np.ndarray] = []
    missing = total = 0
    for demo_id, mk in markers.groupby("demo_id", sort=True):
        world = mk[["xw", "yw", "zw"]].to_numpy()
        # through camera_to_world.json, not the truth's camera-frame columns
        cam = (invert_transform(T_world_cam) @ np.c_[world, np.ones(len(world))].T).T[:, :3]
        assert np.allclose(cam, mk[["x", "y", "z"]].to_numpy(), atol=1e-6)
        for side, K, D, rvec, tvec in (
            ("left", K1, D1, np.zeros(3), np.zeros(3)),
            ("right", K2, D2, cv2.Rodrigues(R)[0], T.ravel()),
        ):
            uv, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), rvec, tvec, K, D)
            uv = uv.reshape(-1, 2)
            df = read_dlc(small_lab.raw / demo_id / f"{side}.csv")
            idx = pd.MultiIndex.from_arrays([mk["individual"], mk["bodypart"]])
            x, y, lk = (
                pd.DataFrame(df.xs(c, axis=1, level="coords")).droplevel("scorer", axis=1)
                for c in ("x", "y", "likelihood")
            )
            frames = mk["frame"].to_numpy()
            cols = x.columns.get_indexer(idx)
            xy = np.c_[x.to_numpy()[frames, cols], y.to_numpy()[frames, cols]]
            lik = lk.to_numpy()[frames, cols]
            state = mk[f"state_{side}"].to_numpy()
            r = xy - uv
            vis = state == "visible"
            res["visible"].append(r[vis])
            res["outlier"].append(np.linalg.norm(r[state == "outlier"], axis=1))
            assert np.all(xy[state == "placeholder"] == 0) and np.all(
                lik[state == "placeholder"] == 0
            )
            assert np.all(np.isnan(xy[state == "nan_l1"])) and np.all(lik[state == "nan_l1"] == 1)
            assert np.all(np.isnan(xy[np.isin(state, ["missing", "outside"])]))
            swap_lik = lik[np.isin(state, ["outlier", "swap"])]
            assert np.all((swap_lik >= 0.6) & (swap_lik <= 0.95))
            # lag-1 pairs of consecutive visible frames of one marker
            n_m = len(cols) // (frames.max() + 1)
            rr = r.reshape(-1, n_m, 2)
            vv = vis.reshape(-1, n_m)
            both = vv[1:] & vv[:-1]
            lag.append(np.c_[rr[1:][both], rr[:-1][both]])
            missing += int(np.isnan(xy[:, 0]).sum() + (state == "placeholder").sum())
            total += len(state)
    vis_r = np.concatenate(res["visible"])
    assert len(vis_r) > 10_000
    std = vis_r.std(axis=0)
    assert np.all(np.abs(std - SIGMA_PX) < 0.2), std
    assert np.all(np.abs(vis_r.mean(axis=0)) < 0.15), vis_r.mean(axis=0)
    assert np.abs(vis_r).max() < 6 * SIGMA_PX
    pairs = np.concatenate(lag)
    rho = [np.corrcoef(pairs[:, a], pairs[:, a + 2])[0, 1] for a in (0, 1)]
    assert np.all(np.abs(np.array(rho) - 0.6) < 0.08), rho
    out = np.concatenate(res["outlier"])
    assert len(out) > 20 and out.min() >= 10 - 1e-3 and out.max() <= 50 + 1e-3
    assert 0.05 <= missing / total <= 0.20, missing / total


# --- NDI ----------------------------------------------------------------------------------


def test_ndi_rows_match_true_trajectory_within_1mm(small_lab, truth):
    tool = json.loads((small_lab.raw / "session" / "gripper_tool.json").read_text())
    T_tool_tip = parse_matrix_node(tool["T_tool_tip"], "T_tool_tip", "gripper_tool.json")
    traj = truth["trajectories"]
    demos = truth["demos"].set_index("demo_id")
    errors, n_missing, n_rows = [], 0, 0
    for demo_id, tr in traj.groupby("demo_id"):
        ndi = read_ndi(small_lab.raw / demo_id / "gripper.csv")
        assert len(ndi["frame"]) == len(tr) == demos.loc[demo_id, "n_frames"]  # row k = frame k
        assert set(ndi["tools"]) == {"1"} and set(ndi["label"]) == {str(ndi["header_label"])}
        assert set(np.diff(ndi["frame"])) <= {4, 5}
        assert np.all(np.diff(ndi["time"]) > 0) and ndi["time"][0] > 1.7e9
        missing = ndi["state"] == "Missing"
        assert set(ndi["state"]) <= {"OK", "Missing"}
        assert np.all(ndi["t"][missing] == -3.697314e28) and np.all(ndi["error"][missing] == 0)
        ok = ~missing
        assert np.allclose(np.linalg.norm(ndi["q"][ok], axis=1), 1, atol=1e-5)
        tip = pose_to_matrix(ndi["t"][ok], ndi["q"][ok]) @ T_tool_tip
        true_p = tr[["x", "y", "z"]].to_numpy()[ok]
        err = np.linalg.norm(tip[:, :3, 3] - true_p, axis=1)
        first, last = demos.loc[demo_id, ["glitch_first", "glitch_last"]]
        frames = np.flatnonzero(ok)
        glitched = (frames >= first) & (frames <= last)
        if first >= 0:
            assert np.allclose(err[glitched], demos.loc[demo_id, "fault_offset_mm"], rtol=0.01)
        errors.append(err[~glitched])
        # the orientation too: tip z axes agree within 0.5°
        z_rec = tip[~glitched, :3, 2]
        z_true = quat_rotate(
            tr[["qx", "qy", "qz", "qw"]].to_numpy()[ok][~glitched], np.array([0.0, 0.0, 1.0])
        )
        cos = np.clip(np.sum(z_rec * z_true, axis=1), -1, 1)
        assert np.degrees(np.arccos(cos)).max() < 0.5
        n_missing += int(missing.sum())
        n_rows += len(missing)
    err = np.concatenate(errors)
    assert err.max() < 1.0, err.max()
    assert 0.15 < np.sqrt(np.mean(err**2)) < 0.45  # ~0.25 mm RMS (formats.md §7)
    assert 0.002 < n_missing / n_rows < 0.15


# --- motions, timing, faults --------------------------------------------------------------


def test_durations_vary_by_the_intended_ratio(small_lab, truth, default_lab):
    for demos in (truth["demos"], default_lab.truth["demos"]):
        for task, frames in demos.groupby("task")["n_frames"]:
            ratio = frames.max() / frames.min()
            assert 1.4 <= ratio <= 1.6 * 1.02, (task, ratio)
            assert frames.max() <= 2 * frames.median() and frames.min() >= frames.median() / 2
    frames = default_lab.truth["demos"].groupby("task")["n_frames"].median()
    assert frames.between(110, 250).all(), frames


def _three_sigma_filter(points: np.ndarray, per_axis: bool, n_sigma: float = 3.0) -> np.ndarray:
    """The iterated 3σ filter of thesis §3.3.1 (per axis, or on the distance to the mean
    against the RMS distance): True = kept."""
    keep = np.ones(len(points), dtype=bool)
    while True:
        mu = points[keep].mean(0)
        if per_axis:
            sd = np.maximum(points[keep].std(0), 1.0)
            new = np.all(np.abs(points - mu) <= n_sigma * sd, axis=1)
        else:
            dist = np.linalg.norm(points - mu, axis=1)
            new = dist <= n_sigma * np.sqrt(np.mean(dist[keep] ** 2))
        if np.array_equal(new, keep):
            return keep
        keep = new


def test_fault_fraction_and_faults_are_caught_by_a_3_sigma_filter(default_lab):
    demos = default_lab.truth["demos"]
    n_task = demos.groupby("task").size()
    faulty = demos.groupby("task")["faulty"].sum()
    assert (faulty == (0.1 * n_task).round()).all()
    assert set(demos.loc[demos["faulty"], "fault_kind"]) == {"glitch", "wrong_start"}
    assert (demos.loc[~demos["faulty"], "fault_kind"] == "none").all()
    by_id = {d.demo_id: d for d in default_lab.demos}
    caught = {True: 0, False: 0}
    for _, rows in demos.groupby("task"):
        starts, ends = [], []
        for demo_id in rows["demo_id"]:
            ndi = by_id[demo_id].ndi
            tip = pose_to_matrix(ndi.pos[ndi.ok], ndi.quat[ndi.ok]) @ _tool_tip()
            starts.append(tip[0, :3, 3])
            ends.append(tip[-1, :3, 3])
        starts_a, ends_a = np.array(starts), np.array(ends)
        bad = rows["faulty"].to_numpy()
        for pts in (starts_a, ends_a):
            sd = pts[~bad].std(0).max()
            med = np.median(pts[~bad], axis=0)
            far = np.linalg.norm(pts - med, axis=1) / sd
            assert np.all(far[~bad] < 3.5)
        # every faulty demo's start or end lies ≥ 5 clean per-axis σ from the clean median
        dist = np.maximum(
            *(
                np.abs(p - np.median(p[~bad], 0)).max(1) / p[~bad].std(0).max()
                for p in (starts_a, ends_a)
            )
        )
        assert np.all(dist[bad] >= 5), dist[bad]
        for per_axis in (True, False):
            keep = _three_sigma_filter(starts_a, per_axis) & _three_sigma_filter(ends_a, per_axis)
            caught[per_axis] += int((~keep & bad).sum())
            assert int((~keep & ~bad).sum()) <= 1
    assert min(caught.values()) >= 0.9 * demos["faulty"].sum()


def _tool_tip() -> np.ndarray:
    from tptraj.sim.tracker import tool_to_tip

    return tool_to_tip()


def test_orientation_varies_pour_tilts_and_quaternions_are_continuous(truth, small_lab):
    traj = truth["trajectories"]
    demos = truth["demos"].set_index("demo_id")
    up = axis_vector(small_lab.up_axis)
    for demo_id, tr in traj.groupby("demo_id"):
        q = tr[["qx", "qy", "qz", "qw"]].to_numpy()
        assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0.99), demo_id  # sign-continuous, smooth
        if demos.loc[demo_id, "task"] == "pour":
            # side grasp: the tip's x axis is vertical while carrying, tilted 75-95° to pour
            x_axis = quat_rotate(q, np.array([1.0, 0.0, 0.0]))
            tilt = np.degrees(np.arccos(np.clip(x_axis @ up, -1, 1)))
            assert 72 <= tilt.max() <= 98, (demo_id, tilt.max())
            assert tilt[-1] < 5
        z_axis = quat_rotate(q, np.array([0.0, 0.0, 1.0]))
        spread = np.degrees(np.arccos(np.clip(z_axis @ z_axis.T, -1, 1))).max()
        assert spread > 20, (demo_id, spread)  # orientation changes meaningfully


def test_objects_rest_until_moved_and_end_where_the_task_puts_them(truth, small_lab):
    markers = truth["markers"]
    objects = truth["objects"].set_index(["demo_id", "individual"])
    up = axis_vector(small_lab.up_axis)
    for (demo_id, ind), mk in markers.groupby(["demo_id", "individual"]):
        first = int(objects.loc[(demo_id, ind), "first_moving_frame"])
        pts = mk.sort_values(["frame", "bodypart"])[["xw", "yw", "zw"]].to_numpy()
        n_m = mk["bodypart"].nunique()
        pts = pts.reshape(-1, n_m, 3)
        assert np.all(pts[:first] == pts[0]), (demo_id, ind)
        centroid = pts.mean(axis=1)
        assert np.allclose(
            centroid[0], objects.loc[(demo_id, ind), ["x", "y", "z"]].to_numpy(), atol=1e-6
        )
        moved = np.linalg.norm(centroid[-1] - centroid[0])
        if ind in ("teabag1", "pitcher1", "puck1"):
            assert first < len(pts) and moved > 100, (demo_id, ind, moved)
        else:
            assert first == len(pts) and moved == 0
        if ind in ("teabag1", "pitcher1"):
            cup = objects.loc[(demo_id, "cup1"), ["x", "y", "z"]].to_numpy(dtype=float)
            d = centroid[-1] - cup
            horiz = np.linalg.norm(d - (d @ up) * up)
            if ind == "teabag1":
                assert horiz < 30, (demo_id, horiz)  # dropped into the cup
            else:
                assert 160 < horiz < 240, (demo_id, horiz)  # set down beside it
                # upright again: its height above the table is back to the initial one
                assert abs((centroid[-1] - centroid[0]) @ up) < 1e-6
        if ind == "puck1":
            net = objects.loc[(demo_id, "net1"), ["x", "y", "z"]].to_numpy(dtype=float)
            assert np.linalg.norm(centroid[-1] - net) > 40  # stopped short of the net


def test_warp_is_the_canonical_phase(truth, default_lab):
    warp = truth["warp"]
    for _, w in warp.groupby("demo_id"):
        phase = w["phase"].to_numpy()
        assert phase[0] == 0 and phase[-1] > 0.97
        assert np.all(np.diff(phase) > 0)
    # the same canonical phase marks the same via-point in every demo of a task
    for task in ("pick_place", "pour", "shoot"):
        ids = truth["demos"].query("task == @task")["demo_id"]
        starts = []
        for demo_id in ids:
            w = warp[warp["demo_id"] == demo_id]
            first_of_seg = w.groupby("segment")["phase"].min().to_numpy()
            starts.append(first_of_seg)
        starts_a = np.array(starts)
        assert np.ptp(starts_a, axis=0).max() < 0.02, task
    modes = default_lab.truth["demos"].query("task == 'shoot'")["mode"].value_counts()
    assert set(modes.index) == {"left", "centre", "right"} and modes.min() >= 5


def test_scene_geometry_matches_the_thesis_lab(small_lab, truth, tmp_path):
    *_, T_world_cam = _camera(small_lab.raw)
    up = axis_vector("y")
    assert 800 <= T_world_cam[:3, 3] @ up - TABLE_HEIGHT <= 1000
    assert T_world_cam[:3, 2] @ up < -0.95  # looking down
    obj = truth["objects"]
    assert obj["x"].between(-2000, -1400).all() and obj["z"].between(-2050, -1250).all()
    assert obj["y"].between(-400, -250).all()
    yaw = np.degrees(2 * np.arctan2(obj["qy"], obj["qw"]))  # rotation about y only
    assert np.allclose(obj[["qx", "qz"]].to_numpy(), 0, atol=1e-9) and np.ptp(yaw) > 90
    # another up axis moves the table, the camera and every object with it
    raw_z, truth_z = _tiny(5, tmp_path, up_axis="z")
    c2w = json.loads((raw_z / "session" / "camera_to_world.json").read_text())
    T = parse_matrix_node(c2w["T_world_cam"], "T_world_cam", "camera_to_world.json")
    assert T[:3, 2] @ axis_vector("z") < -0.95
    obj_z = read_table(truth_z / "objects.parquet", TruthObjectRow)
    assert obj_z["z"].between(-400, -250).all()


def test_stage_writes_raw_truth_and_reports(tmp_path, monkeypatch):
    """`python -m stages.simulate` on a tiny params.yaml: outputs at the `paths` locations, a
    rerun replaces them byte-identically, the recordings at `paths.raw` are left alone, and
    the report counts the demos and faults."""
    import yaml

    from stages.simulate import main

    params = {
        "paths": {
            "raw": "recordings",
            "sim_raw": "out/raw",
            "truth": "out/truth",
            "reports": "out/reports",
        },
        "scene": {"up_axis": "y"},
        "simulate": {"seed": 3, "demos_per_task": 4, "fault_fraction": 0.25},
    }
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    (tmp_path / "recordings").mkdir()
    (tmp_path / "recordings/demos.csv").write_text("demo_id,task,individuals,notes\n")
    monkeypatch.chdir(tmp_path)
    main()
    assert _files(tmp_path / "recordings") == [Path("demos.csv")]
    assert (tmp_path / "recordings/demos.csv").read_text() == "demo_id,task,individuals,notes\n"
    first = {f: (tmp_path / "out/raw" / f).read_bytes() for f in _files(tmp_path / "out/raw")}
    (tmp_path / "out/raw/stale_demo").mkdir()
    (tmp_path / "out/raw/stale_demo/left.csv").write_text("scorer\n")
    main()
    assert {
        f: (tmp_path / "out/raw" / f).read_bytes() for f in _files(tmp_path / "out/raw")
    } == first
    report = json.loads((tmp_path / "out/reports/simulate.json").read_text())
    # one faulty demo per task (round(0.25 * 4)); its kind is drawn
    assert report["n_demos"] == 12 and report["faulty"].pop("none") == 9
    assert sum(report["faulty"].values()) == 3 and set(report["faulty"]) <= {
        "glitch",
        "wrong_start",
    }
    assert (tmp_path / "out/reports/simulate.png").stat().st_size > 10_000
    assert len(_files(tmp_path / "out/truth")) == 5
