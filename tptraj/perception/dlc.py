"""DeepLabCut 2D CSV reader (formats.md §1).

Every reject rule of formats.md §1.6 raises `DlcFormatError` naming file, row (1-based line of
the file), column (1-based) and what was expected. The documented quirks (NaN coordinates,
NaN with likelihood 1, the `0,0,0` triplet, a missing likelihood, likelihood below the cut-off)
become *missing*, never a point; each is counted in `DlcTable.normalised`.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from tptraj.geometry import FloatArray
from tptraj.io import open_text, separator_problem

# formats.md §1.1: <video stem><scorer>[tracker][_filtered].(h5|csv)
DLC_NAME_RE = re.compile(
    r"^(.+?)((DLC|DeepCut)_[^_]+_.+?shuffle\d+_(\d+|snapshot_(best-)?\d+)\S*?)"
    r"(_el|_bx|_sk|_tr|_ctd)?(_filtered)?\.(h5|csv)$"
)

# first cells of the header rows, per variant (§1.2, §1.5 combined lab files)
HEADER_VARIANTS: tuple[tuple[str, ...], ...] = (
    ("scorer", "individuals", "bodyparts", "coords"),
    ("scorer", "bodyparts", "coords"),
    ("individuals", "bodyparts", "coords"),
)
SINGLE_ANIMAL = "single"  # individual name given to single-animal files' bodyparts
BOUNDS_MARGIN_PX = 5.0
# fewer detections than this say nothing about the video's size
EXTENT_MIN_POINTS = 50


class DlcFormatError(ValueError):
    """A DLC file breaks a rule of formats.md §1.6."""


@dataclass(frozen=True)
class DlcTable:
    """One camera's 2D detections.

    frames: (F,) int frame indices, strictly increasing.
    keys: K (individual, bodypart) pairs, in file order.
    xy: (F, K, C, 2) pixels, NaN where missing; C = candidates per keypoint (x2,y2,... columns).
    likelihood: (F, K, C), NaN where missing.
    normalised: counts of quirk entries turned into missing, by reason.
    """

    path: str
    frames: np.ndarray
    keys: list[tuple[str, str]]
    xy: FloatArray
    likelihood: FloatArray
    normalised: dict[str, int] = field(default_factory=dict)

    @property
    def n_candidates(self) -> int:
        return int(self.xy.shape[2])


def match_dlc_name(name: str) -> tuple[str, str] | None:
    """(video stem, scorer) of a DLC output file name, or None if it does not match."""
    m = DLC_NAME_RE.match(name)
    return (m.group(1), m.group(2)) if m else None


def find_dlc_file(
    directory: Path, view: str, prefer: Literal["filtered", "unfiltered"] = "filtered"
) -> Path:
    """`<dir>/<view>.csv`, else the one DLC-named CSV whose video stem ends in `-<view>`, else
    (with a warning: formats.md §1.1, the lab's combined `markers_trajectory_<view>_2d.csv`
    match no DLC name) the one other CSV whose name has `<view>` as a word.

    prefer: "filtered" or "unfiltered", which of one scorer's two outputs to read when the view
    has both DeepLabCut's raw `….csv` and `filterpredictions`' `…_filtered.csv`.
    """
    plain = directory / f"{view}.csv"
    if plain.exists():
        return plain
    hits, loose = [], []
    word = re.compile(rf"(^|[-_.]){re.escape(view)}([-_.]|$)")
    for path in sorted(directory.glob("*.csv")):
        parsed = match_dlc_name(path.name)
        if parsed and parsed[0].endswith(f"-{view}"):
            hits.append(path)
        elif parsed is None and word.search(path.stem):
            loose.append(path)
    if not hits and len(loose) == 1:
        warnings.warn(
            f"{loose[0]}: not a DeepLabCut output name (formats.md §1.1); read as the {view} view",
            stacklevel=2,
        )
        return loose[0]
    filtered = [p for p in hits if p.stem.endswith("_filtered")]
    if len(hits) == 2 and len(filtered) == 1:
        raw = next(p for p in hits if p not in filtered)
        if raw.stem + "_filtered" == filtered[0].stem:  # one scorer's raw and filtered output
            return filtered[0] if prefer == "filtered" else raw
    if not hits:
        h5 = [
            p.name
            for p in sorted(directory.glob("*.h5"))
            if (m := match_dlc_name(p.name)) and m[0].endswith(f"-{view}")
        ]
        if h5:
            # pandas reads DLC's HDF5 through PyTables, which keeps the column labels as
            # pickled attributes: the project loads no pickle, so the CSV is the input
            raise FileNotFoundError(
                f"{directory}: the {view} view has DeepLabCut HDF5 output only ({h5}); "
                "expected its CSV beside it (DeepLabCut writes one with analyze_videos(..., "
                "save_as_csv=True), or converts the h5 of a folder of videos with "
                "deeplabcut.analyze_videos_converth5_to_csv(<video folder>, videotype))"
            )
    if len(hits) != 1:
        raise FileNotFoundError(
            f"{directory}: expected {view}.csv or exactly one DLC CSV named "
            f"'<demo_id>-{view}DLC_…csv' (or one scorer's raw and _filtered pair), found "
            f"{[p.name for p in hits]}"
        )
    return hits[0]


def _split(line: str) -> list[str]:
    return [c.strip() for c in line.rstrip("\r\n").split(",")]


def _sniff_header(path: str, lines: list[str]) -> tuple[str, ...]:
    if problem := separator_problem(lines[0]):
        raise DlcFormatError(f"{path}: row 1: {problem}")
    firsts = tuple(_split(line)[0].lower() for line in lines[:4])
    for variant in HEADER_VARIANTS:
        if firsts[: len(variant)] == variant:
            return variant
    raise DlcFormatError(
        f"{path}: row 1 column 1: header rows not recognised: expected first cells "
        f"{' / '.join(','.join(v) for v in HEADER_VARIANTS)}, got {list(firsts)}"
    )


def _parse_coords(path: str, coords: list[str], row: int) -> list[int]:
    """Candidate index per triplet from the coords row, e.g. x,y,likelihood,x2,y2,likelihood2."""
    cells = coords[1:]
    if len(cells) % 3:
        raise DlcFormatError(
            f"{path}: row {row}: column count {len(cells)} after the index is "
            "not a multiple of 3 (expected x,y,likelihood triplets)"
        )
    candidates = []
    for j in range(0, len(cells), 3):
        trip = cells[j : j + 3]
        if trip == ["x", "y", "z"]:
            raise DlcFormatError(
                f"{path}: row {row} column {j + 2}: a 3D file (x,y,z) where a "
                "2D file (x,y,likelihood) is expected"
            )
        m = re.fullmatch(r"x(\d*)", trip[0])
        suffix = m.group(1) if m else None
        if suffix is None or trip[1:] != [f"y{suffix}", f"likelihood{suffix}"]:
            raise DlcFormatError(
                f"{path}: row {row} column {j + 2}: coords not an exact repeat of the triplet: "
                f"expected x,y,likelihood (or x2,y2,likelihood2, …), got {','.join(trip)}"
            )
        candidates.append(int(suffix) - 1 if suffix else 0)
    return candidates


def read_dlc_csv(
    path: str | Path, pcutoff: float, image_size: tuple[int, int] | None = None
) -> DlcTable:
    """Read a single- or multi-animal DLC 2D CSV.

    pcutoff: likelihood below it is missing. image_size: (width, height) for the bounds check
    (coordinates outside [−5, W+5]×[−5, H+5] are rejected), or None to skip it.
    """
    name = str(path)
    with open_text(path) as handle:
        head = [handle.readline() for _ in range(5)]
    variant = _sniff_header(name, head)
    n_head = len(variant)
    header = [_split(line) for line in head[:n_head]]
    first_data = _split(head[n_head])[0] if head[n_head].strip() else ""
    if not re.fullmatch(r"\d+", first_data):
        raise DlcFormatError(
            f"{name}: row {n_head + 1} column 1: expected the first data row "
            f"(an integer frame index) after {n_head} header rows, got "
            f"{first_data!r}"
        )
    width = len(header[-1])
    for r, cells in enumerate(header):
        if len(cells) != width:
            raise DlcFormatError(
                f"{name}: row {r + 1}: {len(cells)} columns, expected {width} (as the coords row)"
            )
    candidates = _parse_coords(name, header[-1], n_head)
    level = {v: header[i][1:] for i, v in enumerate(variant)}
    inds = level.get("individuals", [SINGLE_ANIMAL] * (width - 1))
    parts = level["bodyparts"]
    keys: list[tuple[str, str]] = []
    slots: list[tuple[int, int]] = []  # (key index, candidate) per triplet
    seen: set[tuple[str, str, int]] = set()
    for t, cand in enumerate(candidates):
        j = 3 * t
        ind, part = inds[j], parts[j]
        if inds[j : j + 3] != [ind] * 3 or parts[j : j + 3] != [part] * 3:
            raise DlcFormatError(
                f"{name}: row {n_head - 1} column {j + 2}: the triplet's three "
                f"columns name different individuals/bodyparts: "
                f"{list(zip(inds[j : j + 3], parts[j : j + 3], strict=True))}"
            )
        if (ind, part, cand) in seen:
            raise DlcFormatError(
                f"{name}: row {n_head - 1} column {j + 2}: duplicate "
                f"(individual, bodypart) ({ind!r}, {part!r})"
                + (f" candidate {cand + 1}" if cand else "")
            )
        seen.add((ind, part, cand))
        if (ind, part) not in keys:
            keys.append((ind, part))
        slots.append((keys.index((ind, part)), cand))

    frames, data = _read_body(name, path, n_head, width)
    n_frames, n_cand = len(frames), max(candidates) + 1
    xy = np.full((n_frames, len(keys), n_cand, 2), np.nan)
    lik = np.full((n_frames, len(keys), n_cand), np.nan)
    trip = data.reshape(n_frames, -1, 3)
    lik_all = trip[:, :, 2]
    bad = (lik_all < 0) | (lik_all > 1)
    if bad.any():
        r, t = np.argwhere(bad)[0]
        raise DlcFormatError(
            f"{name}: row {n_head + r + 1} column {3 * t + 4}: likelihood "
            f"outside [0, 1]: {lik_all[r, t]}"
        )
    zero = np.all(trip == 0.0, axis=2)
    nan_xy = np.isnan(trip[:, :, :2]).any(axis=2)
    nan_lik = np.isnan(lik_all) & ~nan_xy
    low = ~nan_xy & ~zero & ~np.isnan(lik_all) & (lik_all < pcutoff)
    if image_size is not None:
        w, h = image_size
        m = BOUNDS_MARGIN_PX
        px, py = trip[:, :, 0], trip[:, :, 1]
        out_x = (px < -m) | (px > w + m)
        out = ~nan_xy & ~zero & (out_x | (py < -m) | (py > h + m))
        if out.any():
            r, t = np.argwhere(out)[0]
            column = 3 * t + 2 if out_x[r, t] else 3 * t + 3  # the coordinate that is outside
            raise DlcFormatError(
                f"{name}: row {n_head + r + 1} column {column}: coordinates "
                f"({px[r, t]}, {py[r, t]}) outside the image [−{m:g}, {w}+{m:g}]×[−{m:g}, "
                f"{h}+{m:g}] (calibration image_width/height)"
            )
    keep = ~(nan_xy | zero | nan_lik | low)
    for t, (k, c) in enumerate(slots):
        xy[:, k, c] = np.where(keep[:, t, None], trip[:, t, :2], np.nan)
        lik[:, k, c] = np.where(keep[:, t], lik_all[:, t], np.nan)
    counts = {
        "nan_xy": int(nan_xy.sum()),
        "nan_xy_likelihood_ge_cutoff": int((nan_xy & (lik_all >= pcutoff)).sum()),
        "zero_triplet": int(zero.sum()),
        "nan_likelihood": int(nan_lik.sum()),
        "below_cutoff": int(low.sum()),
    }
    return DlcTable(name, frames, keys, xy, lik, counts)


# a missing value written as text (numpy 'nan', MATLAB 'NaN', C '-nan'), in any case
NAN_TEXT = ("nan", "-nan", "+nan")
# the spellings the fast path reads as missing; any other case takes the text path
_NAN_FAST = [v for t in NAN_TEXT for v in (t, t.upper(), t.replace("nan", "NaN"))]


def _read_body(
    name: str, path: str | Path, n_head: int, width: int
) -> tuple[np.ndarray, FloatArray]:
    """(frames (F,), values (F, width − 1)) of the data rows; empty cells are NaN."""
    with open_text(path) as handle:
        lines = handle.read().splitlines()[n_head:]
    # pandas pads a short row with NaN without a word: a truncated row must not pass as missing
    for r, line in enumerate(lines):
        if line.strip() and line.count(",") + 1 != width:
            raise DlcFormatError(
                f"{name}: row {n_head + r + 1}: {line.count(',') + 1} columns, "
                f"expected {width} (as the header)"
            )
    # fast path: the C parser reads clean numeric files directly; any oddity (a text cell)
    # falls back to the string path, which names the offending cell. Both read the index as
    # text, so `1.0` is refused (formats.md §1.6: index not integer) whichever path reads it
    try:
        fast = pd.read_csv(
            path,
            header=None,
            skiprows=n_head,
            na_values=["", *_NAN_FAST],
            keep_default_na=False,
            dtype={0: str, **{c: np.float64 for c in range(1, width)}},
            engine="c",
        )
        if fast.shape[1] == width:
            idx = fast.iloc[:, 0].astype(str).str.strip()
            if idx.str.fullmatch(r"\d+").all():
                frames = idx.to_numpy().astype(np.int64)
                _check_increasing(name, n_head, frames)
                return frames, fast.iloc[:, 1:].to_numpy(dtype=np.float64)
    except (ValueError, pd.errors.ParserError):
        pass
    raw = pd.read_csv(path, header=None, skiprows=n_head, dtype=str, keep_default_na=False)
    if raw.shape[1] != width:
        raise DlcFormatError(f"{name}: data has {raw.shape[1]} columns, expected {width}")
    index_cells = raw.iloc[:, 0].to_numpy(dtype=object)
    ok = np.array([bool(re.fullmatch(r"\d+", str(c).strip())) for c in index_cells])
    if not ok.all():
        r = int(np.flatnonzero(~ok)[0])
        raise DlcFormatError(
            f"{name}: row {n_head + r + 1} column 1: index not integer "
            f"(expected a frame number), got {index_cells[r]!r}"
        )
    frames = index_cells.astype(np.int64)
    _check_increasing(name, n_head, frames)
    values = raw.iloc[:, 1:]
    # a copy: with every column float, pandas hands back a read-only view of its block
    numeric = values.apply(pd.to_numeric, errors="coerce").to_numpy(dtype=np.float64, copy=True)
    # missing: an empty cell (as DLC writes it) or NaN as text (a script re-saving the file);
    # anything else unparsed is refused
    spelled = np.char.lower(np.char.strip(values.to_numpy(dtype=str)))
    missing = np.isin(spelled, ["", *NAN_TEXT])
    bad = np.isnan(numeric) & ~missing
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise DlcFormatError(
            f"{name}: row {n_head + r + 1} column {c + 2}: expected a number, an empty cell "
            f"or NaN, got {values.iat[r, c]!r}"
        )
    numeric[missing] = np.nan
    return frames, numeric


def _check_increasing(name: str, n_head: int, frames: np.ndarray) -> None:
    steps = np.diff(frames)
    if (steps <= 0).any():
        r = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise DlcFormatError(
            f"{name}: row {n_head + r + 1} column 1: index not strictly "
            f"increasing (frame {frames[r]} after {frames[r - 1]})"
        )


def check_stereo_pair(
    left: DlcTable, right: DlcTable, allow_truncate: bool = False
) -> tuple[DlcTable, DlcTable, int]:
    """Same keypoints in both views, and the same frames but for at most one (any with
    allow_truncate): views of equal length whose frame numbers are offset are out of step.

    Returns both tables restricted to their common frames and the number of frames dropped.
    """
    if set(left.keys) != set(right.keys):
        only_l = sorted(set(left.keys) - set(right.keys))
        only_r = sorted(set(right.keys) - set(left.keys))
        raise DlcFormatError(
            f"{left.path} / {right.path}: different individual/bodypart sets "
            f"in the left and right files (left only {only_l}, right only "
            f"{only_r})"
        )
    common = np.intersect1d(left.frames, right.frames)
    one_view = len(left.frames) + len(right.frames) - 2 * len(common)
    if one_view > 1 and not allow_truncate:
        raise DlcFormatError(
            f"{left.path} / {right.path}: left has {len(left.frames)} frames, "
            f"right {len(right.frames)}, {one_view} of them in one view only: expected a "
            "difference ≤ 1 (set allow_truncate to accept)"
        )
    order = [right.keys.index(k) for k in left.keys]

    def take(t: DlcTable, reorder: list[int] | None) -> DlcTable:
        rows = np.searchsorted(t.frames, common)
        xy, lik = t.xy[rows], t.likelihood[rows]
        if reorder is not None:
            xy, lik = xy[:, reorder], lik[:, reorder]
        return DlcTable(t.path, common, list(left.keys), xy, lik, t.normalised)

    return take(left, None), take(right, order), one_view


def check_image_extent(left: DlcTable, right: DlcTable, image_size: tuple[int, int]) -> None:
    """formats.md §3: the image size must agree with the DLC coordinate range. Coordinates past
    the image are refused while reading; this is the other direction: when every detection of
    both views lies in the image's top-left quarter (x ≤ w/2 and y ≤ h/2), DLC most likely ran
    on a video downscaled by 2 or more from the calibrated one, and triangulating its pixels
    with the calibration's K would place every point wrong."""
    w, h = image_size
    spans = []
    for table in (left, right):
        xy = table.xy.reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy) < EXTENT_MIN_POINTS:
            return
        spans.append((len(xy), float(xy[:, 0].max()), float(xy[:, 1].max())))
    if all(x <= w / 2 and y <= h / 2 for _, x, y in spans):
        found = ", ".join(
            f"{side} {n} detections up to ({x:.1f}, {y:.1f}) px"
            for side, (n, x, y) in zip(("left", "right"), spans, strict=True)
        )
        raise DlcFormatError(
            f"{left.path} / {right.path}: every detection lies within the top-left quarter of "
            f"the calibrated {w}×{h} image ({found}): expected coordinates across the image; "
            "was DLC run on a downscaled video? (calibration image_width/height)"
        )


