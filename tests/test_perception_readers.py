"""Readers of the raw lab files: the real third-party files parse, every reject rule of
formats.md §1.6 (DLC), §3 (calibration) and §4 (NDI) raises naming file/row/column/expected,
and the documented quirks become missing."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from schemas.params.perception import FitPosesParams
from tests import perception_synth as syn
from tptraj.perception.calibration import (
    CalibrationError,
    read_calibration,
    read_camera_to_world,
    read_demos_csv,
    read_gripper_tool,
    read_templates,
)
from tptraj.perception.dlc import (
    DlcFormatError,
    DlcTable,
    check_image_extent,
    check_stereo_pair,
    find_dlc_file,
    match_dlc_name,
    read_dlc_csv,
)
from tptraj.perception.ndi import (
    NdiFormatError,
    read_labview_txt,
    read_ndi_capi_csv,
    read_ndi_track_csv,
    read_tracker,
)
from tptraj.perception.session import on_camera_frames
from tptraj.sim import writers
from tptraj.sim.tracker import NdiRecording

# ../shared beside the project root (as the checkout and CI lay it out)
REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "realfiles"
REAL_FILES = sorted(REAL.glob("*.csv")) if REAL.exists() else []
needs_real = pytest.mark.skipif(
    not REAL_FILES, reason=f"real third-party files not present (expected them in {REAL})"
)


# --- real files -----------------------------------------------------------------------------


@needs_real
@pytest.mark.parametrize("path", REAL_FILES, ids=lambda p: p.name[:30])
def test_real_dlc_files_parse_every_data_row(path: Path) -> None:
    lines = path.read_text().splitlines()
    n_head = 4  # all three real files are multi-animal
    table = read_dlc_csv(path, pcutoff=0.1)
    # no header row swallowed as data and no data row swallowed as header
    assert len(table.frames) == len(lines) - n_head
    assert table.frames[0] == int(lines[n_head].split(",")[0]) == 0
    assert np.array_equal(table.frames, np.arange(len(table.frames)))
    ind, part = lines[1].split(",")[1], lines[2].split(",")[1]
    assert table.keys[0] == (ind, part)
    assert len(table.keys) == (len(lines[3].split(",")) - 1) // 3
    # a point survives only with both coordinates and a likelihood ≥ cutoff
    has = np.isfinite(table.xy[..., 0])
    assert np.array_equal(has, np.isfinite(table.xy[..., 1]))
    assert (table.likelihood[has] >= 0.1).all()


@needs_real
def test_real_dlc_quirks_become_missing() -> None:
    left = next(p for p in REAL_FILES if "-left" in p.name)
    table = read_dlc_csv(left, pcutoff=0.1)
    head = table.keys.index(("ind1", "head"))
    tail = table.keys.index(("ind1", "tail"))
    # frame 0: ",,,0.997" (x, y empty with likelihood ≈ 1) -> missing
    assert np.isnan(table.xy[0, head, 0]).all()
    # frame 1: tail ",387.55,0.998" (only one coordinate) -> missing, never half a point
    assert np.isnan(table.xy[1, tail, 0]).all()
    # frame 2: head "955.85,336.55," (no likelihood) -> missing
    assert np.isnan(table.xy[2, head, 0]).all()
    assert table.normalised["nan_likelihood"] >= 1
    assert table.normalised["nan_xy_likelihood_ge_cutoff"] >= 1
    # a clean entry keeps its float32-looking likelihood
    cup = table.keys.index(("single", "cup_h"))
    assert table.xy[0, cup, 0] == pytest.approx([826.782, 606.467])


@needs_real
def test_real_dlc_names_match_the_importer_regex() -> None:
    stems = {match_dlc_name(p.name) for p in REAL_FILES}
    assert ("1642519365-left", "DLC_dlcrnetms5_make_tea_01052022Jan5shuffle1_40000") in stems
    assert ("m3v1mp4short", "DLC_effnet_b0_multi_mouseApr12shuffle1_5") in stems
    assert match_dlc_name("markers_trajectory_left_2d.csv") is None
    assert match_dlc_name("d1-leftDLC_Resnet50_taskJan1shuffle1_snapshot_best-200.csv") == (
        "d1-left",
        "DLC_Resnet50_taskJan1shuffle1_snapshot_best-200",
    )


def test_a_file_without_a_dlc_name_is_found_with_a_warning(tmp_path: Path) -> None:
    """formats.md §1.1: the lab's combined files match no DLC name, so a warning, not an error."""
    for view in ("left", "right"):
        (tmp_path / f"markers_trajectory_{view}_2d.csv").write_text(_dlc_text())
    (tmp_path / "markers_trajectory_3d.csv").write_text("")
    with pytest.warns(UserWarning, match=r"markers_trajectory_left_2d\.csv: not a DeepLabCut"):
        assert find_dlc_file(tmp_path, "left").name == "markers_trajectory_left_2d.csv"
    # a DLC-named file of the view wins over a loose name, without a warning
    named = tmp_path / "d1-rightDLC_resnet50_taskJan1shuffle1_1000.csv"
    named.write_text(_dlc_text())
    assert find_dlc_file(tmp_path, "right") == named
    (tmp_path / "markers_trajectory_left_2d.csv").rename(tmp_path / "upper.csv")
    with pytest.raises(FileNotFoundError, match="exactly one DLC CSV"):
        find_dlc_file(tmp_path, "left")


def test_a_scorers_raw_and_filtered_outputs_pick_one(tmp_path: Path) -> None:
    stem = "d1-leftDLC_resnet50_taskJan1shuffle1_1000"
    raw, filtered = tmp_path / f"{stem}.csv", tmp_path / f"{stem}_filtered.csv"
    raw.write_text(_dlc_text())
    filtered.write_text(_dlc_text())
    assert find_dlc_file(tmp_path, "left") == filtered
    assert find_dlc_file(tmp_path, "left", prefer="unfiltered") == raw
    # two scorers are still ambiguous
    other = tmp_path / "d1-leftDLC_resnet101_taskJan1shuffle1_5000.csv"
    other.write_text(_dlc_text())
    with pytest.raises(FileNotFoundError, match=r"exactly one DLC CSV.*found \["):
        find_dlc_file(tmp_path, "left")


def test_hdf5_only_output_asks_for_the_csv(tmp_path: Path) -> None:
    (tmp_path / "d1-leftDLC_resnet50_taskJan1shuffle1_1000_filtered.h5").write_bytes(b"")
    with pytest.raises(
        FileNotFoundError,
        match=r"left view has DeepLabCut HDF5 output only.*"
        r"analyze_videos_converth5_to_csv",
    ):
        find_dlc_file(tmp_path, "left")
    with pytest.raises(FileNotFoundError, match=r"exactly one DLC CSV"):
        find_dlc_file(tmp_path, "right")


