"""Several DLC individuals of one object type as alternative candidates of a listed instance
(formats.md §1.4, multi-animal; tptraj.perception.session.individual_pools), on exact files."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from schemas.params.perception import TriangulateParams
from schemas.perception_reports import TriangulateReport
from tests import perception_synth as syn
from tptraj.perception.calibration import DemoEntry, read_demos_csv, read_templates
from tptraj.perception.dlc import DlcFormatError, DlcTable, pool_individuals
from tptraj.perception.session import (
    StereoPair,
    individual_pools,
    read_session,
    read_stereo_pair,
    triangulate_demos,
)

N = 6
MARKERS_CAM = syn.CUP_MARKERS + np.array([20.0, -10.0, 950.0])  # (5, 3) left-camera mm
OFF = np.array([0.0, 40.0])  # px: across the (near-horizontal) epipolar lines
NAMES = list(syn.CUP)


def _write(raw: Path, individuals: str, views: dict[str, list[tuple[str, np.ndarray]]]) -> None:
    """Session, demos.csv (one demo 'd00') and per view the DLC file of the given
    (individual, pixels (5, 2) of the cup markers, NaN = not detected) blocks."""
    syn.write_session(raw)
    (raw / "demos.csv").write_text(f"demo_id,task,individuals,notes\nd00,pick,{individuals},\n")
    (raw / "d00").mkdir()
    for view, blocks in views.items():
        keys = [(ind, m) for ind, _ in blocks for m in NAMES]
        px = np.concatenate([b for _, b in blocks])
        xy = np.tile(px, (N, 1, 1))
        lik = np.where(np.isnan(xy[..., 0]), np.nan, 0.99)
        (raw / "d00" / f"{view}.csv").write_text(syn.dlc_csv(keys, xy, lik, decimals=10))


def _truth(view: str) -> np.ndarray:
    return syn.project(MARKERS_CAM, view)


def _swapped_views(first: str, second: str) -> dict[str, list[tuple[str, np.ndarray]]]:
    """Marker 'a': left has the wrong detection in `first`'s columns and the true one in
    `second`'s; right the other way round, so only a cross-individual pair is consistent."""
    views = {}
    for view, (bad, good) in {"left": (first, second), "right": (second, first)}.items():
        true = _truth(view)
        bad_px, good_px = true.copy(), np.full_like(true, np.nan)
        bad_px[0] += OFF if view == "left" else -OFF
        good_px[0] = true[0]
        blocks = {bad: bad_px, good: good_px}
        views[view] = [(first, blocks[first]), (second, blocks[second])]
    return views


def _triangulate(raw: Path) -> tuple[StereoPair, pd.DataFrame, dict[str, Any]]:
    session = read_session(raw)
    tp = TriangulateParams()
    pairs = {d.demo_id: read_stereo_pair(raw, d, session.calibration, tp) for d in session.demos}
    markers, report = triangulate_demos(pairs, session.calibration, tp)
    TriangulateReport.model_validate(report)
    return pairs["d00"], markers, report["demos"]["d00"]


@pytest.mark.parametrize(
    ("first", "second", "pooled"),
    [
        ("individual1", "individual2", ["individual1", "individual2"]),
        ("cup1", "cup2", ["cup1", "cup2"]),
        ("cup2", "cup1", ["cup1", "cup2"]),
    ],
)
def test_unlisted_individuals_are_candidates_of_the_one_instance(
    tmp_path: Path, first: str, second: str, pooled: list[str]
) -> None:
    _write(tmp_path, "cup1=cup", _swapped_views(first, second))
    pair, markers, rep = _triangulate(tmp_path)
    assert rep["pooled_individuals"] == {"cup1": pooled}
    assert {k[0] for k in pair.left.keys} == {"cup1"} and pair.left.n_candidates == 2
    assert set(markers["individual"]) == {"cup1"} and len(markers) == N * len(NAMES)
    assert rep["points"]["ok"] == N * len(NAMES) and rep["points"]["epipolar"] == 0
    got = markers.set_index(["frame", "bodypart"])
    for m, truth in zip(NAMES, MARKERS_CAM, strict=True):
        err = got.xs(m, level="bodypart")[["x", "y", "z"]].to_numpy() - truth
        assert np.abs(err).max() < 1e-6, m
    assert got.xs("a", level="bodypart")["epipolar_px"].max() < 1e-6


def test_without_pooling_the_wrong_detection_is_all_there_is(tmp_path: Path) -> None:
    # the same cup1 columns without the second individual: the wrong left 'a' with the true
    # right 'a' is rejected by the epipolar check, so pooling is what recovers 'a' above
    _write(tmp_path, "cup1=cup", {k: v[:1] for k, v in _swapped_views("cup1", "cup2").items()})
    _, markers, rep = _triangulate(tmp_path)
    assert rep["pooled_individuals"] == {}
    assert rep["points"]["epipolar"] == N and "a" not in set(markers["bodypart"])


