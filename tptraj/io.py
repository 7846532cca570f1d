"""Atomic, schema-checked reads and writes of Parquet and JSON artifacts, and params loading.

Every write goes to a temporary file in the target directory and is renamed into place, so an
interrupted stage never leaves a half-written artifact (the old one stays intact). Parquet
files carry their schema model's name, version and JSON schema in the file metadata; readers
check that before the data.
"""

from __future__ import annotations

import difflib
import json
import os
import secrets
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, TypeVar, get_args

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import yaml
from pydantic import BaseModel, ValidationError

from schemas.contract import (
    METADATA_KEY,
    ArtifactRow,
    ContractError,
    RowName,
    arrow_schema,
    coerce_frame,
    column_specs,
    row_position,
    validate_frame,
)

PathLike = str | os.PathLike[str]
_CREATE_ATTEMPTS = 100
P = TypeVar("P", bound=BaseModel)


def open_text(path: PathLike) -> IO[str]:
    """A text file opened for reading as UTF-8, with a leading byte-order mark skipped: a file
    saved from Excel ('CSV UTF-8') or Notepad starts with one, and its first header cell would
    otherwise read '\\ufeffscorer' and match nothing (or make JSON invalid). Lines end as written
    (`newline=""`), which the csv module requires and `str.splitlines` handles."""
    return open(path, encoding="utf-8-sig", newline="")


# what else a "CSV" may be separated by, and how a message names it
_OTHER_SEPARATORS = ((";", "';'"), ("\t", "tabs"))


def separator_problem(first_line: str) -> str:
    """Why a CSV whose first line is split by ';' or tabs rather than ',' cannot be read, or
    '' when it is ','-separated. A spreadsheet set to a language whose decimal point is a comma
    (German, French, ...) saves "CSV" with ';' between values; read as ',', its header is one
    column and its numbers split at their decimal commas, so no later check names the cause."""
    for separator, label in _OTHER_SEPARATORS:
        if first_line.count(separator) > first_line.count(","):
            return (
                f"the values are separated by {label}, expected ',' (a spreadsheet set to a "
                "language with decimal commas saves CSV so: export it with ',' between values "
                "and '.' as the decimal point)"
            )
    return ""


def read_csv(path: PathLike, **kwargs: Any) -> pd.DataFrame:
    """`pandas.read_csv` of a user's CSV, refused with its file and line 1 when the file is
    separated by something else than ',' (`separator_problem`)."""
    with open_text(path) as handle:
        problem = separator_problem(handle.readline())
    if problem:
        raise ValueError(f"{path}: line 1: {problem}")
    return pd.read_csv(path, **kwargs)


def _create_beside(target: Path, suffix: str) -> Path:
    """Create an empty, uniquely named file beside `target` and return its path.

    Created with mode 0o666 as `open(path, "w")` creates a file, so the kernel applies the
    umask (or the directory's default ACL) itself: nothing sets the process-wide umask to read
    it, which would race with other threads' file creation. mkstemp's 0o600 would hide shared
    artifacts from a team's other users, and from DVC's shared cache.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(_CREATE_ATTEMPTS):
        tmp = target.parent / f".{target.name}.{secrets.token_hex(6)}{suffix}.tmp"
        try:
            os.close(os.open(tmp, flags, 0o666))
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(
        f"atomic write of {target}: {_CREATE_ATTEMPTS} random temporary names beside it all exist"
    )


@contextmanager
def atomic_path(path: PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds.

    The result gets the permissions `open(path, "w")` would leave: an existing file's
    read/write/execute bits (not its set-id bits, which the kernel clears when a non-root
    process writes a file), else those of a new file (0o666 less the umask), also when the
    block's writer replaces the temporary file with its own (safetensors' `save_file` leaves
    a 0o600 file).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        existing_mode: int | None = target.stat().st_mode & 0o777
    except FileNotFoundError:
        existing_mode = None
    tmp = _create_beside(target, suffix)
    new_file_mode = tmp.stat().st_mode & 0o777  # what the kernel gave a file opened for "w"
    try:
        yield tmp
        os.chmod(tmp, new_file_mode if existing_mode is None else existing_mode)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextmanager
def atomic_open(path: PathLike, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file for writing; it replaces `path` only when the block succeeds."""
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as handle:
        yield handle


