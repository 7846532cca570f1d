"""What the network is built from: the token layout learned from the data (`Vocabulary`)
and the architecture numbers (`NetworkConfig`). The network takes only a NetworkConfig.

Token layout (thesis eq. 3.5), width 7 + n_types + n_tasks:

    [x, y, z, qx, qy, qz, qw | one-hot object type (gripper included) | one-hot task]

With `object_rotation: matrix` the quaternion slot stays zero and 9 columns for the object's
rotation matrix follow the task's; with `quaternion_positive_w` the slot holds the sign of q
with qw ≥ 0; with `quaternion_aligned` the sign nearer a reference rotation per (task, object
type), learnt from the recorded training scenes (`Vocabulary.object_rotation`,
`Vocabulary.rotation_reference`).

Object tokens carry the object's initial pose (normalised positions). Decoder tokens are
the same layout with the gripper's type and a zero pose, one per time step. An object whose
orientation is unknown (`scenes.has_orientation` false) gets a zero quaternion slot: the
identity stored in the artifact would claim "not rotated", zero means "no information" and
cannot be confused with a real rotation (unit quaternions never vanish).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, get_args

from schemas.params.transformer import TransformerParams

OBJECT_ROTATIONS: tuple[str, ...] = get_args(
    TransformerParams.model_fields["object_rotation"].annotation
)

GRIPPER = "<gripper>"
POSE_WIDTH = 7
ROTATION_WIDTH = 9


@dataclass(frozen=True)
class Vocabulary:
    """Object types and tasks seen in training, in a fixed (sorted) order."""

    object_types: tuple[str, ...]  # GRIPPER first
    tasks: tuple[str, ...]
    max_steps: int  # the longest task length in training (T_max)
    rate_hz: float  # the recording rate, for the `t` column of predictions
    # each task's most common training length: what a prediction without `n_steps` gets
    task_steps: tuple[int, ...] = ()
    # how object orientations enter the tokens (TransformerParams.object_rotation):
    # "quaternion" as recorded; "quaternion_positive_w" the sign with qw ≥ 0, so q and −q (one
    # rotation) give one token, which still jumps for rotations near 180° (qw ≈ 0); "matrix"
    # the rotation matrix R (row-major, 9 columns after the task's), the quaternion slot left
    # zero, continuous everywhere; "quaternion_aligned" the sign of q nearer its (task, object
    # type)'s reference in `rotation_reference`: recorded signs are arbitrary from scene to
    # scene, and a per-scene rule (qw ≥ 0) jumps for the rotations near 180° that some objects
    # (a bolt turned over) are recorded in
    object_rotation: str = "quaternion"
    # with "quaternion_aligned": ((task, object type, (qx, qy, qz, qw)), ...), sorted
    rotation_reference: tuple[tuple[str, str, tuple[float, float, float, float]], ...] = ()
    # TransformerParams.hidden_orientation_types: their tokens' orientation stays zero
    hidden_orientation_types: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.object_rotation not in OBJECT_ROTATIONS:
            raise ValueError(
                f"Vocabulary.object_rotation: expected one of {list(OBJECT_ROTATIONS)}, "
                f"got {self.object_rotation!r}"
            )

    @classmethod
    def from_data(
        cls,
        object_types: list[str],
        tasks: list[str],
        max_steps: int,
        rate_hz: float,
        task_steps: dict[str, int] | None = None,
        object_rotation: str = "quaternion",
        rotation_reference: dict[tuple[str, str], tuple[float, float, float, float]] | None = None,
        hidden_orientation_types: Sequence[str] = (),
    ) -> Vocabulary:
        if GRIPPER in object_types:
            raise ValueError(f"scenes.object_type: {GRIPPER!r} is reserved for the gripper token")
        unseen = sorted(set(hidden_orientation_types) - set(object_types))
        if unseen:
            raise ValueError(
                f"hidden_orientation_types: expected object types of the training scenes "
                f"({sorted(set(object_types))}), got {unseen}"
            )
        ordered = tuple(sorted(set(tasks)))
        steps = tuple((task_steps or {}).get(t, max_steps) for t in ordered)
        return cls(
            object_types=(GRIPPER, *sorted(set(object_types))),
            tasks=ordered,
            max_steps=max_steps,
            rate_hz=rate_hz,
            task_steps=steps,
            object_rotation=object_rotation,
            rotation_reference=tuple(
                (t, o, q) for (t, o), q in sorted((rotation_reference or {}).items())
            ),
            hidden_orientation_types=tuple(sorted(set(hidden_orientation_types))),
        )

    def reference_of(self, task: str, object_type: str) -> tuple[float, float, float, float]:
        """The reference quaternion of `object_type` in `task` (identity where training saw
        no oriented object of that type in that task)."""
        for t, o, q in self.rotation_reference:
            if t == task and o == object_type:
                return q
        return (0.0, 0.0, 0.0, 1.0)

    @property
    def hidden_type_columns(self) -> list[int]:
        """Token columns of the types whose orientation the network does not see."""
        return [
            self.type_column(o, "hidden_orientation_types") for o in self.hidden_orientation_types
        ]

    @property
    def rotation_matrix(self) -> bool:
        return self.object_rotation == "matrix"

    @property
    def token_width(self) -> int:
        return self.first_rotation_column + (ROTATION_WIDTH if self.rotation_matrix else 0)

    @property
    def first_rotation_column(self) -> int:
        """Token column of R[0, 0] when `rotation_matrix` (= the token width otherwise)."""
        return POSE_WIDTH + len(self.object_types) + len(self.tasks)

    def type_column(self, object_type: str, where: str) -> int:
        if object_type not in self.object_types:
            raise ValueError(
                f"{where}: object_type {object_type!r} was not in the training "
                f"data; known: {list(self.object_types[1:])}"
            )
        return POSE_WIDTH + self.object_types.index(object_type)

    @property
    def first_task_column(self) -> int:
        """Token column of the first task: task index = column − this."""
        return POSE_WIDTH + len(self.object_types)

    def task_column(self, task: str, where: str) -> int:
        if task not in self.tasks:
            raise ValueError(
                f"{where}: task {task!r} was not in the training data; known: {list(self.tasks)}"
            )
        return self.first_task_column + self.tasks.index(task)

    def steps_of(self, task: str) -> int:
        return self.task_steps[self.tasks.index(task)] if self.task_steps else self.max_steps

    def to_json(self) -> dict[str, Any]:
        return {
            "object_types": list(self.object_types),
            "tasks": list(self.tasks),
            "max_steps": self.max_steps,
            "rate_hz": self.rate_hz,
            "task_steps": list(self.task_steps),
            "object_rotation": self.object_rotation,
            "rotation_reference": [
                {"task": t, "object_type": o, "q": list(q)} for t, o, q in self.rotation_reference
            ],
            "hidden_orientation_types": list(self.hidden_orientation_types),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Vocabulary:
        return cls(
            object_types=tuple(data["object_types"]),
            tasks=tuple(data["tasks"]),
            max_steps=int(data["max_steps"]),
            rate_hz=float(data["rate_hz"]),
            task_steps=tuple(int(n) for n in data.get("task_steps", ())),
            object_rotation=str(data.get("object_rotation", _saved_rotation(data))),
            rotation_reference=tuple(
                (str(r["task"]), str(r["object_type"]), _quaternion(r["q"]))
                for r in data.get("rotation_reference", ())
            ),
            hidden_orientation_types=tuple(data.get("hidden_orientation_types", ())),
        )


def _quaternion(values: list[float]) -> tuple[float, float, float, float]:
    qx, qy, qz, qw = (float(v) for v in values)
    return (qx, qy, qz, qw)


def _saved_rotation(data: dict[str, Any]) -> str:
    """object_rotation of a vocabulary saved with the earlier flags (absent: quaternions)."""
    if data.get("rotation_matrix", False):
        return "matrix"
    return "quaternion_positive_w" if data.get("positive_w", False) else "quaternion"


@dataclass(frozen=True)
class NetworkConfig:
    token_width: int
    d_model: int
    n_heads: int
    n_encoder_layers: int
    n_decoder_layers: int
    d_ff: int
    dropout: float
    causal: bool
    # default 1: models saved before the stride existed load unchanged
    decoder_stride: int = 1
    # None: `dropout` (models saved before it existed load unchanged)
    attention_dropout: float | None = None

    @property
    def attention_p(self) -> float:
        return self.dropout if self.attention_dropout is None else self.attention_dropout

    @classmethod
    def from_params(cls, params: TransformerParams, vocabulary: Vocabulary) -> NetworkConfig:
        return cls(
            token_width=vocabulary.token_width,
            d_model=params.d_model,
            n_heads=params.n_heads,
            n_encoder_layers=params.n_encoder_layers,
            n_decoder_layers=params.n_decoder_layers,
            d_ff=params.d_ff,
            dropout=params.dropout,
            causal=params.causal,
            decoder_stride=params.decoder_stride,
            attention_dropout=params.attention_dropout,
        )

    def to_json(self) -> dict[str, Any]:
        return asdict(self)