def pool_individuals(table: DlcTable, pools: dict[str, list[str]]) -> DlcTable:
    """Merge DLC individuals into instances: `pools` maps an instance to the DLC individuals
    (the instance itself included when it is in the file) whose detections of each bodypart
    become the alternative candidates of (instance, bodypart) (formats.md §1.4, multi-animal).

    Returns a table with xy (F, K', S·C, 2), likelihood (F, K', S·C): S = the most sources of a
    pooled keypoint, slots without a source NaN. Keys of other individuals keep their candidates.
    """
    if not pools:
        return table
    rename = {src: inst for inst, srcs in pools.items() for src in srcs}
    sources: dict[tuple[str, str], list[int]] = {}
    for k, (ind, part) in enumerate(table.keys):
        sources.setdefault((rename.get(ind, ind), part), []).append(k)
    n_src = max(len(v) for v in sources.values())
    # index K is an all-NaN keypoint that pads the keys with fewer sources
    src = np.full((len(sources), n_src), len(table.keys))
    for i, ks in enumerate(sources.values()):
        src[i, : len(ks)] = ks
    n_f, _, n_c = table.likelihood.shape
    xy = np.concatenate([table.xy, np.full((n_f, 1, n_c, 2), np.nan)], axis=1)[:, src]
    lik = np.concatenate([table.likelihood, np.full((n_f, 1, n_c), np.nan)], axis=1)[:, src]
    return DlcTable(
        table.path,
        table.frames,
        list(sources),
        xy.reshape(n_f, len(sources), n_src * n_c, 2),
        lik.reshape(n_f, len(sources), n_src * n_c),
        table.normalised,
    )
