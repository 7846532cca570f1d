"""The shipped params.yaml / dvc.yaml are consistent with the schemas and the stage modules."""

from __future__ import annotations

import ast
import importlib.util
import re
from pathlib import Path

import pytest
import yaml

from schemas.params.sections import SECTIONS
from tptraj.io import read_params_file

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILES = [ROOT / "params.yaml", *sorted((ROOT / "benchmarks").glob("*/params.yaml"))]


@pytest.mark.parametrize("path", PARAMS_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_params_section_validates(path: Path) -> None:
    data = read_params_file(path)
    unknown = sorted(set(data) - set(SECTIONS) - {"models"})
    assert not unknown, f"{path}: sections without a schema: {unknown}"
    for name, section in data.items():
        if name in SECTIONS:
            SECTIONS[name].model_validate(section)


@pytest.mark.parametrize(
    "params_file", [ROOT / "params.yaml", ROOT / "benchmarks" / "assembly" / "params.yaml"]
)
def test_model_entries_validate_with_their_config(params_file: Path) -> None:
    from tptraj.models.protocol import check_scene_axis, get_model_class

    params = read_params_file(params_file)
    for name, entry in params["models"].items():
        config = get_model_class(name).config_class.model_validate(entry or {})
        check_scene_axis(name, config, params["scene"]["up_axis"])


def test_a_model_axis_unlike_the_scene_is_refused() -> None:
    from schemas.params.baselines import TPGMMConfig
    from schemas.params.transformer import TransformerParams
    from tptraj.models.protocol import check_scene_axis

    message = r"models\.tpgmm\.up_axis is 'y' but scene\.up_axis is 'z'"
    with pytest.raises(ValueError, match=message):
        check_scene_axis("tpgmm", TPGMMConfig(up_axis="y"), "z")
    check_scene_axis("tpgmm", TPGMMConfig(up_axis="z"), "z")
    check_scene_axis("tp_transformer", TransformerParams(), "z")  # no axis of its own


def test_dvc_stage_commands_point_at_modules() -> None:
    text = (ROOT / "dvc.yaml").read_text()
    yaml.safe_load(text)
    modules = set(re.findall(r"python -m ([A-Za-z0-9_.]+)", text))
    assert modules, "dvc.yaml runs no stage module"
    for module in modules:
        assert importlib.util.find_spec(module) is not None, f"dvc.yaml runs missing {module}"


# --- every stage lists the code it runs ----------------------------------------------------

DVC_FILES = [ROOT / "dvc.yaml", *sorted((ROOT / "benchmarks").glob("*/dvc.yaml"))]
FIRST_PARTY = ("tptraj", "schemas", "stages")


def _module_file(name: str, roots: list[Path]) -> Path | None:
    for root in roots:
        base = root.joinpath(*name.split("."))
        for candidate in (base / "__init__.py", base.with_suffix(".py")):
            if candidate.is_file():
                return candidate.resolve()
    return None


def _imported_names(path: Path, package: str) -> set[str]:
    """Dotted names `path` imports anywhere (also inside functions): for `from a import b`
    both `a` and `a.b`, since b may be a submodule. In a module that calls
    `importlib.import_module`, every string constant of the form `tptraj.x.y` counts too
    (the model registry names its modules so)."""
    names: set[str] = set()
    source = path.read_text()
    dynamic = "importlib.import_module" in source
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


def _runs_code(path: Path) -> bool:
    """False for a module of only a docstring and constant assignments (a package's
    `__init__.py` that imports nothing): changing it cannot change a stage's output."""
    for stmt in ast.parse(path.read_text(), str(path)).body:
        value = stmt.value if isinstance(stmt, ast.Expr | ast.Assign) else None
        if not isinstance(value, ast.Constant):
            return True
    return False


def _code_closure(command: str, wdir: Path) -> set[Path]:
    """The first-party source files that `command` (python -m module / python script.py)
    executes: imports followed transitively, with every parent package's __init__.py."""
    module = re.search(r"python -m ([A-Za-z0-9_.]+)", command)
    script = re.search(r"python (\S+\.py)", command)
    assert module or script, f"not a python command: {command!r}"
    roots = [ROOT]
    todo: list[tuple[str, Path | None]] = []
    if module:
        todo.append((module.group(1), None))
    else:
        assert script is not None
        script_path = (wdir / script.group(1)).resolve()
        roots.append(script_path.parent)  # a script imports the modules beside it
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
        for imported in _imported_names(path, package):
            top = imported.split(".")[0]
            if top in FIRST_PARTY or any(
                (r / top).exists() or (r / f"{top}.py").exists() for r in roots[1:]
            ):
                todo.append((imported, None))
    return {p for p in seen if _runs_code(p)}


def _stage_bodies(dvc: dict) -> list[tuple[str, dict]]:
    return [(name, stage.get("do", stage)) for name, stage in dvc["stages"].items()]


def _stages_deps_and_code(dvc_file: Path) -> list[tuple[str, set[Path], set[Path]]]:
    """Per stage of `dvc_file`: its name, its listed deps (resolved, `${...}` ones left out)
    and the first-party files its command runs (`_code_closure`), wdir `${item}` taken as 0."""
    params = read_params_file(dvc_file.parent / "params.yaml")
    runs = str(params.get("benchmark", {}).get("runs", "runs"))
    stages = []
    for name, body in _stage_bodies(yaml.safe_load(dvc_file.read_text())):
        wdir_text = str(body.get("wdir", ".")).replace("${benchmark.runs}", runs)
        wdir = dvc_file.parent / re.sub(r"\$\{item[^}]*\}", "0", wdir_text)
        assert "${" not in str(wdir), f"{dvc_file.name} stage {name}: wdir {wdir_text!r}"
        deps = {(wdir / d).resolve() for d in body.get("deps", []) if "${" not in d}
        stages.append((name, deps, _code_closure(str(body["cmd"]), wdir)))
    return stages


@pytest.mark.parametrize("dvc_file", DVC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_dvc_stages_list_the_code_they_run(dvc_file: Path) -> None:
    """A stage reruns only when a listed dependency changes, so every first-party module its
    command imports (transitively) must be listed, itself or its directory: a stage that
    omits tptraj/io.py keeps a cached output after the writer changed."""
    unlisted: dict[str, list[str]] = {}
    for name, deps, code in _stages_deps_and_code(dvc_file):
        missing = sorted(
            str(f.relative_to(ROOT))
            for f in code
            if not any(f == d or d in f.parents for d in deps)
        )
        if missing:
            unlisted[name] = missing
    assert not unlisted, (
        f"{dvc_file.relative_to(ROOT)}: stages run code they do not list (nor a folder of it) "
        f"in their deps, so a change there would not rerun them: {unlisted}"
    )


@pytest.mark.parametrize("dvc_file", DVC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_dvc_stages_list_only_the_schemas_they_import(dvc_file: Path) -> None:
    """The other way round, for `schemas/`: a stage lists exactly the schema files it runs
    (no folder), so changing one stage's params schema reruns only the stages that read it
    (the assembly benchmark's 25 minutes are not spent on an unrelated schema)."""
    schemas_dir = ROOT / "schemas"
    extra: dict[str, list[str]] = {}
    for name, deps, code in _stages_deps_and_code(dvc_file):
        listed = {d for d in deps if d == schemas_dir or schemas_dir in d.parents}
        if listed - code:
            extra[name] = sorted(str(d.relative_to(ROOT)) for d in listed - code)
    assert not extra, (
        f"{dvc_file.relative_to(ROOT)}: stages list schema files (or the folder) that they do "
        f"not import, so a change there would rerun them for nothing: {extra}"
    )
