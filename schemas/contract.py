"""The data contract: a pydantic row model drives an Arrow schema and a columnar validator.

Each artifact is described by one pydantic v2 model whose fields are the columns. The field
constraints (`ge`, `le`, `gt`, `lt`, `allow_inf_nan=False`, `Literal[...]`) are read once
and applied as vectorised numpy checks over whole columns: row-wise pydantic validation is
hundreds of times slower on 100k-row tables. Table-level rules (unique keys, unit
quaternions, contiguous steps) are declared as class variables on the model.

This module imports nothing from the project (schemas are the bottom of the dependency graph).
"""

from __future__ import annotations

import json
import types
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Union, get_args, get_origin

import annotated_types
import numpy as np
import pandas as pd
import pyarrow as pa
from pydantic import BaseModel, ConfigDict

QUAT_COLUMNS = ("qx", "qy", "qz", "qw")
UNIT_QUAT_TOL = 1e-6


class ContractError(ValueError):
    """An artifact does not satisfy its schema. The message names artifact, column, row, value."""


class JsonRecord(BaseModel):
    """Base of a JSON artifact's model (reports, stats, run records, metrics): an unknown key,
    NaN or inf is an error; `tptraj.io.write_record` / `read_record` validate through it."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class ArtifactRow(BaseModel):
    """Base for one row of a Parquet artifact.

    Subclasses declare fields (the columns) and optionally the table rules below.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    schema_version: ClassVar[int] = 1
    # Columns whose combination must be unique.
    primary_key: ClassVar[tuple[str, ...]] = ()
    # Groups of four columns (qx, qy, qz, qw) that must hold unit quaternions.
    quaternions: ClassVar[tuple[tuple[str, str, str, str], ...]] = ()
    # (group column, step column): per group the steps must be exactly 0..n-1 in order.
    contiguous: ClassVar[tuple[str, str] | None] = None
    # With `contiguous`: the quaternion groups must be sign-continuous along each group's steps
    # (q·q_prev >= 0, design.md §2), since q and −q are one rotation and a flip breaks any loss,
    # interpolation or mean taken along the trajectory.
    sign_continuous: ClassVar[bool] = False


@dataclass(frozen=True)
class ColumnSpec:
    name: str
    kind: Literal["str", "int", "float", "bool"]
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    allowed: tuple[Any, ...] | None = None
    min_length: int | None = None
    finite: bool = True


def _base_kind(annotation: Any) -> tuple[str, tuple[Any, ...] | None]:
    origin = get_origin(annotation)
    if origin is Literal:
        values = get_args(annotation)
        kinds = {type(v) for v in values}
        if kinds == {str}:
            return "str", values
        if kinds == {int}:
            return "int", values
        raise TypeError(f"unsupported Literal {annotation!r}")
    if origin in (Union, types.UnionType):
        raise TypeError(f"optional/union columns are not supported: {annotation!r}")
    mapping = {str: "str", int: "int", float: "float", bool: "bool"}
    if annotation in mapping:
        return mapping[annotation], None
    raise TypeError(f"unsupported column type {annotation!r}")


def column_specs(model: type[ArtifactRow]) -> list[ColumnSpec]:
    """Read the columns and their constraints off the pydantic model, in declaration order."""
    specs = []
    for name, field in model.model_fields.items():
        kind, allowed = _base_kind(field.annotation)
        bounds: dict[str, float] = {}
        for meta in field.metadata:
            if isinstance(meta, annotated_types.MinLen):
                bounds["min_length"] = meta.min_length
            for key in ("ge", "gt", "le", "lt"):
                if isinstance(meta, getattr(annotated_types, key.capitalize())):
                    bounds[key] = getattr(meta, key)
        specs.append(ColumnSpec(name=name, kind=kind, allowed=allowed, **bounds))  # type: ignore[arg-type]
    return specs


_ARROW_TYPES = {"str": pa.string(), "int": pa.int64(), "float": pa.float64(), "bool": pa.bool_()}


def arrow_schema(model: type[ArtifactRow]) -> pa.Schema:
    """The Arrow schema of an artifact; the model's name, version and JSON schema are metadata."""
    fields = [pa.field(s.name, _ARROW_TYPES[s.kind], nullable=False) for s in column_specs(model)]
    return pa.schema(fields, metadata=schema_metadata(model))