def write_table(
    df: pd.DataFrame, model: type[ArtifactRow], path: PathLike, artifact: str | None = None
) -> None:
    """Validate `df` against `model` and write it atomically as Parquet."""
    name = artifact or str(path)
    validate_frame(df, model, name)
    table = pa.Table.from_pandas(
        coerce_frame(df, model), schema=arrow_schema(model), preserve_index=False
    )
    with atomic_path(path, ".parquet") as tmp:
        pq.write_table(table, tmp)


def read_table(path: PathLike, model: type[ArtifactRow]) -> pd.DataFrame:
    """Read a Parquet artifact, checking its stored schema, then its columns and rules."""
    name = str(path)
    if not Path(path).exists():
        raise FileNotFoundError(f"{name}: artifact not found (expected a {model.__name__} table)")
    schema = pq.read_schema(path)
    meta = (schema.metadata or {}).get(METADATA_KEY)
    if meta is None:
        raise ContractError(f"{name}: no tptraj schema metadata (expected {model.__name__})")
    info = json.loads(meta)
    if info.get("name") != model.__name__ or info.get("version") != model.schema_version:
        raise ContractError(
            f"{name}: written as {info.get('name')} v{info.get('version')}, "
            f"expected {model.__name__} v{model.schema_version}"
        )
    expected = {s.name: s.kind for s in column_specs(model)}
    arrow_kinds = {
        "str": (pa.string(), pa.large_string()),
        "int": (pa.int64(),),
        "float": (pa.float64(),),
        "bool": (pa.bool_(),),
    }
    for field in schema:
        if field.name not in expected:
            raise ContractError(f"{name}: unknown column '{field.name}'")
        if field.type not in arrow_kinds[expected[field.name]]:
            raise ContractError(
                f"{name}: column '{field.name}' has Arrow type {field.type}, "
                f"expected {expected[field.name]}"
            )
    df = pq.read_table(path).to_pandas()
    for col, kind in expected.items():
        if kind == "str" and col in df.columns:
            df[col] = df[col].astype(object)
    validate_frame(df, model, name)
    return df


def _table_format(p: Path) -> str:
    """'.csv' or '.parquet' by a user table's suffix, in any case (Windows writes `.CSV`), or
    '' for another suffix."""
    suffix = p.suffix.lower()
    return suffix if suffix in (".csv", ".parquet") else ""


def _user_table_suffix(p: Path, model: type[ArtifactRow]) -> str:
    """The format of an existing user table, .csv or .parquet; errors name the file."""
    if not p.is_file():
        raise FileNotFoundError(f"{p}: not found (expected a {model.__name__} table)")
    table_format = _table_format(p)
    if not table_format:
        raise ValueError(f"{p}: expected a .csv or .parquet table, got suffix {p.suffix!r}")
    return table_format


def user_table_columns(path: PathLike, model: type[ArtifactRow]) -> list[str]:
    """The column names of a user's CSV or Parquet table of `model` rows (its header only)."""
    p = Path(path)
    if _user_table_suffix(p, model) == ".csv":
        return [str(c) for c in read_csv(p, nrows=0).columns]
    return list(pq.read_schema(p).names)


def user_table_rows(path: PathLike, n_rows: int) -> RowName:
    """How errors name the rows of a user's table of `n_rows` rows: a CSV's by their line in
    the file (the header is line 1; blank lines, which pandas skips, are counted), a Parquet
    table's by position (row 0 the first)."""
    p = Path(path)
    if _table_format(p) != ".csv":
        return row_position
    with open_text(p) as handle:
        filled = [n for n, line in enumerate(handle.read().splitlines(), start=1) if line.strip()]
    lines = filled[1:]
    if len(lines) != n_rows:  # a quoted cell spanning lines: positions, not guessed lines
        return row_position
    return lambda row: f"line {lines[row]}"


