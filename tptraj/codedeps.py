"""The first-party source files a stage command runs, and their fingerprint.

A DVC stage reruns only when a listed dependency changes, so it must list every module its
command imports, transitively. `code_closure` finds them from the source (imports anywhere,
also inside functions); the test of dvc.yaml checks every stage's deps against it.

`fingerprint` is the md5 of each of those files. The stages of both DAGs depend on one such
JSON per command (written by `stages.fingerprint`) instead of listing ~15 files each: DVC
rewrites the whole dvc.lock (a ruamel round trip) after every stage it runs, and listing the
files made the assembly benchmark's lock 265 kB, an ~8 s round trip, paid once per stage run
(81 stages).

`python -m stages.train <model>` imports the one module `tptraj.models.registry.MODULES`
names for <model> (`protocol.get_model_class`), so its closure holds that model's code and
not the others': a change to TP-GMM does not retrain the transformer. An entry of params
`models` that names its model in `class` (`tptraj.models.registry.class_of`) runs that model's
module: `model_classes` maps such keys. Without a known model (a dvc.yaml template's `${key}`),
the registry's every module counts.
"""

from __future__ import annotations

import ast
import hashlib
import os
import re
import shlex
from collections.abc import Iterable, Mapping
from pathlib import Path

from tptraj.models.registry import MODULES as MODEL_MODULES

FIRST_PARTY = ("tptraj", "schemas", "stages")
PROJECT_ROOT = Path(__file__).resolve().parents[1]
TRAIN_MODULE = "stages.train"  # `python -m stages.train <model>`
FINGERPRINT_COMMAND = "python -m stages.fingerprint"


def _module_file(name: str, roots: list[Path]) -> Path | None:
    for root in roots:
        base = root.joinpath(*name.split("."))
        for candidate in (base / "__init__.py", base.with_suffix(".py")):
            if candidate.is_file():
                return candidate.resolve()
    return None


def imported_names(path: Path, package: str, dynamic_names: bool = True) -> set[str]:
    """Dotted names `path` imports anywhere (also inside functions): for `from a import b`
    both `a` and `a.b`, since b may be a submodule. In a module that calls
    `importlib.import_module`, every string constant of the form `tptraj.x.y` counts too
    (the model registry names its modules so), unless `dynamic_names` is False."""
    names: set[str] = set()
    source = path.read_text(encoding="utf-8")
    dynamic = dynamic_names and "importlib.import_module" in source
    for node in ast.walk(ast.parse(source, str(path))):
        if dynamic and isinstance(node, ast.Constant) and isinstance(node.value, str):
            if node.value.split(".")[0] in FIRST_PARTY and re.fullmatch(r"[\w.]+", node.value):
                names.add(node.value)
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative to the importing module's package
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parent, base] if base else parent)
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def runs_code(path: Path) -> bool:
    """False for a package's `__init__.py` of only a docstring and constant assignments (a
    package marker): changing it cannot change a stage's output. Any other module counts,
    constants alone included, since its importers read them."""
    if path.name != "__init__.py":
        return True
    for stmt in ast.parse(path.read_text(encoding="utf-8"), str(path)).body:
        value = stmt.value if isinstance(stmt, ast.Expr | ast.Assign) else None
        if not isinstance(value, ast.Constant):
            return True
    return False


def _model_module(command: str, model_classes: Mapping[str, str]) -> str | None:
    """The model module `python -m stages.train <model>` imports, if <model> is registered
    (or `model_classes` maps it to a registered model)."""
    words = shlex.split(command)
    for i, word in enumerate(words[:-2]):
        if word == "-m" and words[i + 1] == TRAIN_MODULE:
            return MODEL_MODULES.get(model_classes.get(words[i + 2], words[i + 2]))
    return None