METADATA_KEY = b"tptraj.schema"


def schema_metadata(model: type[ArtifactRow]) -> dict[bytes, bytes]:
    payload = {
        "name": model.__name__,
        "version": model.schema_version,
        "json_schema": model.model_json_schema(),
    }
    return {METADATA_KEY: json.dumps(payload, sort_keys=True).encode()}


def row_position(row: int) -> str:
    """How an error names a table's row: its 0-based position (a user's CSV names its line)."""
    return f"row {row}"


RowName = Callable[[int], str]


def _plain(value: Any) -> Any:
    """A numpy scalar as the Python value it holds, so an error reads `nan`, not
    `np.float64(nan)`."""
    return value.item() if isinstance(value, np.generic) else value


def _fail(
    artifact: str,
    column: str,
    rows: np.ndarray,
    values: Any,
    expected: str,
    row_name: RowName,
) -> None:
    first = int(rows[0])
    raise ContractError(
        f"{artifact}: column '{column}' {row_name(first)}: expected {expected}, got "
        f"{_plain(values[first])!r} ({len(rows)} bad row{'s' if len(rows) != 1 else ''})"
    )


def _check_column(artifact: str, spec: ColumnSpec, series: pd.Series, row_name: RowName) -> None:
    values = series.to_numpy()

    def fail(rows: np.ndarray, expected: str) -> None:
        _fail(artifact, spec.name, rows, values, expected, row_name)

    if spec.kind == "str":
        ok = np.fromiter((isinstance(v, str) for v in values), bool, len(values))
        if not ok.all():
            fail(np.flatnonzero(~ok), "a string")
        if spec.min_length:
            short = series.str.len().to_numpy() < spec.min_length
            if short.any():
                fail(np.flatnonzero(short), f"a string of length >= {spec.min_length}")
    elif spec.kind == "bool":
        if series.dtype != bool:
            ok = np.fromiter((isinstance(v, bool | np.bool_) for v in values), bool, len(values))
            fail(np.flatnonzero(~ok) if not ok.all() else np.array([0]), "a boolean")
        return
    elif spec.kind == "int":
        if not pd.api.types.is_integer_dtype(series.dtype) or pd.api.types.is_bool_dtype(
            series.dtype
        ):
            bad_rows = np.flatnonzero(pd.isna(series).to_numpy()) if series.isna().any() else [0]
            fail(np.asarray(bad_rows), f"an integer column (dtype {series.dtype})")
        values = values.astype(np.float64)
    else:
        if not pd.api.types.is_numeric_dtype(series.dtype) or pd.api.types.is_bool_dtype(
            series.dtype
        ):
            fail(np.array([0]), f"a float column (dtype {series.dtype})")
        values = values.astype(np.float64)
        if spec.finite:
            bad = ~np.isfinite(values)
            if bad.any():
                fail(np.flatnonzero(bad), "a finite number")
    if spec.allowed is not None:
        bad = ~np.isin(values, np.asarray(spec.allowed, dtype=object))
        if bad.any():
            fail(np.flatnonzero(bad), f"one of {list(spec.allowed)}")
    checks = (
        ("ge", np.less, ">="),
        ("gt", np.less_equal, ">"),
        ("le", np.greater, "<="),
        ("lt", np.greater_equal, "<"),
    )
    for key, violates, word in checks:
        bound = getattr(spec, key)
        if bound is not None:
            bad = violates(values, bound)
            if bad.any():
                fail(np.flatnonzero(bad), f"a value {word} {bound}")