def read_user_table(
    path: PathLike,
    model: type[ArtifactRow],
    defaults: Mapping[str, Any] | None = None,
    prepare: Callable[[pd.DataFrame, RowName], pd.DataFrame] | None = None,
) -> pd.DataFrame:
    """A table a user wrote (CSV, or Parquet without this project's schema metadata), checked
    against `model`'s columns and rules; errors name the file, the column and the row (a CSV's
    line, `user_table_rows`). defaults: {column: value} for the columns the table may leave
    out. prepare: applied to the table as read (defaults filled) before it is checked, with
    the row namer, e.g. to fill cells that the rules of `model` would refuse as blank."""
    p = Path(path)
    kinds = {s.name: s.kind for s in column_specs(model)}
    if _user_table_suffix(p, model) == ".csv":
        # text columns stay text ("001" is a name, not 1); the rest as pandas reads it
        df = read_csv(p, dtype={c: str for c, k in kinds.items() if k == "str"})
    else:
        df = pq.read_table(p).to_pandas()
    df = df.assign(**{c: v for c, v in (defaults or {}).items() if c not in df.columns})
    for col, kind in kinds.items():
        if col not in df.columns:
            continue
        if kind == "str":
            df[col] = df[col].astype(object)
        elif kind == "float" and pd.api.types.is_integer_dtype(df[col]):
            df[col] = df[col].astype(np.float64)  # a CSV's "0" is a float column's 0.0
    row_name = user_table_rows(p, len(df))
    if prepare is not None:
        df = prepare(df, row_name)
    validate_frame(df, model, str(p), row_name)
    return df


def write_user_table(df: pd.DataFrame, model: type[ArtifactRow], path: PathLike) -> None:
    """Validate `df` against `model` and write it atomically as CSV or Parquet (by suffix)."""
    p = Path(path)
    if _table_format(p) == ".parquet":
        write_table(df, model, p)
        return
    if _table_format(p) != ".csv":
        raise ValueError(f"{p}: expected a .csv or .parquet output, got suffix {p.suffix!r}")
    validate_frame(df, model, str(p))
    with atomic_open(p, newline="") as handle:
        coerce_frame(df, model).to_csv(handle, index=False)  # floats as repr: exact


def write_json(obj: Any, path: PathLike) -> None:
    """Write JSON atomically, sorted keys, so the same content gives the same bytes."""
    with atomic_open(path, "w", encoding="utf-8") as handle:
        json.dump(obj, handle, indent=2, sort_keys=True, allow_nan=False)
        handle.write("\n")


def read_json(path: PathLike) -> Any:
    with open_text(path) as handle:
        try:
            return json.load(handle)
        except json.JSONDecodeError as err:
            raise ValueError(
                f"{path}: line {err.lineno} column {err.colno}: invalid JSON ({err.msg})"
            ) from err


def write_record(record: BaseModel, path: PathLike) -> None:
    """A JSON artifact from its (validated) model, as `write_json` writes it."""
    write_json(record.model_dump(mode="json"), path)


def read_record(path: PathLike, model: type[P]) -> P:
    """A JSON artifact validated by its model; a bad entry names the file, key and value."""
    if not Path(path).exists():
        raise FileNotFoundError(f"{path}: artifact not found (expected a {model.__name__})")
    try:
        return model.model_validate(read_json(path))
    except ValidationError as err:
        loc, problem = _first_error(err, model)
        raise ValueError(
            f"{path}: '{loc or '(top level)'}': {problem}; expected a {model.__name__}"
        ) from err


