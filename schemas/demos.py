"""Demo-level artifacts shared by every stage after perception (design.md §3).

`scenes` holds the task parameters (each object's initial pose), `trajectories` the gripper
tip pose per step, `index` one row per demo. Lengths are mm in world (tracker) coordinates,
except in `data/normalised` and `data/augmented`, where positions are z-scored (see
`tptraj.prep.normalise`). Quaternions are scalar-last (qx, qy, qz, qw).

Position-only data (no orientation known) is declared, never encoded as NaN:
`scenes.has_orientation`
per object and `index.has_orientation` for the gripper. Where it is false the quaternion
columns hold the identity and every consumer ignores them.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from schemas.contract import QUAT_COLUMNS, ArtifactRow

Split = Literal["train", "val", "test", "unassigned"]


class ObjectPoseRow(ArtifactRow):
    """The columns every per-object pose table starts with: which object, and its world pose.

    Subclasses append their own columns (pydantic keeps base-class fields first)."""

    primary_key: ClassVar[tuple[str, ...]] = ("demo_id", "individual")
    quaternions: ClassVar[tuple[tuple[str, str, str, str], ...]] = (QUAT_COLUMNS,)

    demo_id: str = Field(min_length=1)
    individual: str = Field(min_length=1)
    object_type: str = Field(min_length=1)
    x: float
    y: float
    z: float
    qx: float = Field(ge=-1, le=1)
    qy: float = Field(ge=-1, le=1)
    qz: float = Field(ge=-1, le=1)
    qw: float = Field(ge=-1, le=1)


class SceneRow(ObjectPoseRow):
    """One object instance of one demo, at its initial pose (a task parameter)."""

    has_orientation: bool
    fit_rms_mm: float = Field(ge=0)
    n_markers: int = Field(ge=0)
    n_frames: int = Field(ge=0)


class TrajectoryRow(ArtifactRow):
    """The gripper tip pose at one step of one demo."""

    primary_key: ClassVar[tuple[str, ...]] = ("demo_id", "step")
    quaternions: ClassVar[tuple[tuple[str, str, str, str], ...]] = (QUAT_COLUMNS,)
    contiguous: ClassVar[tuple[str, str] | None] = ("demo_id", "step")
    sign_continuous: ClassVar[bool] = True

    demo_id: str = Field(min_length=1)
    step: int = Field(ge=0)
    t: float = Field(ge=0)
    x: float
    y: float
    z: float
    qx: float = Field(ge=-1, le=1)
    qy: float = Field(ge=-1, le=1)
    qz: float = Field(ge=-1, le=1)
    qw: float = Field(ge=-1, le=1)


class IndexRow(ArtifactRow):
    """One demo: its task, length, split and provenance."""

    primary_key: ClassVar[tuple[str, ...]] = ("demo_id",)

    demo_id: str = Field(min_length=1)
    task: str = Field(min_length=1)
    n_steps: int = Field(ge=1)
    split: Split
    # where the demo came from: "simulate", "recording", an imported dataset's name, "augment"
    source: str = Field(min_length=1)
    # the original demo an augmented copy was made from (itself for originals)
    source_demo: str = Field(min_length=1)
    has_orientation: bool