def code_closure(
    command: str,
    wdir: Path,
    root: Path = PROJECT_ROOT,
    model_classes: Mapping[str, str] | None = None,
) -> set[Path]:
    """The first-party source files (resolved) that `command` executes when run in `wdir`:
    `python -m module ...` or `python script.py ...`, imports followed transitively, with
    every parent package's `__init__.py`. A script also imports the modules beside it.
    model_classes: {params `models` key: registered model} for entries named otherwise than
    their model (`tptraj.models.registry.classes_of`)."""
    module = re.search(r"python -m ([A-Za-z0-9_.]+)", command)
    script = re.search(r"python (\S+\.py)", command)
    if not (module or script):
        raise ValueError(
            f"command: expected 'python -m <module> ...' or 'python <script>.py ...', "
            f"got {command!r}"
        )
    roots = [root]
    todo: list[tuple[str, Path | None]] = []
    bound = _model_module(command, model_classes or {})
    if bound:
        todo.append((bound, None))
    if module:
        todo.append((module.group(1), None))
    else:
        assert script is not None
        script_path = (wdir / script.group(1)).resolve()
        if not script_path.is_file():
            raise FileNotFoundError(f"command {command!r}: no script {script_path}")
        roots.append(script_path.parent)
        todo.append(("", script_path))
    seen: set[Path] = set()
    while todo:
        name, given = todo.pop()
        path = given or _module_file(name, roots)
        if path is None or path in seen:
            continue
        seen.add(path)
        parts = name.split(".") if name else []
        todo += [(".".join(parts[:i]), None) for i in range(1, len(parts))]
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for imported in imported_names(path, package, dynamic_names=bound is None):
            top = imported.split(".")[0]
            if top in FIRST_PARTY or any(
                (r / top).exists() or (r / f"{top}.py").exists() for r in roots[1:]
            ):
                todo.append((imported, None))
    if module and not seen:
        raise ValueError(f"command {command!r}: module {module.group(1)} not found under {root}")
    return {p for p in seen if runs_code(p)}


def fingerprint(files: Iterable[Path], base: Path) -> dict[str, str]:
    """{path relative to `base` (POSIX, `..` where needed): md5 of the file's bytes}, sorted:
    relative, so the same sources give the same JSON in every clone of the project."""
    out = {}
    for path in files:
        key = Path(os.path.relpath(path.resolve(), base.resolve())).as_posix()
        out[key] = hashlib.md5(path.read_bytes()).hexdigest()
    return dict(sorted(out.items()))


def foreign_code(files: Iterable[Path], project: Path, root: Path = PROJECT_ROOT) -> list[Path]:
    """The files of a closure under `root` (where this Python imports the first-party
    packages from) whose copy at the same place in `project` is missing or different, for the
    packages `project` holds: code the stages would run although the project has other code
    (an environment installed from another checkout). Empty when `root` is `project`."""
    if root.resolve() == project.resolve():
        return []
    out = []
    for path in sorted(files):
        try:
            rel = path.resolve().relative_to(root.resolve())
        except ValueError:  # a script of the stage's own folder
            continue
        own = project / rel
        if (project / rel.parts[0]).is_dir() and (
            not own.is_file() or own.read_bytes() != path.read_bytes()
        ):
            out.append(path)
    return out


def fingerprint_commands(target: str, models: Iterable[str] = ()) -> dict[str, str]:
    """{fingerprint name: the command it covers} for a `stages.fingerprint` TARGET: a script
    (`score.py`: `python score.py`), a module (`stages.filter`: `python -m stages.filter`), or
    `stages.train`, which gets one per registered model and per entry of `models` (the keys of
    params `models`: `stages.train-tpgmm`)."""
    if target.endswith(".py"):
        return {target: f"python {target}"}
    if target == TRAIN_MODULE:
        names = sorted(set(MODEL_MODULES) | set(models))
        return {f"{target}-{name}": f"python -m {target} {name}" for name in names}
    return {target: f"python -m {target}"}


def fingerprint_stage_commands(
    stage_command: str, models: Iterable[str] = ()
) -> tuple[str, dict[str, str]]:
    """(OUT_DIR, {fingerprint name: the command it covers}) of a fingerprint stage's command
    line, `python -m stages.fingerprint OUT_DIR TARGET...`, as the stage will write them
    (`models`: the keys of params `models` beside the stage)."""
    if not stage_command.startswith(FINGERPRINT_COMMAND):
        raise ValueError(
            f"stage_command: expected {FINGERPRINT_COMMAND!r} ..., got {stage_command!r}"
        )
    out_dir, *targets = stage_command[len(FINGERPRINT_COMMAND) :].split()
    models = list(models)
    return out_dir, {
        name: cmd for t in targets for name, cmd in fingerprint_commands(t, models).items()
    }