def test_ambiguous_pooling_names_the_file_and_individuals(tmp_path: Path) -> None:
    blocks = [(f"individual{i}", _truth("left")) for i in (1, 2, 3)]
    _write(tmp_path, "cup1=cup;cup2=cup", {"left": blocks, "right": blocks})
    demo = read_demos_csv(tmp_path / "demos.csv")[0]
    session = read_session(tmp_path)
    path = str(tmp_path / "d00" / "left.csv")
    message = (
        re.escape(path)
        + r".*\['individual1', 'individual2', 'individual3'\].*type 'cup'.*2 instances"
        + r".*\['cup1', 'cup2'\]"
    )
    with pytest.raises(DlcFormatError, match=message):
        read_stereo_pair(tmp_path, demo, session.calibration, TriangulateParams())


def test_one_instance_per_individual_is_unchanged(tmp_path: Path) -> None:
    left, right = _truth("left"), _truth("right")
    views = {"left": [("cup1", left), ("cup2", left)], "right": [("cup1", right), ("cup2", right)]}
    _write(tmp_path, "cup1=cup;cup2=cup", views)
    # an individual whose bodyparts are not all cup markers is of no demo type: left unpooled
    for view in ("left", "right"):
        path = tmp_path / "d00" / f"{view}.csv"
        lines = path.read_text().splitlines()
        extra = ["S,S,S", "ind1,ind1,ind1", "head,head,head", "x,y,likelihood"]
        lines = [f"{line},{extra[i]}" for i, line in enumerate(lines[:4])] + [
            f"{line},700,500,0.9" for line in lines[4:]
        ]
        path.write_text("\n".join(lines) + "\n")
    pair, markers, rep = _triangulate(tmp_path)
    assert rep["pooled_individuals"] == {} and pair.left.n_candidates == 1
    assert pair.left.keys == [(i, m) for i in ("cup1", "cup2") for m in NAMES] + [("ind1", "head")]
    assert sum(rep["points_by_individual"]["ind1"].values()) == N
    for inst in ("cup1", "cup2"):
        pts = markers[markers["individual"] == inst].set_index("bodypart")
        assert len(pts) == N * len(NAMES)
        assert (
            np.abs(pts.loc[NAMES, ["x", "y", "z"]].to_numpy() - np.repeat(MARKERS_CAM, N, 0)).max()
            < 1e-6
        )


def test_individual_of_several_types_is_an_error(tmp_path: Path) -> None:
    syn.write_session(tmp_path)
    cup = read_templates(tmp_path / "session" / "templates.json")["cup"]
    templates = {"cup": cup, "bowl": dict(cup)}
    demo = _demo(tmp_path, "cup1=cup;bowl1=bowl")
    keys = [(i, m) for i in ("cup1", "bowl1", "individual1") for m in NAMES]
    with pytest.raises(
        DlcFormatError, match=r"f\.csv: individual 'individual1'.*\['bowl', 'cup'\]"
    ):
        individual_pools("f.csv", keys, demo, templates)
    # a type with one listed instance absent from the file takes its individuals' detections
    keys = [(i, m) for i in ("individual1", "individual2") for m in NAMES]
    assert individual_pools("f.csv", keys, _demo(tmp_path, "cup1=cup"), templates) == {
        "cup1": ["individual1", "individual2"]
    }


def test_a_listed_instance_with_an_unknown_bodypart_names_the_dlc_file(tmp_path: Path) -> None:
    syn.write_session(tmp_path)
    templates = read_templates(tmp_path / "session" / "templates.json")
    keys = [("cup1", m) for m in NAMES] + [("cup1", "handle")]
    with pytest.raises(
        DlcFormatError,
        match=r"d00-left\.csv: bodyparts header row: individual 'cup1' \(type 'cup' in "
        r"demos\.csv\) has bodypart 'handle', expected markers of its template",
    ):
        individual_pools("d00-left.csv", keys, _demo(tmp_path, "cup1=cup"), templates)


def _demo(tmp_path: Path, individuals: str) -> DemoEntry:
    path = tmp_path / "demos.csv"
    path.write_text(f"demo_id,task,individuals,notes\nd00,pick,{individuals},\n")
    return read_demos_csv(path)[0]


def test_pool_individuals_stacks_candidates_and_pads() -> None:
    # 'p' has 2 candidates (x2 columns) in 'u' and 'v'; 'q' only in 'v'; 'w' stays as it is
    keys = [("u", "p"), ("v", "p"), ("v", "q"), ("w", "p")]
    xy = np.arange(3 * 4 * 2 * 2, dtype=float).reshape(3, 4, 2, 2)
    lik = np.full((3, 4, 2), 0.9)
    table = DlcTable("f.csv", np.arange(3), keys, xy, lik)
    out = pool_individuals(table, {"inst": ["u", "v"]})
    assert out.keys == [("inst", "p"), ("inst", "q"), ("w", "p")] and out.n_candidates == 4
    assert np.array_equal(out.xy[:, 0], np.concatenate([xy[:, 0], xy[:, 1]], axis=1))
    assert np.array_equal(out.xy[:, 1, :2], xy[:, 2]) and np.isnan(out.xy[:, 1, 2:]).all()
    assert np.array_equal(out.xy[:, 2, :2], xy[:, 3]) and np.isnan(out.likelihood[:, 2, 2:]).all()
    assert pool_individuals(table, {}) is table