def _first_error(err: ValidationError, model: type[BaseModel]) -> tuple[str, str]:
    """(dotted key, "message (got value)") of a validation error's first entry; an unknown key
    of `model` (or of a model nested in it) names the closest known key and lists them all."""
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"])
    problem = f"{first['msg']} (got {first.get('input')!r})"
    if first["type"] == "extra_forbidden":
        known = _known_keys(model, first["loc"][:-1])
        if known:
            close = difflib.get_close_matches(str(first["loc"][-1]), known, n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
            problem += f"; {hint}known keys: {', '.join(known)}"
    return loc, problem


def _known_keys(model: type[BaseModel], path: tuple[int | str, ...]) -> list[str]:
    """The field names of the model at key path `path` under `model` ([] where the path leads
    elsewhere than to a model, e.g. into a list)."""
    for key in path:
        field = model.model_fields.get(str(key))
        candidates = () if field is None else (field.annotation, *get_args(field.annotation))
        models = [a for a in candidates if isinstance(a, type) and issubclass(a, BaseModel)]
        if not models:
            return []
        model = models[0]
    return list(model.model_fields)


def write_text_atomic(path: PathLike, write: Callable[[IO[str]], None]) -> None:
    """Write a text file through `write(handle)`, atomically."""
    with atomic_open(path, "w", encoding="utf-8", newline="") as handle:
        write(handle)


FIGURE_FORMATS = ("png", "svg", "pdf")


def write_figure(fig: Any, path: PathLike, dpi: int) -> None:
    """A matplotlib figure as `path` (atomically), in the format its suffix names (one of
    FIGURE_FORMATS), then closed."""
    import matplotlib.pyplot as plt

    kind = Path(path).suffix.lower().lstrip(".")
    if kind not in FIGURE_FORMATS:
        raise ValueError(f"{path}: expected a figure file ending {FIGURE_FORMATS}, got {kind!r}")
    try:
        with atomic_path(path, f".{kind}") as tmp:
            fig.savefig(tmp, dpi=dpi, format=kind)
    finally:
        plt.close(fig)


def write_figures(figures: dict[str, Any], directory: PathLike, dpi: int) -> None:
    """Each matplotlib figure as `<directory>/<filename>` PNG (atomically), then closed."""
    Path(directory).mkdir(parents=True, exist_ok=True)
    for filename, fig in figures.items():
        write_figure(fig, Path(directory) / filename, dpi)


def read_params_file(path: PathLike = "params.yaml") -> dict[str, Any]:
    with open_text(path) as handle:
        data = yaml.safe_load(handle)
    if not isinstance(data, dict):
        raise ValueError(
            f"{path}: expected a mapping of params sections, got {type(data).__name__}"
        )
    return data


def read_params_entry(section: str, path: PathLike = "params.yaml") -> Any:
    """The raw content of one params section, or of one entry of a section (`"models.ridge"`;
    an empty entry, `ridge:`, is {}); a missing one is a KeyError naming the known keys."""
    data: Any = read_params_file(path)
    keys = section.split(".")
    for depth, key in enumerate(keys):
        if not isinstance(data, dict) or key not in data:
            where = ".".join(keys[: depth + 1])
            # str(): YAML may mix int and str keys, which sorted() alone cannot order
            known = sorted(map(str, data)) if isinstance(data, dict) else []
            raise KeyError(f"{path}: params section '{where}' is missing (known: {known})")
        data = data[key]
    return {} if data is None and len(keys) > 1 else data


def validate_params(data: Any, model: type[P], section: str, path: PathLike = "params.yaml") -> P:
    """`data` (params section `section` of file `path`) as `model`; unknown keys and bad
    values name the file, the section and the key."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        loc, problem = _first_error(err, model)
        raise ValueError(f"{path}: params '{section}.{loc}': {problem}") from err


def load_params(section: str, model: type[P], path: PathLike = "params.yaml") -> P:
    """Validate one params section, or one entry of a section (`"models.ridge"`; an empty entry,
    `ridge:`, means every default); unknown keys and bad values name the section and key."""
    return validate_params(read_params_entry(section, path), model, section, path)


def load_params_or_defaults(section: str, model: type[P], path: PathLike = "params.yaml") -> P:
    """`load_params`, or the section's defaults where there is no params file (a command run
    outside a project)."""
    return load_params(section, model, path) if Path(path).is_file() else model()