@needs_real
def test_real_stereo_pair_and_dlc_named_files(tmp_path: Path) -> None:
    for p in REAL_FILES:
        if p.name.startswith("1642519365"):
            (tmp_path / p.name).write_bytes(p.read_bytes())
    left = read_dlc_csv(find_dlc_file(tmp_path, "left"), 0.1)
    right = read_dlc_csv(find_dlc_file(tmp_path, "right"), 0.1)
    a, b, dropped = check_stereo_pair(left, right)
    assert dropped == 0 and a.keys == b.keys and len(a.frames) == 43


@needs_real
def test_real_labview_log_parses() -> None:
    path = next(REAL.glob("*.txt"))
    t1 = read_labview_txt(path, "8700449")
    assert len(t1.frame) == 48 and t1.frame[0] == 1513 and t1.valid.all()
    # scalar-first (0.409237, 0.359014, -0.033327, 0.838167) -> scalar-last
    assert t1.q[0] == pytest.approx(
        np.array([0.359014, -0.033327, 0.838167, 0.409237])
        / np.linalg.norm([0.409237, 0.359014, -0.033327, 0.838167])
    )
    assert t1.p[0] == pytest.approx([-211.905243, -89.277832, -1921.155518])
    t2 = read_labview_txt(path, "8700339")
    # tool 2 is zero-filled (unseen) at the start: gaps, never a pose at the origin
    assert not t2.valid[0] and t2.valid[-1] and 0 < t2.valid.sum() < len(t2.valid)
    assert np.isnan(t2.p[~t2.valid]).all()
    # its rows come every 77-119 ms (not the camera's 80): 48 rows span 4.44 s, so they cover
    # 56 camera frames, and row 47 would be 0.68 s late taken as frame 47
    track, clock = on_camera_frames(t1, FitPosesParams())
    assert clock["clock"] == "timestamps" and clock["frames"] == 56 == len(track.valid)
    assert clock["max_row_offset_s"] == pytest.approx(0.684, abs=1e-3)
    assert track.valid.all() and track.p[0] == pytest.approx(t1.p[0])


# --- DLC CSV reject rules (formats.md §1.6) --------------------------------------------------

KEYS = [("cup1", "a"), ("cup1", "b")]


def _dlc_text(n: int = 4) -> str:
    xy = np.tile(np.array([[100.0, 200.0], [300.0, 400.0]]), (n, 1, 1))
    return syn.dlc_csv(KEYS, xy, np.full((n, 2), 0.9))


def _edit_line(text: str, row: int, fn: Callable[[list[str]], list[str]]) -> str:
    lines = text.splitlines()
    lines[row - 1] = ",".join(fn(lines[row - 1].split(",")))
    return "\n".join(lines) + "\n"


def _set(row: int, col: int, value: str) -> Callable[[str], str]:
    def edit(text: str) -> str:
        def put(cells: list[str]) -> list[str]:
            cells[col - 1] = value
            return cells

        return _edit_line(text, row, put)

    return edit


DLC_REJECTS = [
    ("header_not_recognised", _set(1, 1, "network"), r"row 1 column 1: header rows not recognised"),
    (
        "coords_not_triplet",
        _set(4, 4, "z2"),
        r"row 4 column 2: coords not an exact repeat of the triplet: expected x,y,likelihood",
    ),
    (
        "columns_not_multiple_of_3",
        lambda t: "\n".join(",".join(row.split(",")[:-1]) for row in t.splitlines()) + "\n",
        r"row 4: column count 5 after the index is not a multiple of 3",
    ),
    (
        "duplicate_bodypart",
        lambda t: _set(3, 5, "a")(_set(3, 6, "a")(_set(3, 7, "a")(t))),
        r"row 3 column 5: duplicate \(individual, bodypart\) \('cup1', 'a'\)",
    ),
    ("index_not_integer", _set(6, 1, "1.5"), r"row 6 column 1: index not integer"),
    # an integer-valued float is not an integer index either, on the fast (all-numeric) path
    ("index_float", _set(6, 1, "1.0"), r"row 6 column 1: index not integer"),
    # ... and a text cell elsewhere is blamed, not the clean index
    (
        "text_cell_blamed",
        _set(6, 3, "n/a"),
        r"row 6 column 3: expected a number, an empty cell or NaN",
    ),
    (
        "index_not_increasing",
        _set(7, 1, "1"),
        r"row 7 column 1: index not strictly increasing \(frame 1 after 1\)",
    ),
    ("likelihood_outside", _set(5, 7, "1.2"), r"row 5 column 7: likelihood outside \[0, 1\]"),
    (
        "coordinates_outside",
        _set(6, 5, "2500.0"),
        r"row 6 column 5: coordinates \(2500.0, 400.0\) outside the image",
    ),
    (
        "y_outside",
        _set(6, 6, "2000.0"),
        r"row 6 column 6: coordinates \(300.0, 2000.0\) outside the image",
    ),
    (
        "3d_file",
        lambda t: t.replace("likelihood", "z"),
        r"row 4 column 2: a 3D file \(x,y,z\) where a 2D file",
    ),
    (
        "non_numeric_cell",
        _set(5, 3, "abc"),
        r"row 5 column 3: expected a number, an empty cell or NaN, got 'abc'",
    ),
    (
        "short_row",
        lambda t: _edit_line(t, 7, lambda cells: cells[:-1]),
        r"row 7: 6 columns, expected 7",
    ),
    (
        "first_data_row_missing",
        lambda t: "\n".join(t.splitlines()[:4]) + "\nfoo,1,2,3,4,5,6\n",
        r"row 5 column 1: expected the first data row",
    ),
]


@pytest.mark.parametrize(("name", "edit", "message"), DLC_REJECTS, ids=[r[0] for r in DLC_REJECTS])
def test_dlc_reject_rules(
    tmp_path: Path, name: str, edit: Callable[[str], str], message: str
) -> None:
    path = tmp_path / f"{name}.csv"
    path.write_text(edit(_dlc_text()))
    with pytest.raises(DlcFormatError, match=re.escape(str(path)) + ".*" + message):
        read_dlc_csv(path, pcutoff=0.6, image_size=(1920, 1080))


