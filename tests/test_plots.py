"""The evaluation figures are legible: no text overlaps another text or a plotting area, and
every text lies inside the figure (the margins are fixed in inches, not measured)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib import pyplot as plt
from matplotlib.figure import Figure
from matplotlib.text import Text
from matplotlib.transforms import Bbox

from tests.conftest import make_tiny_lab
from tptraj.plots import evaluation_figures

# the longest name the registry has, then the default DAG's others
MODELS = ["tp_transformer_ensemble", "ridge_select", "mean", "tpgmm", "kmp", "tppromp", "ridge"]


def figures(scale: float, offset: float, n_models: int) -> dict[str, Figure]:
    """Every evaluation figure of a tiny lab whose coordinates are scaled and shifted (the tick
    labels' width varies), with `n_models` rows in each prediction figure."""
    world = make_tiny_lab(seed=3, n_demos=10)
    assert world.trajectories is not None
    for frame in (world.trajectories, world.scenes):
        frame[["x", "y", "z"]] = frame[["x", "y", "z"]] * scale + offset
    truth = world.split("test")
    assert truth.trajectories is not None
    rng = np.random.default_rng(0)
    predictions = pd.concat(
        [truth.trajectories.assign(model=name) for name in MODELS[:n_models]], ignore_index=True
    )
    predictions[["x", "y", "z"]] += rng.normal(0.0, 20.0, (len(predictions), 3))
    table = pd.DataFrame(
        [
            {"label": f"{m} | {t}", "model": m, "task": t, "ade_mm": 10.0 + i, "ade_mm_std": 2.0}
            for i, m in enumerate(MODELS[:n_models])
            for t in ["all", *truth.tasks]
        ]
    )
    return evaluation_figures(predictions, truth, world, table, 3, rng)


def texts(fig: Figure) -> list[tuple[str, Bbox, int | None]]:
    """(text, window extent, index of the axes it sits inside or None) of every drawn text."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    found: list[tuple[Text, int | None]] = [(t, None) for t in fig.texts]
    for i, ax in enumerate(fig.axes):
        found += [(ax.title, None), (ax.xaxis.label, None), (ax.yaxis.label, None)]
        for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            for tick, loc in zip(axis.get_major_ticks(), axis.get_majorticklocs(), strict=False):
                if min(lo, hi) <= loc <= max(lo, hi):
                    found.append((tick.label1, None))
        legend = ax.get_legend()
        if legend is not None:
            found += [(t, i) for t in legend.get_texts()]
    return [
        (t.get_text(), t.get_window_extent(renderer), inside)
        for t, inside in found
        if t.get_visible() and t.get_text()
    ]


def overlapping(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) bool: whether box i of `a` and box j of `b` share interior area;
    boxes (n, 4) as x0, y0, x1, y1."""
    return (
        (a[:, None, 0] < b[None, :, 2])
        & (b[None, :, 0] < a[:, None, 2])
        & (a[:, None, 1] < b[None, :, 3])
        & (b[None, :, 1] < a[:, None, 3])
    )


# the lab's 5-character tick labels in a figure as tall as the default DAG's (`tight_layout`
# put the title over the column titles there); 7-character ones ("-147.75"), in a short one
@pytest.mark.parametrize(("scale", "offset", "n_models"), [(1.0, 0.0, 7), (0.01, -130.0, 2)])
def test_no_text_overlaps_another_or_a_plot_and_all_lie_inside_the_figure(
    scale: float, offset: float, n_models: int
) -> None:
    for name, fig in figures(scale, offset, n_models).items():
        assert_legible(fig, name)
        plt.close(fig)


def assert_legible(fig: Figure, name: str) -> None:
    """No text of `fig` overlaps another or a plotting area (a legend may lie in its own
    axes), and every text lies inside the figure."""
    fig.canvas.draw()
    found = texts(fig)
    words = [text for text, _, _ in found]
    boxes = np.array([box.extents for _, box, _ in found])  # (n, 4)
    x1, y1 = fig.bbox.x1 + 0.5, fig.bbox.y1 + 0.5
    outside = (boxes[:, 0] < -0.5) | (boxes[:, 1] < -0.5) | (boxes[:, 2] > x1) | (boxes[:, 3] > y1)
    assert not outside.any(), f"{name}: outside the figure: {np.array(words)[outside]}"
    clash = np.triu(overlapping(boxes, boxes), k=1)
    pairs = [(words[i], words[j]) for i, j in zip(*np.nonzero(clash), strict=True)]
    assert not pairs, f"{name}: texts overlap: {pairs[:5]}"
    plots = np.array([ax.bbox.extents for ax in fig.axes])  # (n_axes, 4)
    on_plot = overlapping(boxes, plots)
    for k, (_, _, inside) in enumerate(found):
        if inside is not None:
            on_plot[k, inside] = False  # a legend lies inside its own axes
    hits = [(words[i], j) for i, j in zip(*np.nonzero(on_plot), strict=True)]
    assert not hits, f"{name}: texts on a plotting area (text, axes index): {hits[:5]}"
