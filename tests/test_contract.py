"""The data contract: every schema rule rejects bad tables with a precise message."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from schemas.contract import ContractError, arrow_schema, validate_frame
from schemas.demos import IndexRow, SceneRow, TrajectoryRow


def trajectory(n_demos: int = 2, steps: int = 4) -> pd.DataFrame:
    rows = []
    for d in range(n_demos):
        for s in range(steps):
            rows.append(
                {
                    "demo_id": f"d{d}",
                    "step": s,
                    "t": s / 12.5,
                    "x": 1.0 * s,
                    "y": 2.0,
                    "z": -3.0,
                    "qx": 0.0,
                    "qy": 0.0,
                    "qz": 0.0,
                    "qw": 1.0,
                }
            )
    return pd.DataFrame(rows)


def scenes() -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "demo_id": "d0",
                "individual": "cup1",
                "object_type": "cup",
                "x": 1.0,
                "y": 2.0,
                "z": 3.0,
                "qx": 0.0,
                "qy": 0.0,
                "qz": 0.6,
                "qw": 0.8,
                "has_orientation": True,
                "fit_rms_mm": 1.0,
                "n_markers": 5,
                "n_frames": 10,
            }
        ]
    )


def test_valid_tables_pass() -> None:
    validate_frame(trajectory(), TrajectoryRow)
    validate_frame(scenes(), SceneRow)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (
            lambda df: df.assign(x=df.x.where(df.index != 5, np.nan)),
            "column 'x' row 5: expected a finite",
        ),
        (
            lambda df: df.assign(x=df.x.where(df.index != 6, np.inf)),
            "column 'x' row 6: expected a finite",
        ),
        (
            lambda df: df.assign(qw=df.qw.where(df.index != 2, 1.5)),
            "column 'qw' row 2: expected a value <= 1",
        ),
        (
            lambda df: df.assign(step=df.step.where(df.index != 1, -1)),
            "column 'step' row 1: expected a value >= 0",
        ),
        (lambda df: df.assign(extra=1.0), "unknown column 'extra'"),
        (lambda df: df.drop(columns=["z"]), "missing column 'z'"),
        (
            lambda df: df.assign(qw=df.qw.where(df.index != 3, 0.9)),
            "row 3: expected a unit quaternion",
        ),
        (lambda df: pd.concat([df, df.iloc[[0]]], ignore_index=True), "duplicate key"),
        (
            lambda df: df.assign(step=df.step.where(df.index != 2, 7)),
            "column 'step' row 2: expected step 2",
        ),
        (lambda df: df.assign(demo_id=df.demo_id.where(df.index != 0, "")), "column 'demo_id'"),
    ],
)
def test_trajectory_rejections(mutate, message: str) -> None:
    with pytest.raises(ContractError, match=message.replace("(", r"\(").replace("+", r"\+")):
        validate_frame(mutate(trajectory()), TrajectoryRow, "trajectories")


def test_min_length_string_rejected() -> None:
    bad = scenes().assign(individual="")
    with pytest.raises(ContractError, match="column 'individual' row 0"):
        validate_frame(bad, SceneRow)


def test_literal_rejected() -> None:
    idx = pd.DataFrame(
        [
            {
                "demo_id": "a",
                "task": "pour",
                "n_steps": 3,
                "split": "training",
                "source": "simulate",
                "source_demo": "a",
                "has_orientation": True,
            }
        ]
    )
    with pytest.raises(ContractError, match=r"column 'split' row 0: expected one of \['train'"):
        validate_frame(idx, IndexRow, "index")


def test_message_names_artifact() -> None:
    with pytest.raises(ContractError, match=r"^data/x.parquet: column 'y' row 0"):
        validate_frame(trajectory().assign(y=np.nan), TrajectoryRow, "data/x.parquet")


def test_sign_flip_along_a_trajectory_rejected() -> None:
    df = trajectory(2, 4)
    # the first step of a demo may have either sign: d1 starts at −q after d0 ends at q
    df.loc[df.demo_id == "d1", "qw"] = -1.0
    validate_frame(df, TrajectoryRow)
    df.loc[6, "qw"] = 1.0  # d1, step 2: −q → q is the same rotation but a sign flip
    with pytest.raises(
        ContractError,
        match=r"columns \['qx', 'qy', 'qz', 'qw'\] row 6: the quaternion flips sign from the "
        r"previous step of 'd1' \(q·q_prev = -1\.000000",
    ):
        validate_frame(df, TrajectoryRow, "trajectories")


def test_interleaved_groups_rejected() -> None:
    df = trajectory(2, 2)
    df = pd.concat([df.iloc[[0]], df.iloc[[2, 3]], df.iloc[[1]]], ignore_index=True)
    with pytest.raises(ContractError, match=r"not contiguous|expected step"):
        validate_frame(df, TrajectoryRow)


def test_arrow_schema_from_model() -> None:
    schema = arrow_schema(TrajectoryRow)
    assert schema.names == list(TrajectoryRow.model_fields)
    assert str(schema.field("step").type) == "int64"
    assert str(schema.field("demo_id").type) == "string"
    assert b"tptraj.schema" in schema.metadata