def test_dlc_single_animal_header_and_candidates(tmp_path: Path) -> None:
    text = (
        "scorer,S,S,S,S,S,S\nbodyparts,m1,m1,m1,m1,m1,m1\n"
        "coords,x,y,likelihood,x2,y2,likelihood2\n0,10,20,0.9,30,40,0.8\n1,,,0.1,50,60,0.7\n"
    )
    path = tmp_path / "single.csv"
    path.write_text(text)
    t = read_dlc_csv(path, 0.6)
    assert t.keys == [("single", "m1")] and t.n_candidates == 2 and len(t.frames) == 2
    assert t.xy[0, 0, 1] == pytest.approx([30, 40])
    assert np.isnan(t.xy[1, 0, 0]).all() and t.xy[1, 0, 1] == pytest.approx([50, 60])


def test_dlc_combined_lab_header_without_scorer(tmp_path: Path) -> None:
    text = (
        "individuals,cup1,cup1,cup1\nbodyparts,a,a,a\ncoords,x,y,likelihood\n"
        "0,10,20,0.9\n1,11,21,0.95\n"
    )
    path = tmp_path / "markers_trajectory_left_2d.csv"
    path.write_text(text)
    t = read_dlc_csv(path, 0.6)
    # 3 header rows: frame 0 is data, not a header level
    assert t.keys == [("cup1", "a")] and t.frames.tolist() == [0, 1]
    assert t.xy[0, 0, 0] == pytest.approx([10, 20])


def test_dlc_quirks_normalise_to_missing(tmp_path: Path) -> None:
    rows = [
        "0,,,1.0,300,400,0.9",  # NaN with likelihood 1
        "1,0.0,0.0,0.0,300,400,0.9",  # the 0,0,0 placeholder
        "2,100,200,0.3,300,400,0.9",  # below the cut-off
        "3,100,200,,300,400,0.9",  # no likelihood
        "4,100,,0.9,300,400,0.9",  # one coordinate only
        "5,NaN,NaN,1.0,300,400,0.9",  # NaN as MATLAB writes it (numpy: nan; C: -nan)
        "6,nan,-nan,0.0,300,400,0.9",
    ]
    path = tmp_path / "quirks.csv"
    path.write_text("\n".join(_dlc_text().splitlines()[:4] + rows) + "\n")
    t = read_dlc_csv(path, pcutoff=0.6, image_size=(1920, 1080))
    assert np.isnan(t.xy[:, 0]).all() and np.isnan(t.likelihood[:, 0]).all()
    assert np.isfinite(t.xy[:, 1]).all()
    assert t.normalised == {
        "nan_xy": 4,
        "nan_xy_likelihood_ge_cutoff": 3,
        "zero_triplet": 1,
        "nan_likelihood": 1,
        "below_cutoff": 1,
    }


def test_a_dlc_csv_with_nan_written_out_reads_as_with_empty_cells(tmp_path: Path) -> None:
    """A whole file re-saved with NaN as text reads as the file with empty cells, on the fast
    path ('NaN') and on the text path ('Nan', a spelling the fast path does not list). Every
    column then parses as float, where pandas returns a read-only array: the text path failed
    on writing the missing values in."""
    rows = ["0,,,1.0,300.5,400.5,0.9", "1,100.5,200.5,0.9,,,0.2", "2,,,,300.5,400.5,0.9"]
    head = _dlc_text().splitlines()[:4]
    empty = tmp_path / "empty.csv"
    empty.write_text("\n".join(head + rows) + "\n")
    expected = read_dlc_csv(empty, pcutoff=0.6)
    assert expected.normalised["nan_xy"] == 3
    for spelling in ("NaN", "Nan"):
        path = tmp_path / f"{spelling}.csv"
        spelled = [",".join(c or spelling for c in r.split(",")) for r in rows]
        path.write_text("\n".join(head + spelled) + "\n")
        assert f"{spelling},{spelling},1.0" in path.read_text()
        _same_reading(read_dlc_csv(path, pcutoff=0.6), expected)


