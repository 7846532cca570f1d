"""The shipped params.yaml / dvc.yaml are consistent with the schemas and the stage modules."""

from __future__ import annotations

import functools
import importlib.util
import re
from pathlib import Path

import pytest
import yaml

from schemas.params.sections import SECTIONS
from tptraj.codedeps import FINGERPRINT_COMMAND, code_closure, fingerprint_stage_commands
from tptraj.io import read_params_file
from tptraj.models.registry import classes_of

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
    from tptraj.models.protocol import check_scene_axis, model_config

    params = read_params_file(params_file)
    for name in params["models"]:
        _, config = model_config(name, params_file)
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
FINGERPRINTED_DVC_FILES = [f for f in DVC_FILES if FINGERPRINT_COMMAND in f.read_text()]


@functools.cache
def _closure(command: str, wdir: Path, classes: tuple[tuple[str, str], ...]) -> frozenset[Path]:
    return frozenset(code_closure(command, wdir, model_classes=dict(classes)))


class _Stage:
    """One instance of a dvc.yaml stage: `subs` fills its `${...}` (the file's `vars`, the
    benchmark's runs folder, the foreach/matrix item); data paths from params stay unfilled."""

    def __init__(
        self,
        dvc_file: Path,
        name: str,
        body: dict,
        subs: dict[str, str],
        classes: tuple[tuple[str, str], ...],
    ) -> None:
        def fill(text: str) -> str:
            for key, value in subs.items():
                text = text.replace(f"${{{key}}}", value)
            return text

        self.name, self.command = name, fill(str(body["cmd"]))
        self.wdir = dvc_file.parent / fill(str(body.get("wdir", ".")))
        assert "${" not in str(self.wdir), f"{dvc_file.name} stage {name}: wdir {self.wdir}"
        deps = {(self.wdir / fill(d)).resolve() for d in body.get("deps", [])}
        self.deps = {d for d in deps if "${" not in str(d)}
        outs = [next(iter(o)) if isinstance(o, dict) else o for o in body.get("outs", [])]
        self.outs = {(self.wdir / fill(o)).resolve() for o in outs}
        self.code = _closure(self.command, self.wdir.resolve(), classes)
        self.classes = classes  # {params `models` key: registered model}, as items


def _stages(dvc_file: Path) -> dict[str, list[_Stage]]:
    """Every stage of `dvc_file`, each with one instance per item of its foreach or matrix (a
    foreach over a dict fills `${key}`: `python -m stages.train ${key}` for every model)."""
    dvc = yaml.safe_load(dvc_file.read_text())
    params = read_params_file(dvc_file.parent / "params.yaml")
    classes = tuple(sorted(classes_of(params.get("models")).items()))
    subs = {"benchmark.runs": str(params.get("benchmark", {}).get("runs", "runs"))}
    for entry in dvc.get("vars", []):
        subs.update({k: str(v) for k, v in entry.items()} if isinstance(entry, dict) else {})

    def resolve(value: object) -> object:
        if isinstance(value, str) and value.startswith("${"):
            node: object = params
            for part in value[2:-1].split("."):
                node = node[part]  # type: ignore[index]
            return node
        return value

    stages: dict[str, list[_Stage]] = {}
    for name, stage in dvc["stages"].items():
        items: list[dict[str, str]] = [{}]
        if "foreach" in stage:
            values = resolve(stage["foreach"])
            if isinstance(values, dict):
                items = [{"key": str(k)} for k in values]
            else:
                assert isinstance(values, list), f"{dvc_file.name} {name}: foreach {values!r}"
                items = [{"item": str(v)} for v in values]
        if "matrix" in stage:
            items = [{}]
            for key, value in stage["matrix"].items():
                axis = resolve(value)
                assert isinstance(axis, list), f"{dvc_file.name} {name}: matrix {key} {axis!r}"
                items = [{**i, f"item.{key}": str(v)} for i in items for v in axis]
        body = stage.get("do", stage)
        stages[name] = [_Stage(dvc_file, name, body, {**subs, **item}, classes) for item in items]
    return stages


def _instances(dvc_file: Path) -> list[_Stage]:
    return [instance for group in _stages(dvc_file).values() for instance in group]


def _fingerprint_stage(dvc_file: Path) -> _Stage | None:
    found = [s for s in _instances(dvc_file) if s.command.startswith(FINGERPRINT_COMMAND)]
    assert len(found) <= 1, f"{dvc_file}: more than one fingerprint stage"
    return found[0] if found else None


def _fingerprints(fingerprint: _Stage | None) -> dict[Path, frozenset[Path]]:
    """{JSON the fingerprint stage writes: the files it covers, the closure of its command as
    the fingerprint stage runs it}, from the stage's command line; none without the stage."""
    if fingerprint is None:
        return {}
    classes = fingerprint.classes
    out_dir, commands = fingerprint_stage_commands(fingerprint.command, dict(classes))
    wdir = fingerprint.wdir.resolve()
    return {
        (wdir / out_dir / f"{name}.json").resolve(): _closure(command, wdir, classes)
        for name, command in commands.items()
    }


