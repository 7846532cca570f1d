"""Ground-truth artifacts of the synthetic lab (`data/truth/`), for tests and QC only.

The true gripper-tip trajectory uses `schemas.demos.TrajectoryRow`. Positions are world
(tracker) mm unless a column says camera; quaternions scalar-last.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from schemas.contract import ArtifactRow
from schemas.demos import ObjectPoseRow

FaultKind = Literal["none", "glitch", "wrong_start"]
# What the DLC file holds for one marker in one camera and frame:
# visible = true projection + detector noise; outlier = 10-50 px off; swap = the projection of
# another marker of the same individual; lowconf = an off detection with likelihood 0.1-0.6;
# missing = empty x,y (low likelihood); nan_l1 = empty x,y with likelihood 1.0;
# placeholder = 0,0,0; outside = projects outside the image (empty x,y).
MarkerState = Literal[
    "visible", "outlier", "swap", "lowconf", "missing", "nan_l1", "placeholder", "outside"
]


class TruthDemoRow(ArtifactRow):
    """One simulated demo: its task, length, mode and fault."""

    primary_key: ClassVar[tuple[str, ...]] = ("demo_id",)

    demo_id: str = Field(min_length=1)
    task: str = Field(min_length=1)
    n_frames: int = Field(ge=1)
    duration_s: float = Field(gt=0)
    # shoot: left / centre / right approach; other tasks: none
    mode: Literal["none", "left", "centre", "right"]
    faulty: bool
    fault_kind: FaultKind
    # glitch: the recorded (NDI) frames first..last are corrupted; -1 when there is no glitch
    glitch_first: int = Field(ge=-1)
    glitch_last: int = Field(ge=-1)
    # offset (mm) of the faulty start/end point from the clean one; 0 for clean demos
    fault_offset_mm: float = Field(ge=0)


class TruthObjectRow(ObjectPoseRow):
    """The initial (world) pose of one object instance (its template's centroid frame)."""

    # first frame the object moves (grasped / struck); n_frames when it never moves
    first_moving_frame: int = Field(ge=0)


class TruthMarkerRow(ArtifactRow):
    """One marker of one object in one frame: true 3D position and what each DLC file says."""

    primary_key: ClassVar[tuple[str, ...]] = ("demo_id", "frame", "individual", "bodypart")

    demo_id: str = Field(min_length=1)
    frame: int = Field(ge=0)
    individual: str = Field(min_length=1)
    bodypart: str = Field(min_length=1)
    x: float  # left camera frame
    y: float
    z: float
    xw: float  # world
    yw: float
    zw: float
    state_left: MarkerState
    state_right: MarkerState


class TruthWarpRow(ArtifactRow):
    """The canonical task phase of each frame: the true time warp of a demo."""

    primary_key: ClassVar[tuple[str, ...]] = ("demo_id", "frame")
    contiguous: ClassVar[tuple[str, str] | None] = ("demo_id", "frame")

    demo_id: str = Field(min_length=1)
    frame: int = Field(ge=0)
    phase: float = Field(ge=0, le=1)
    # index of the via-point segment the frame lies in
    segment: int = Field(ge=0)