def test_dlc_pair_rules(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    a.write_text(_dlc_text(6))
    b.write_text(_dlc_text(6).replace(",b", ",z"))
    c.write_text(_dlc_text(3))
    left, other, short = (read_dlc_csv(p, 0.6) for p in (a, b, c))
    with pytest.raises(DlcFormatError, match=r"different individual/bodypart sets.*'z'"):
        check_stereo_pair(left, other)
    with pytest.raises(
        DlcFormatError,
        match=r"left has 6 frames, right 3, 3 of them in one view only: expected a "
        r"difference ≤ 1",
    ):
        check_stereo_pair(left, short)
    _, _, dropped = check_stereo_pair(left, short, allow_truncate=True)
    assert dropped == 3
    # as many frames, numbered 2-7 against 0-5: the views are out of step
    offset = replace(left, frames=left.frames + 2)
    with pytest.raises(DlcFormatError, match=r"left has 6 frames, right 6, 4 of them in one"):
        check_stereo_pair(left, offset)


def test_dlc_coordinates_in_a_quarter_of_the_calibrated_image_are_refused() -> None:
    """formats.md §3: the image size must agree with the DLC coordinate range, in the other
    direction too: a video at half the calibration's resolution puts every detection in the
    image's top-left quarter."""
    rng = np.random.default_rng(3)
    full = rng.uniform([100.0, 80.0], [1800.0, 1000.0], size=(30, 2, 1, 2))  # (F, K, C, 2)

    def table(xy: np.ndarray, name: str) -> DlcTable:
        keys = [("cup1", "rim"), ("cup1", "handle")]
        return DlcTable(name, np.arange(len(xy)), keys, xy, np.ones(xy.shape[:3]), {})

    shifted = full - np.array([40.0, 0.0])  # the right view's disparity
    left, right = table(full, "l.csv"), table(shifted, "r.csv")
    check_image_extent(left, right, (1920, 1080))  # a full-size video passes
    half_l, half_r = table(full / 2, "l.csv"), table(shifted / 2, "r.csv")
    with pytest.raises(
        DlcFormatError,
        match=r"l.csv / r.csv: every detection lies within the top-left quarter of the "
        r"calibrated 1920×1080 image \(left 60 detections up to .*downscaled video",
    ):
        check_image_extent(half_l, half_r, (1920, 1080))
    # one view reaching past the middle, or too few detections to tell, pass
    wide = half_r.xy.copy()
    wide[0, 0, 0] = [1500.0, 500.0]
    check_image_extent(half_l, replace(half_r, xy=wide), (1920, 1080))
    few = half_l.xy.copy()
    few[5:] = np.nan
    check_image_extent(replace(half_l, xy=few), half_r, (1920, 1080))


# --- calibration and session files (formats.md §3) -------------------------------------------


def _calib(tmp_path: Path, edit: Callable[[dict], None]) -> Path:
    syn.write_session(tmp_path)
    path = tmp_path / "session" / "calibration.json"
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    return path


def _mat(key: str, values: list[float], rows: int, cols: int) -> Callable[[dict], None]:
    def edit(doc: dict) -> None:
        doc[key] = {
            "type_id": "opencv-matrix",
            "rows": rows,
            "cols": cols,
            "dt": "d",
            "data": values,
        }

    return edit


def _entry(key: str, index: int, value: float) -> Callable[[dict], None]:
    def edit(doc: dict) -> None:
        doc[key]["data"][index] = value

    return edit


def _rectified_undistorted(doc: dict) -> None:
    # zero distortion, but the stereo R still a rotation: not rectified parameters either
    doc.update(rectified=True)
    for key in ("D1", "D2"):
        _mat(key, [0.0] * 5, 1, 5)(doc)


ROT_BAD = [1.0, 0.01, 0, 0, 1, 0, 0, 0, 1]
REFLECT = [1.0, 0, 0, 0, 1, 0, 0, 0, -1]
CALIB_REJECTS = [
    (
        "K_shape",
        _mat("K1", [1400.0, 0, 960, 0, 1400, 540], 2, 3),
        r"node 'K1': expected shape 3x3, got 2x3",
    ),
    ("D_length", _mat("D1", [0.1, 0.0, 0.0], 1, 3), r"node 'D1': expected 1xn with n in"),
    ("R_shape", _mat("R", [1.0, 0, 0, 1], 2, 2), r"node 'R': expected shape 3x3"),
    ("T_shape", _mat("T", [-120.0, 0], 2, 1), r"node 'T': expected shape 3x1 or 1x3"),
    ("nan_value", _entry("K2", 0, float("nan")), r"node 'K2': data\[0\] is nan"),
    ("K_bottom_row", _entry("K1", 7, 0.5), r"node 'K1': bottom row expected \(0, 0, 1\)"),
    ("fx_not_positive", _entry("K2", 0, -1.0), r"node 'K2': expected fx > 0 and fy > 0"),
    (
        "cx_outside",
        _entry("K1", 2, 2500.0),
        r"node 'K1': principal point \(2500.0, 540.0\) outside",
    ),
    ("R_not_orthonormal", _mat("R", ROT_BAD, 3, 3), r"node 'R': expected orthonormal"),
    ("R_reflection", _mat("R", REFLECT, 3, 3), r"node 'R': expected det \+1"),
    (
        "T_in_metres",
        _mat("T", [-0.12, 0.0, 0.0], 3, 1),
        r"node 'T': baseline ‖T‖ = 0.12 mm outside 50-500 mm \(a file in metres\?\)",
    ),
    (
        "rectified_with_distortion",
        lambda d: d.update(rectified=True),
        r"field 'rectified' is true but D1/D2 are not zero",
    ),
    (
        "rectified_with_rotation",
        _rectified_undistorted,
        r"field 'rectified' is true but D1/D2 are not zero or R is not the identity",
    ),
    (
        "rectified_one_with_distortion",  # OpenCV's FileStorage writes true as 1
        lambda d: d.update(rectified=1),
        r"field 'rectified' is true but D1/D2 are not zero",
    ),
    ("rectified_two", lambda d: d.update(rectified=2), r"field 'rectified': expected true/false"),
    (
        "rectified_text",
        lambda d: d.update(rectified="false"),
        r"field 'rectified': expected true/false \(or 1/0, as OpenCV's FileStorage writes a "
        r"bool\), got 'false'",
    ),
    ("missing_field", lambda d: d.pop("image_width"), r"field 'image_width' missing"),
    ("missing_node", lambda d: d.pop("D2"), r"node 'D2': missing"),
    ("units", lambda d: d.update(units="m"), r"field 'units': expected 'mm'"),
]


@pytest.mark.parametrize(
    ("name", "edit", "message"), CALIB_REJECTS, ids=[r[0] for r in CALIB_REJECTS]
)
def test_calibration_reject_rules(
    tmp_path: Path, name: str, edit: Callable[[dict], None], message: str
) -> None:
    path = _calib(tmp_path, edit)
    with pytest.raises(CalibrationError, match=re.escape(str(path)) + ".*" + message):
        read_calibration(path)


def test_session_files_written_by_opencv_filestorage(tmp_path: Path) -> None:
    """formats.md §3 asks for OpenCV FileStorage JSON: files that OpenCV itself writes read as
    ours do. FileStorage has no boolean, so `rectified` comes out as 0 (refused before)."""
    syn.write_session(tmp_path / "ours")
    ours = tmp_path / "ours" / "session"
    cv = tmp_path / "cv"
    cv.mkdir()
    flags = cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_JSON
    fs = cv2.FileStorage(str(cv / "calibration.json"), flags)
    fs.write("format_version", 1)
    fs.write("units", "mm")
    fs.write("image_width", syn.W)
    fs.write("image_height", syn.H)
    for key, matrix in [("K1", syn.K), ("D1", syn.D[None]), ("K2", syn.K), ("D2", syn.D[None])]:
        fs.write(key, matrix)
    fs.write("R", syn.R_STEREO)
    fs.write("T", syn.T_STEREO.reshape(3, 1))
    fs.write("rectified", False)
    fs.write("source", "tests.perception_synth")
    fs.release()
    assert '"rectified": 0' in (cv / "calibration.json").read_text()
    calib = read_calibration(cv / "calibration.json")
    assert calib.rectified is False
    _same_reading(calib, read_calibration(ours / "calibration.json"))
    fs = cv2.FileStorage(str(cv / "camera_to_world.json"), flags)
    fs.write("T_world_cam", syn.T_WORLD_CAM)
    fs.write("units", "mm")
    fs.release()
    assert np.array_equal(
        read_camera_to_world(cv / "camera_to_world.json"),
        read_camera_to_world(ours / "camera_to_world.json"),
    )
    fs = cv2.FileStorage(str(cv / "gripper_tool.json"), flags)
    fs.write("units", "mm")
    fs.write("tool", "gripper")
    fs.write("T_tool_tip", syn.T_TOOL_TIP)
    fs.release()
    tool, tip = read_gripper_tool(cv / "gripper_tool.json")
    assert tool == "gripper"
    assert np.array_equal(tip, read_gripper_tool(ours / "gripper_tool.json")[1])


def test_calibration_reads_and_warns(tmp_path: Path) -> None:
    calib = read_calibration(_calib(tmp_path, lambda d: None))
    assert calib.T == pytest.approx(syn.T_STEREO) and calib.D1.shape == (5,)
    with pytest.warns(UserWarning, match="rms_px = 2.5 > 1 px"):
        read_calibration(_calib(tmp_path, lambda d: d.update(rms_px=2.5)))
    with pytest.warns(UserWarning, match=r"fx/fy = 1.0357"):
        read_calibration(_calib(tmp_path, _entry("K1", 0, 1450.0)))


def test_image_size_disagreeing_with_dlc_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "big.csv"
    path.write_text(_set(5, 2, "1923.0")(_dlc_text()))
    read_dlc_csv(path, 0.6, image_size=(1920, 1080))  # within the 5 px margin
    path.write_text(_set(5, 2, "2400.0")(_dlc_text()))
    message = r"row 5 column 2: coordinates \(2400.0, 200.0\) outside the image .*1280"
    with pytest.raises(DlcFormatError, match=message):
        read_dlc_csv(path, 0.6, image_size=(1280, 720))


def _json(tmp_path: Path, name: str, doc: object) -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_session_file_rejects(tmp_path: Path) -> None:
    syn.write_session(tmp_path)
    s = tmp_path / "session"
    T = read_camera_to_world(s / "camera_to_world.json")
    assert T == pytest.approx(syn.T_WORLD_CAM)
    doc = json.loads((s / "camera_to_world.json").read_text())
    alt = _json(tmp_path, "ndi.json", {"T_ndi_cam": doc["T_world_cam"], "units": "mm"})
    assert read_camera_to_world(alt) == pytest.approx(T)
    doc["T_world_cam"]["data"][0] = 2.0
    with pytest.raises(CalibrationError, match=r"bad.json: node 'T_world_cam': expected ortho"):
        read_camera_to_world(_json(tmp_path, "bad.json", doc))
    doc["T_world_cam"]["data"][0] = T[0, 0]
    doc["T_world_cam"]["data"][12] = 1.0
    with pytest.raises(CalibrationError, match=r"node 'T_world_cam': bottom row expected"):
        read_camera_to_world(_json(tmp_path, "bad.json", doc))
    with pytest.raises(CalibrationError, match=r"tool.json: field 'tool': expected the tracker"):
        read_gripper_tool(_json(tmp_path, "tool.json", {"units": "mm", "T_tool_tip": None}))
    with pytest.raises(CalibrationError, match=r"g.json: node 'T_tool_tip': missing"):
        read_gripper_tool(_json(tmp_path, "g.json", {"units": "mm", "tool": "gripper"}))


@pytest.mark.parametrize(
    ("markers", "message"),
    [
        ({"a": [0, 0, 0], "b": [1, 0, 0]}, r"templates.cup: expected ≥ 3 markers, got 2"),
        (
            {"a": [0, 0, 0], "b": [10, 0, 0], "c": [20, 0.01, 0]},
            r"templates.cup: markers are collinear",
        ),
        (
            {"a": [0, 0, 0], "b": [10, 0, 0], "c": [0, "x", 0]},
            r"templates.cup.c: expected \[x, y, z\]",
        ),
        ({"a": [0, 0, 0], "b": [10, 0, 0], "c": [0, 10]}, r"templates.cup.c: expected \[x, y, z\]"),
    ],
)
def test_template_rejects(tmp_path: Path, markers: dict, message: str) -> None:
    path = _json(tmp_path, "templates.json", {"units": "mm", "templates": {"cup": markers}})
    with pytest.raises(CalibrationError, match=re.escape(str(path)) + ".*" + message):
        read_templates(path)


def test_demos_csv(tmp_path: Path) -> None:
    path = tmp_path / "demos.csv"
    path.write_text("demo_id,task,individuals,notes\nd1,pour,cup1=cup;pitcher1=pitcher,hi\n")
    (d,) = read_demos_csv(path)
    assert d.individuals == {"cup1": "cup", "pitcher1": "pitcher"} and d.task == "pour"
    path.write_text("demo_id,task,individuals,notes\nd1,pour,cup1,\n")
    with pytest.raises(CalibrationError, match=r"row 2 column 3: expected unique 'instance=type'"):
        read_demos_csv(path)
    path.write_text("demo,task,individuals,notes\n")
    with pytest.raises(CalibrationError, match=r"row 1: expected header"):
        read_demos_csv(path)
    path.write_text("demo_id,task,individuals,notes\nd1,pour,a=cup,\nd1,pour,a=cup,\n")
    with pytest.raises(CalibrationError, match=r"row 3 column 1: expected a unique"):
        read_demos_csv(path)


# --- NDI Track CSV (formats.md §4a) ------------------------------------------------------------


def _ndi_text(n: int = 6, valid: np.ndarray | None = None) -> str:
    q = np.tile([0.0, 0.0, 0.6, 0.8], (n, 1))
    p = np.column_stack([np.arange(n) * 10.0, np.zeros(n), np.full(n, -1800.0)])
    return syn.ndi_csv(p, q, np.ones(n, bool) if valid is None else valid)


def test_ndi_columns_are_found_by_their_header_name(tmp_path: Path) -> None:
    """formats.md §4a: locate columns by header name, not by position."""
    text = _ndi_text()
    path = tmp_path / "plain.csv"
    path.write_text(text)
    plain = read_ndi_track_csv(path, "gripper")

    def swap(cells: list[str]) -> list[str]:  # Q0 <-> Tx and Qx <-> Tz, header and data
        for a, b in ((NDI_COL["Q0"], NDI_COL["Tx"]), (NDI_COL["Qx"], NDI_COL["Tx"] + 2)):
            cells[a - 1], cells[b - 1] = cells[b - 1], cells[a - 1]
        return cells

    swapped = text
    for row in range(1, len(text.splitlines()) + 1):
        swapped = _edit_line(swapped, row, swap)
    path.write_text(swapped)
    moved = read_ndi_track_csv(path, "gripper")
    assert np.array_equal(moved.p, plain.p) and np.array_equal(moved.q, plain.q)
    # empty cells past the header (a CSV writer's trailing commas) are no values
    head, *rows = text.splitlines()
    path.write_text("\n".join([head, *(row + ",," for row in rows)]) + "\n")
    assert np.array_equal(read_ndi_track_csv(path, "gripper").p, plain.p, equal_nan=True)


NDI_COL = {"Tools": 1, "Frame": 3, "Time": 4, "State": 6, "Q0": 7, "Qx": 8, "Tx": 11, "Error": 14}
NDI_REJECTS = [
    (
        "missing_column",
        lambda t: t.replace(",Error,", ",Err,", 1),
        r"row 1: required column 'Error' missing in tool block 1",
    ),
    (
        "unknown_state",
        _set(3, NDI_COL["State"], "Lost"),
        r"row 3 column State: unknown state 'Lost'",
    ),
    (
        "tool_count",
        _set(4, NDI_COL["Tools"], "2"),
        r"row 4 column Tools: tool count 2 disagrees with the header's 1 tool blocks",
    ),
    (
        "quat_not_unit",
        _set(2, NDI_COL["Q0"], "0.9"),
        r"row 2 column Q0: quaternion norm 1.0816.*expected 1 ± 0.001",
    ),
    (
        "zero_quat",
        lambda t: _set(5, 7, "0")(_set(5, 8, "0")(_set(5, 9, "0")(_set(5, 10, "0")(t)))),
        r"row 5 column Q0: a zero quaternion in an OK row",
    ),
    (
        "frame_duplicated",
        _set(4, NDI_COL["Frame"], "105"),
        r"row 4 column Frame: frame numbers duplicated \(105 after 105",
    ),
    (
        "frame_backwards",
        _set(4, NDI_COL["Frame"], "90"),
        r"row 4 column Frame: frame numbers non-monotonic \(90 after 105",
    ),
    (
        "time_backwards",
        _set(5, NDI_COL["Time"], "1600000000.0"),
        r"row 5 column Time \[sec\]: timestamp goes backwards",
    ),
    ("not_a_number", _set(3, NDI_COL["Qx"], "abc"), r"row 3 column Qx: expected a number"),
    (
        "values_past_the_header",
        lambda t: _edit_line(t, 3, lambda cells: [*cells, "", "5.0"]),
        r"row 3: \d+ columns, expected the header's \d+",
    ),
    ("no_tools_header", _set(1, 1, "Tool"), r"row 1 column 1: expected 'Tools'"),
]


@pytest.mark.parametrize(("name", "edit", "message"), NDI_REJECTS, ids=[r[0] for r in NDI_REJECTS])
def test_ndi_reject_rules(
    tmp_path: Path, name: str, edit: Callable[[str], str], message: str
) -> None:
    path = tmp_path / f"{name}.csv"
    path.write_text(edit(_ndi_text()))
    with pytest.raises(NdiFormatError, match=re.escape(str(path)) + ".*" + message):
        read_ndi_track_csv(path, "gripper")


def test_ndi_sentinel_and_states_are_gaps(tmp_path: Path) -> None:
    valid = np.array([True, False, True, True, True, True])
    text = _set(5, NDI_COL["Tx"], "-3.697314E+28")(_ndi_text(6, valid))
    text = _set(6, NDI_COL["State"], "Partially Out of Volume")(text)
    text = _set(7, NDI_COL["Error"], "1.5")(text)
    path = tmp_path / "g.csv"
    path.write_text(text)
    t = read_ndi_track_csv(path, "gripper")
    # row 1 Missing (sentinel), row 3 OK but a sentinel value, row 4 partially out of volume
    assert t.valid.tolist() == [True, False, True, False, False, True]
    assert np.isnan(t.p[~t.valid]).all() and np.isfinite(t.p[t.valid]).all()
    assert t.q[0] == pytest.approx([0.0, 0.0, 0.6, 0.8])  # written as Q0..Qz = 0.8, 0, 0, 0.6
    assert t.n_high_error == 1
    with pytest.raises(NdiFormatError, match=r"row 2: expected exactly one tool block .*'other'"):
        read_ndi_track_csv(path, "other")


# --- NDI CAPI sample CSV (formats.md §4b) -------------------------------------------------------


def _recording(n: int = 8) -> NdiRecording:
    """A tool recording with rows 2 and 5 missing, row 3 a 1.5 mm marker fit, one marker off."""
    rng = np.random.default_rng(7)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ok = np.ones(n, bool)
    ok[[2, 5]] = False
    error = np.full(n, 0.2)
    error[3] = 1.5
    off = np.zeros((n, 4), bool)
    off[4, 1] = True
    return NdiRecording(
        frame=100 + 5 * np.arange(n),
        time=1.7e9 + np.arange(n) / 12.5,
        ok=ok,
        pos=rng.uniform(-500, 500, size=(n, 3)) + np.array([0.0, 0.0, -1800.0]),
        quat=q,
        error=error,
        markers=rng.uniform(-500, 500, size=(n, 4, 3)),
        marker_off_angle=off,
    )


def test_capi_csv_reads_as_the_track_csv_of_the_same_recording(tmp_path: Path) -> None:
    rec = _recording()
    track, capi = tmp_path / "track.csv", tmp_path / "gripper.csv"
    track.write_text(writers.ndi_track_csv(rec))
    capi.write_text(writers.ndi_capi_csv(rec))
    a, b = read_ndi_track_csv(track, "gripper"), read_tracker(capi, "gripper")
    assert b.tool == "gripper s/n:3A5F1200"
    assert b.valid.tolist() == rec.ok.tolist() == a.valid.tolist()
    assert np.array_equal(b.frame, rec.frame)
    for name in ("p", "q", "error"):
        assert np.array_equal(getattr(b, name), getattr(a, name), equal_nan=True), name
    assert np.allclose(b.p[rec.ok], rec.pos[rec.ok], atol=5e-4)
    assert np.allclose(np.abs(np.sum(b.q * rec.quat, axis=1))[rec.ok], 1.0, atol=1e-5)
    assert b.n_high_error == a.n_high_error == 1
    assert np.isnan(b.time).all()  # the sample writes no timestamps


# two tools; the first row lists 3 markers of the first tool and the second 2, so the second
# tool's fields sit at other columns than the header's (which follows the first row)
CAPI_TWO_TOOLS = (
    "#Tools,ToolInfo,Frame#,PortHandle,Face#,timespec_s,timespec_ns,TransformStatus,Q0,Qx,Qy,Qz,"
    "Tx,Ty,Tz,Error,#Markers,Marker0.Status,Tx,Ty,Tz,Marker1.Status,Tx,Ty,Tz,Marker2.Status,Tx,Ty,"
    "Tz,ToolInfo,Frame#,PortHandle,Face#,timespec_s,timespec_ns,TransformStatus,Q0,Qx,Qy,Qz,Tx,Ty,"
    "Tz,Error,#Markers\n"
    "2,8700449 s/n:A1,7,Port:1,1,100,0,Enabled,1,0,0,0,1,2,3,0.1,3,OK,1,1,1,OK,2,2,2,Missing,,,,"
    "8700339 s/n:B2,7,Port:2,1,100,0,Enabled,0.8,0,0.6,0,10,20,-1800,0.2,0\n"
    "2,8700449 s/n:A1,10,Port:1,1,100,50000000,Enabled,1,0,0,0,1,2,3,0.1,2,OK,1,1,1,OK,2,2,2,"
    "8700339 s/n:B2,10,Port:2,0,100,50000000,Missing,,,,,,,,,0\n"
    "2,8700449 s/n:A1,13,Port:1,1,100,100000000,Enabled,1,0,0,0,1,2,3,0.1,0,"
    "8700339 s/n:B2,13,Port:2,2,100,100000000,PartiallyOutOfVolume,0.8,0,0.6,0,11,21,-1801,0.3,1,"
    "OK,5,5,5\n"
    "2,8700449 s/n:A1,16,Port:1,1,100,150000000,Enabled,1,0,0,0,1,2,3,0.1,0,"
    "8700339 s/n:B2,16,Port:2,2,100,150000000,Enabled,0,0,0,1,12,22,-1802,1.2,0\n"
)


def test_capi_csv_walks_each_row_by_its_own_marker_counts(tmp_path: Path) -> None:
    path = tmp_path / "two.csv"
    path.write_text(CAPI_TWO_TOOLS)
    t = read_ndi_capi_csv(path, "8700339")
    assert t.tool == "8700339 s/n:B2" and t.frame.tolist() == [7, 10, 13, 16]
    # only Enabled transforms are poses (a partially out-of-volume one is a gap, as in §4a)
    assert t.valid.tolist() == [True, False, False, True]
    assert t.p[0].tolist() == [10, 20, -1800] and t.p[3].tolist() == [12, 22, -1802]
    assert t.q[0] == pytest.approx([0.0, 0.6, 0.0, 0.8]) and t.q[3].tolist() == [0, 0, 1, 0]
    assert np.allclose(t.time - t.time[0], [0, 0.05, 0.10, 0.15]) and t.n_high_error == 1
    assert read_ndi_capi_csv(path, "8700449").valid.all()
    for ambiguous in ("8700", None):  # in both labels; no choice with two tools
        with pytest.raises(NdiFormatError, match=r"row 2: expected exactly one tool whose"):
            read_ndi_capi_csv(path, ambiguous)


def test_capi_csv_of_the_older_sample_reads_a_missing_transform_without_its_face(
    tmp_path: Path,
) -> None:
    """Older CAPI samples write a missing transform as `frame,Port:h,Missing,,,,,,,,`: no Face#,
    one field fewer than the header's."""
    text = writers.ndi_capi_csv(_recording())
    older = "\n".join(
        line.replace(",Port:1,1,Missing,", ",Port:1,Missing,") for line in text.splitlines()
    )
    assert older.count(",Port:1,Missing,") == 2  # rows 2 and 5 of the recording
    path, new = tmp_path / "older.csv", tmp_path / "new.csv"
    path.write_text(older + "\n")
    new.write_text(text)
    a, b = read_ndi_capi_csv(path, "gripper"), read_ndi_capi_csv(new, "gripper")
    assert a.valid.tolist() == b.valid.tolist() and not a.valid[[2, 5]].any()
    assert np.array_equal(a.p, b.p, equal_nan=True) and np.array_equal(a.frame, b.frame)


CAPI_REJECTS = [
    ("no_capi_header", _set(1, 1, "Tools"), r"row 1 column 1: expected '#Tools'"),
    (
        "missing_column",
        lambda t: t.replace(",TransformStatus,", ",Status,", 1),
        r"row 1: required column 'TransformStatus' missing in tool block 1",
    ),
    (
        "unknown_status",
        _set(3, 6, "Lost"),
        r"row 3 column TransformStatus: unknown status 'Lost'",
    ),
    (
        "tool_count",
        _set(4, 1, "2"),
        r"row 4 column #Tools: tool count 2 disagrees with the header's 1 tool blocks",
    ),
    (
        "marker_count_not_an_integer",
        _set(2, 15, "four"),
        r"row 2 column 15: expected tool 1's #Markers \(an integer\) after its 13 fields",
    ),
    (
        "row_shorter_than_its_markers",
        lambda t: _edit_line(t, 2, lambda cells: cells[:-2]),
        r"row 2: 29 columns, expected 31 from its tool count and marker counts",
    ),
    (
        "values_past_its_markers",
        lambda t: _edit_line(t, 2, lambda cells: [*cells, "9"]),
        r"row 2: 32 columns, expected 31",
    ),
    ("frame_duplicated", _set(3, 3, "100"), r"row 3 column Frame#: frame numbers duplicated"),
    ("frame_not_an_integer", _set(3, 3, "1e2"), r"row 3 column Frame#: expected an integer"),
    (
        "quat_not_unit",
        _set(2, 7, "0.5"),
        r"row 2 column Q0: quaternion norm .*expected 1 ± 0.001",
    ),
    ("not_a_number", _set(2, 11, "x"), r"row 2 column Tx: expected a number, got 'x'"),
]


@pytest.mark.parametrize(
    ("name", "edit", "message"), CAPI_REJECTS, ids=[r[0] for r in CAPI_REJECTS]
)
def test_capi_reject_rules(
    tmp_path: Path, name: str, edit: Callable[[str], str], message: str
) -> None:
    path = tmp_path / f"{name}.csv"
    path.write_text(edit(writers.ndi_capi_csv(_recording())))
    with pytest.raises(NdiFormatError, match=re.escape(str(path)) + ".*" + message):
        read_ndi_capi_csv(path, "gripper")


# --- LabVIEW .txt (formats.md §4c) ---------------------------------------------------------------

LABVIEW_HEAD = (
    "Tool 1 :C:\\NDI\\8700449.rom\r\nTool 2 :C:\\NDI\\8700339.rom\r\n"
    "YCB Object No.:1\r\nFrame No: TimeStamp--Tool 1, 2: Tx,Ty, Tz, Q0, Qx, Qy, Qz\r\n"
    "Measurement Completed for 1/2/2022 at 3:04 PM.\r\n\r\n"
)
SEEN = "1.0, 2.0, -1800.0, 0.8, 0.0, 0.6, 0.0"
ZERO = "0.000000, 0.000000, 0.000000,  0.000000, 0.000000, 0.000000, 0.000000"


def _lv_line(frame: int, second: int, t1: str, t2: str) -> str:
    return f"Frame {frame}, 2022-01-02-15-04-{second:02d}.000100, Tool  1, {t1}, Tool 2, {t2}\r\n"


def test_labview_both_out_of_volume_and_zero_filled(tmp_path: Path) -> None:
    body = (
        "Frame 10, 2022-01-02-15-04-01.000000, Both Rigid bodies out of volume?\r\n"
        + _lv_line(13, 2, SEEN, ZERO)
        + _lv_line(16, 3, ZERO, SEEN)
    )
    path = tmp_path / "d1-2022-01-02-15-04-05.txt"
    path.write_text(LABVIEW_HEAD + body, newline="")
    t1 = read_labview_txt(path, "8700449")
    assert t1.valid.tolist() == [False, True, False]
    assert t1.p[1] == pytest.approx([1.0, 2.0, -1800.0])
    assert t1.q[1] == pytest.approx([0.0, 0.6, 0.0, 0.8])
    t2 = read_labview_txt(path, "2")
    assert t2.valid.tolist() == [False, False, True]


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (
            _lv_line(13, 2, SEEN, ZERO) + _lv_line(13, 3, SEEN, ZERO),
            r"row 8 column 1: frame numbers duplicated",
        ),
        (
            _lv_line(13, 5, SEEN, ZERO) + _lv_line(16, 3, SEEN, ZERO),
            r"row 8 column 2: timestamp goes backwards",
        ),
        (
            _lv_line(13, 2, "1.0, 2.0, 3.0, 0.5, 0.0, 0.0, 0.0", ZERO),
            r"row 7 column 7: quaternion norm 0.500000",
        ),
        ("Frame 13, 2022-01-02-15-04-02.0, Tool  1, 1.0, 2.0\r\n", r"row 7: expected 18 fields"),
        (
            "Frame 13, yesterday, Both Rigid bodies out of volume?\r\n",
            r"row 7 column 2: expected a timestamp",
        ),
    ],
)
def test_labview_rejects(tmp_path: Path, body: str, message: str) -> None:
    path = tmp_path / "d1.txt"
    path.write_text(LABVIEW_HEAD + body, newline="")
    with pytest.raises(NdiFormatError, match=re.escape(str(path)) + ".*" + message):
        read_labview_txt(path, "8700449")