def _covers(deps: set[Path], path: Path) -> bool:
    return any(path == d or d in path.parents for d in deps)


@pytest.mark.parametrize("dvc_file", DVC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_dvc_stages_list_the_code_they_run(dvc_file: Path) -> None:
    """A stage reruns only when a listed dependency changes, so every first-party module its
    command imports (transitively) must be listed, itself or its directory, or be covered by a
    fingerprint JSON it depends on: a stage that omits tptraj/io.py keeps a cached output
    after the writer changed."""
    written = _fingerprints(_fingerprint_stage(dvc_file))
    unlisted: dict[str, list[str]] = {}
    for stage in _instances(dvc_file):
        covered = stage.deps.union(*(written[dep] for dep in stage.deps & set(written)))
        missing = sorted(str(f.relative_to(ROOT)) for f in stage.code if not _covers(covered, f))
        if missing:
            unlisted[stage.name] = missing
    assert not unlisted, (
        f"{dvc_file.relative_to(ROOT)}: stages run code they do not list (nor a folder of it) "
        f"in their deps, so a change there would not rerun them: {unlisted}"
    )


@pytest.mark.parametrize(
    "dvc_file", FINGERPRINTED_DVC_FILES, ids=lambda p: str(p.relative_to(ROOT))
)
def test_a_fingerprinted_stage_depends_on_its_own_commands_fingerprint(dvc_file: Path) -> None:
    """And on no other: the JSON of another command would rerun it for that command's code
    (and `test_dvc_stages_list_the_code_they_run` could miss the swap where the other
    closure holds this one's)."""
    fingerprint = _fingerprint_stage(dvc_file)
    assert fingerprint is not None
    written = _fingerprints(fingerprint)
    wrong = {}
    for stage in _instances(dvc_file):
        for dep in stage.deps & set(written):
            if written[dep] != stage.code:
                wrong[stage.name] = f"{stage.command!r} depends on {dep.name}"
        if stage.name != fingerprint.name and not stage.deps & set(written):
            wrong[stage.name] = f"{stage.command!r} depends on no fingerprint"
    assert not wrong, f"{dvc_file.relative_to(ROOT)}: {wrong}"


@pytest.mark.parametrize(
    "dvc_file", FINGERPRINTED_DVC_FILES, ids=lambda p: str(p.relative_to(ROOT))
)
def test_the_fingerprint_stage_reruns_when_any_fingerprinted_file_changes(dvc_file: Path) -> None:
    """Its JSONs stand in for the files, so it must depend on all of them (folders will do:
    its rerun takes seconds and rewrites only the JSONs whose closure changed) and write
    them into an output."""
    fingerprint = _fingerprint_stage(dvc_file)
    assert fingerprint is not None
    written = _fingerprints(fingerprint)
    assert all(_covers(fingerprint.outs, path) for path in written), fingerprint.outs
    unlisted = sorted(
        {
            str(f.relative_to(ROOT))
            for files in written.values()
            for f in files
            if not _covers(fingerprint.deps, f)
        }
    )
    assert not unlisted, f"the fingerprint stage does not depend on {unlisted}"
    # which train JSONs it writes follows the keys of params `models` (an entry with `class:`)
    body = yaml.safe_load(dvc_file.read_text())["stages"][fingerprint.name]
    assert "models" in body.get("params", []), "the fingerprint stage does not list params models"


@pytest.mark.parametrize("dvc_file", DVC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_dvc_stages_list_only_the_schemas_they_import(dvc_file: Path) -> None:
    """The other way round, for `schemas/`: a stage lists exactly the schema files it runs
    (no folder), so changing one stage's params schema reruns only the stages that read it
    (the assembly benchmark's 25 minutes are not spent on an unrelated schema). A foreach's
    one list serves all its items, so it is held to their union. The fingerprint stage is the
    exception: it depends on every source folder by design."""
    schemas_dir = ROOT / "schemas"
    extra: dict[str, list[str]] = {}
    for name, instances in _stages(dvc_file).items():
        if instances[0].command.startswith(FINGERPRINT_COMMAND):
            continue
        code = set().union(*(s.code for s in instances))
        listed = {d for d in instances[0].deps if d == schemas_dir or schemas_dir in d.parents}
        if listed - code:
            extra[name] = sorted(str(d.relative_to(ROOT)) for d in listed - code)
    assert not extra, (
        f"{dvc_file.relative_to(ROOT)}: stages list schema files (or the folder) that they do "
        f"not import, so a change there would rerun them for nothing: {extra}"
    )