def validate_frame(
    df: pd.DataFrame,
    model: type[ArtifactRow],
    artifact: str | None = None,
    row_name: RowName = row_position,
) -> None:
    """Check a whole table against its row model and table rules; raise ContractError naming
    artifact, column, first bad row and value. row_name: how to name the row at a position
    (a user's CSV names the file's line)."""
    name = artifact or model.__name__
    specs = column_specs(model)
    expected = [s.name for s in specs]
    unknown = [c for c in df.columns if c not in expected]
    if unknown:
        raise ContractError(f"{name}: unknown column '{unknown[0]}' (expected columns {expected})")
    missing = [c for c in expected if c not in df.columns]
    if missing:
        raise ContractError(f"{name}: missing column '{missing[0]}' (expected columns {expected})")
    for spec in specs:
        series = df[spec.name].reset_index(drop=True)
        if spec.kind != "float" and series.isna().any():
            rows = np.flatnonzero(series.isna().to_numpy())
            _fail(
                name,
                spec.name,
                rows,
                series.to_numpy(),
                f"a {spec.kind} (no missing values)",
                row_name,
            )
        _check_column(name, spec, series, row_name)
    _check_table_rules(df.reset_index(drop=True), model, name, row_name)


def _check_table_rules(
    df: pd.DataFrame, model: type[ArtifactRow], name: str, row_name: RowName
) -> None:
    if model.primary_key:
        dup = df.duplicated(list(model.primary_key), keep="first").to_numpy()
        if dup.any():
            row = int(np.flatnonzero(dup)[0])
            key = {k: _plain(df[k].iloc[row]) for k in model.primary_key}
            raise ContractError(
                f"{name}: duplicate key {key} at {row_name(row)} (columns "
                f"{list(model.primary_key)} must be unique)"
            )
    for group in model.quaternions:
        q = df[list(group)].to_numpy(dtype=np.float64)
        norm = np.linalg.norm(q, axis=1)
        bad = np.abs(norm - 1.0) > UNIT_QUAT_TOL
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ContractError(
                f"{name}: columns {list(group)} {row_name(row)}: expected a unit quaternion, "
                f"got norm {norm[row]:.9f}"
            )
    if model.contiguous is not None:
        group_col, step_col = model.contiguous
        if len(df):
            groups = df[group_col].to_numpy()
            steps = df[step_col].to_numpy(dtype=np.int64)
            new_group = np.ones(len(df), bool)
            new_group[1:] = groups[1:] != groups[:-1]
            # within a run of one group, steps must be 0,1,2,...; a group may appear only once
            run_id = np.cumsum(new_group) - 1
            run_start = np.flatnonzero(new_group)
            expected = np.arange(len(df)) - run_start[run_id]
            bad = steps != expected
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise ContractError(
                    f"{name}: column '{step_col}' {row_name(row)}: expected step {expected[row]} "
                    f"(steps contiguous from 0 per {group_col}), got {steps[row]}"
                )
            starts = groups[run_start]
            _, counts = np.unique(starts, return_counts=True)
            if (counts > 1).any():
                dup_group = pd.Series(starts).loc[pd.Series(starts).duplicated()].iloc[0]
                row = int(run_start[np.flatnonzero(starts == dup_group)[1]])
                raise ContractError(
                    f"{name}: column '{group_col}' {row_name(row)}: rows of "
                    f"{_plain(dup_group)!r} are not contiguous (sort by group then step)"
                )
            if model.sign_continuous:
                _check_sign_continuity(df, model, name, group_col, new_group, row_name)


def _check_sign_continuity(
    df: pd.DataFrame,
    model: type[ArtifactRow],
    name: str,
    group_col: str,
    new_group: np.ndarray,
    row_name: RowName,
) -> None:
    """new_group: (n,) True where a row starts its group (rows already grouped and in order)."""
    for group in model.quaternions:
        q = df[list(group)].to_numpy(dtype=np.float64)
        dot = np.einsum("ij,ij->i", q[1:], q[:-1])
        bad = (dot < 0) & ~new_group[1:]
        if bad.any():
            row = int(np.flatnonzero(bad)[0]) + 1
            raise ContractError(
                f"{name}: columns {list(group)} {row_name(row)}: the quaternion flips sign from "
                f"the previous step of {_plain(df[group_col].iloc[row])!r} "
                f"(q·q_prev = {dot[row - 1]:.6f}; expected sign-continuous along each "
                "trajectory, q·q_prev >= 0)"
            )


def coerce_frame(df: pd.DataFrame, model: type[ArtifactRow]) -> pd.DataFrame:
    """Order columns as the schema declares them (after validation)."""
    return df[[s.name for s in column_specs(model)]]