@pytest.mark.parametrize(
    ("head", "message"),
    [
        # both lines saying `Tool 1` would hand tool 1's columns to a request for 8700339
        (LABVIEW_HEAD.replace("Tool 2 :", "Tool 1 :"), r"row 2: expected 'Tool 2 :<rom file>'"),
        (LABVIEW_HEAD.replace("Measurement Completed", "Done"), r"rows 1-6: expected the 6-line"),
        (LABVIEW_HEAD.replace("8700449", "8700339"), r"rows 1-2: expected exactly one tool"),
    ],
)
def test_labview_header_rejects(tmp_path: Path, head: str, message: str) -> None:
    path = tmp_path / "d1.txt"
    path.write_text(head + _lv_line(13, 2, SEEN, ZERO), newline="")
    with pytest.raises(NdiFormatError, match=re.escape(str(path)) + ".*" + message):
        read_labview_txt(path, "8700339")


# --- a UTF-8 byte-order mark (a file saved from Excel as 'CSV UTF-8', or from Notepad) -------


def _with_bom(path: Path, tmp_path: Path) -> Path:
    copy = tmp_path / f"bom_{path.name}"
    copy.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    return copy


def _same_reading(a: object, b: object) -> None:
    """Two readings of one file's content: every field but the path they were read from."""
    fields_a, fields_b = vars(a), vars(b)
    assert fields_a.keys() == fields_b.keys()
    for name, value in fields_a.items():
        if name == "path":
            continue
        if isinstance(value, np.ndarray):
            assert np.array_equal(value, fields_b[name], equal_nan=True), name
        else:
            assert value == fields_b[name], name


def test_a_byte_order_mark_is_skipped(tmp_path: Path) -> None:
    """Before, its first header cell read '\\ufeffscorer' / '\\ufeffdemo_id' and the file was
    refused with an error that printed the expected header (the mark is invisible)."""
    rec = _recording()
    track, capi = tmp_path / "track.csv", tmp_path / "gripper.csv"
    track.write_text(writers.ndi_track_csv(rec))
    capi.write_text(writers.ndi_capi_csv(rec))
    for path, read in [
        (track, lambda p: read_tracker(p, "gripper")),
        (capi, lambda p: read_tracker(p, "gripper")),
    ]:
        _same_reading(read(path), read(_with_bom(path, tmp_path)))
    demos = tmp_path / "demos.csv"
    demos.write_text("demo_id,task,individuals,notes\nd1,pour,cup1=cup;pitcher1=pitcher,hi\n")
    assert read_demos_csv(_with_bom(demos, tmp_path)) == read_demos_csv(demos)
    calib = _calib(tmp_path, lambda d: None)
    _same_reading(read_calibration(calib), read_calibration(_with_bom(calib, tmp_path)))


@needs_real
def test_real_files_with_a_byte_order_mark_read_as_without(tmp_path: Path) -> None:
    for path in REAL_FILES:
        _same_reading(
            read_dlc_csv(path, pcutoff=0.1), read_dlc_csv(_with_bom(path, tmp_path), pcutoff=0.1)
        )
    log = next(REAL.glob("*.txt"))
    _same_reading(read_labview_txt(log, "8700449"), read_tracker(_with_bom(log, tmp_path), "1"))


def _as_european_spreadsheet(text: str, separator: str = ";") -> str:
    """`text` as a spreadsheet set to German saves it as CSV: decimal commas, ';' between."""
    return text.replace(",", "\0").replace(".", ",").replace("\0", separator)


@pytest.mark.parametrize("separator, label", [(";", "';'"), ("\t", "tabs")])
def test_a_csv_separated_otherwise_than_by_commas_is_refused_naming_the_separator(
    tmp_path: Path, separator: str, label: str
) -> None:
    """Before, a DLC CSV saved so was refused with its whole header rows printed as one
    unrecognised cell each, demos.csv with its header, and an NDI export with 'expected Tools,
    got Tools;Port…': none named the separator."""
    rec = _recording()
    files = {
        "left.csv": (_dlc_text(), lambda p: read_dlc_csv(p, pcutoff=0.6)),
        "track.csv": (writers.ndi_track_csv(rec), lambda p: read_tracker(p, "gripper")),
        "capi.csv": (writers.ndi_capi_csv(rec), lambda p: read_tracker(p, "gripper")),
        "demos.csv": ("demo_id,task,individuals,notes\nd1,pour,cup1=cup,x\n", read_demos_csv),
    }
    for name, (text, read) in files.items():
        path = tmp_path / name
        path.write_text(text)
        read(path)  # as written, the file reads
        path.write_text(_as_european_spreadsheet(text, separator))
        expected = f"{path}: row 1: the values are separated by {label}, expected ','"
        with pytest.raises(ValueError, match=re.escape(expected)):
            read(path)
