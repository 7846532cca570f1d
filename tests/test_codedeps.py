"""tptraj.codedeps and the fingerprint stage: which source files a stage command runs."""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from stages import fingerprint as fingerprint_stage
from tests.test_pipeline_e2e import run, stages_run
from tptraj import io
from tptraj.codedeps import (
    FIRST_PARTY,
    PROJECT_ROOT,
    code_closure,
    fingerprint,
    foreign_code,
    runs_code,
)
from tptraj.models.registry import MODULES as MODEL_MODULES


def _relative(paths: set[Path]) -> set[str]:
    return {p.relative_to(PROJECT_ROOT).as_posix() for p in paths}


def test_a_stage_module_closure_follows_its_imports_and_no_further() -> None:
    files = _relative(code_closure("python -m stages.filter", PROJECT_ROOT))
    assert {
        "stages/filter.py",
        "stages/__init__.py",  # sets the BLAS threads: runs code
        "tptraj/prep/outliers.py",
        "tptraj/io.py",
        "schemas/params/prep.py",
    } <= files
    assert not any(f.startswith("tptraj/models/") for f in files)
    assert "stages/train.py" not in files


def test_train_runs_its_models_module_alone_and_every_model_without_one() -> None:
    mean = _relative(code_closure("python -m stages.train mean", PROJECT_ROOT))
    ensemble = _relative(
        code_closure("python -m stages.train tp_transformer_ensemble", PROJECT_ROOT)
    )
    every = _relative(code_closure("python -m stages.train ${key}", PROJECT_ROOT))
    assert {"stages/train.py", "tptraj/models/registry.py", "tptraj/models/reference.py"} <= mean
    assert not {"tptraj/models/tpgmm.py", "tptraj/models/transformer/policy.py"} & mean
    # the ensemble distils from the ridge: reference.py is its code too
    assert {"tptraj/models/ensemble.py", "tptraj/models/transformer/modeling.py"} <= ensemble
    assert "tptraj/models/reference.py" in ensemble and "tptraj/models/tpgmm.py" not in ensemble
    assert {"tptraj/models/tpgmm.py", "tptraj/models/kmp.py", "tptraj/models/ensemble.py"} <= every
    assert mean | ensemble <= every


_LOADED = """
import sys
from tptraj.models.protocol import get_model_class
get_model_class(sys.argv[1])
import stages.train
for module in list(sys.modules.values()):
    path = getattr(module, "__file__", None) or ""
    if any(path.startswith(f"{sys.argv[2]}{package}/") for package in sys.argv[3:]):
        print(path)
"""


@pytest.mark.parametrize("model", sorted(MODEL_MODULES))
def test_the_closure_holds_every_module_a_train_stage_loads(model: str) -> None:
    """Ground truth from the interpreter: what `stages.train <model>` has imported once it
    has its model class (the static closure also has what runs only inside fit)."""
    root = str(PROJECT_ROOT) + os.sep
    done = subprocess.run(
        [sys.executable, "-c", _LOADED, model, root, *FIRST_PARTY],
        capture_output=True,
        text=True,
        check=True,
        cwd=PROJECT_ROOT,
    )
    loaded = {Path(line).resolve() for line in done.stdout.split()}
    model_file = PROJECT_ROOT / Path(*MODEL_MODULES[model].split(".")).with_suffix(".py")
    assert model_file in loaded and PROJECT_ROOT / "stages" / "train.py" in loaded
    closure = code_closure(f"python -m stages.train {model}", PROJECT_ROOT)
    assert {p for p in loaded if runs_code(p)} <= closure


def _write_script_project(tmp_path: Path) -> Path:
    (tmp_path / "helper.py").write_text("from tptraj import geometry\nVALUE = geometry\n")
    (tmp_path / "other.py").write_text("import json\n")
    (tmp_path / "run.py").write_text("import helper\n\ndef main():\n    import other\n")
    (tmp_path / "lone.py").write_text("from tptraj import metrics\n")
    return tmp_path


def test_a_script_imports_the_modules_beside_it_also_inside_functions(tmp_path: Path) -> None:
    project = _write_script_project(tmp_path)
    files = code_closure("python run.py --flag", project)
    names = {p.name for p in files if p.parent == project.resolve()}
    assert names == {"run.py", "helper.py", "other.py"}
    assert PROJECT_ROOT / "tptraj" / "geometry.py" in files


def test_closure_errors_name_the_command(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"expected 'python -m <module> \.\.\.'.*'make all'"):
        code_closure("make all", tmp_path)
    with pytest.raises(FileNotFoundError, match=r"'python missing\.py'.*missing\.py"):
        code_closure("python missing.py", tmp_path)
    with pytest.raises(ValueError, match=r"module stages\.nosuch not found"):
        code_closure("python -m stages.nosuch", tmp_path)


def test_fingerprint_is_the_md5_of_each_file_relative_to_the_base(tmp_path: Path) -> None:
    project = _write_script_project(tmp_path)
    files = code_closure("python run.py", project)
    prints = fingerprint(files, project)
    assert prints["helper.py"] == hashlib.md5((project / "helper.py").read_bytes()).hexdigest()
    # outside the base, a path climbs out of it: the same in every clone of the project
    assert any(key.startswith("../") and key.endswith("/tptraj/geometry.py") for key in prints)
    assert list(prints) == sorted(prints)


def test_the_stage_rewrites_only_the_fingerprints_whose_files_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    project = _write_script_project(tmp_path)
    monkeypatch.chdir(project)
    fingerprint_stage.main(["prints", "run.py", "lone.py", "stages.filter", "stages.train"])
    before = {p.name: p.read_bytes() for p in (project / "prints").iterdir()}
    per_model = [f"stages.train-{name}.json" for name in MODEL_MODULES]
    assert sorted(before) == sorted(
        ["lone.py.json", "run.py.json", "stages.filter.json", *per_model]
    )
    run = io.read_json(project / "prints" / "run.py.json")
    assert run["command"] == "python run.py"
    assert {"run.py", "helper.py", "other.py"} <= set(run["files"])
    tpgmm = io.read_json(project / "prints" / "stages.train-tpgmm.json")
    assert any(f.endswith("/tptraj/models/tpgmm.py") for f in tpgmm["files"])

    (project / "other.py").write_text("import json  # changed\n")
    fingerprint_stage.main(["prints", "run.py", "lone.py", "stages.filter", "stages.train"])
    after = {p.name: p.read_bytes() for p in (project / "prints").iterdir()}
    changed = sorted(name for name in before if before[name] != after[name])
    assert changed == ["run.py.json"]


def test_an_entry_with_a_class_runs_that_models_code(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`ridge_stiff: {class: ridge}` trains a ridge: its closure is ridge's, not every model's,
    and the fingerprint stage writes its JSON from the entries of ./params.yaml."""
    classes = {"ridge_stiff": "ridge", "gmm_b": "tpgmm"}

    def closure(model: str, model_classes: dict[str, str] | None = None) -> set[Path]:
        command = f"python -m stages.train {model}"
        return code_closure(command, PROJECT_ROOT, model_classes=model_classes)

    assert closure("ridge_stiff", classes) == closure("ridge")
    assert closure("gmm_b", classes) == closure("tpgmm")
    assert closure("ridge_stiff") == closure("${key}")  # unknown without the map: every model
    models = {"ridge": {}, "ridge_stiff": {"class": "ridge", "lambdas": [10.0]}}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"models": models}))
    monkeypatch.chdir(tmp_path)
    fingerprint_stage.main(["prints", "stages.train"])
    per_model = {f"stages.train-{name}.json" for name in [*MODEL_MODULES, "ridge_stiff"]}
    assert {p.name for p in (tmp_path / "prints").iterdir()} == per_model
    stiff = io.read_json(tmp_path / "prints" / "stages.train-ridge_stiff.json")
    assert stiff["command"] == "python -m stages.train ridge_stiff"
    assert stiff["files"] == io.read_json(tmp_path / "prints" / "stages.train-ridge.json")["files"]
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"models": ["ridge"]}))
    with pytest.raises(ValueError, match=r"params\.yaml: params 'models': expected a mapping"):
        fingerprint_stage.main(["prints", "stages.train"])


def test_the_stage_refuses_a_target_that_is_not_a_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match=r"TARGET must be.*got '\.\./x\.py'"):
        fingerprint_stage.main(["prints", "../x.py"])
    with pytest.raises(SystemExit, match="usage"):
        fingerprint_stage.main(["prints"])


def test_the_stage_refuses_to_fingerprint_another_checkouts_code(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A project whose Python imports the first-party code from elsewhere (here: this
    checkout) is refused while that code differs from the project's own copy, naming the
    file; once the copies are equal, the stage writes its JSON. A project without its own
    copy of a package (a test's temp copy of the benchmark) is not checked."""
    repo = tmp_path / "clone"
    work = repo / "benchmarks" / "bench"
    work.mkdir(parents=True)
    (repo / "pyproject.toml").write_text("")
    monkeypatch.chdir(work)
    closure = code_closure("python -m stages.filter", work)
    assert foreign_code(closure, repo) == []  # holds none of the packages
    (repo / "tptraj").mkdir()
    with pytest.raises(SystemExit, match=r"stages\.filter'.* imports .*, which differs from"):
        fingerprint_stage.main(["prints", "stages.filter"])
    for path in closure:
        copy = repo / path.relative_to(PROJECT_ROOT)
        copy.parent.mkdir(parents=True, exist_ok=True)
        copy.write_bytes(path.read_bytes())
    assert foreign_code(closure, repo) == [] and foreign_code(closure, PROJECT_ROOT) == []
    edited = repo / "tptraj" / "io.py"
    edited.write_bytes(edited.read_bytes() + b"# edited in the clone\n")
    assert foreign_code(closure, repo) == [PROJECT_ROOT / "tptraj" / "io.py"]
    io_py = re.escape(str(PROJECT_ROOT / "tptraj" / "io.py"))
    with pytest.raises(SystemExit, match=rf"imports {io_py}, which differs"):
        fingerprint_stage.main(["prints", "stages.filter"])
    assert not (work / "prints").exists()
    edited.write_bytes((PROJECT_ROOT / "tptraj" / "io.py").read_bytes())
    fingerprint_stage.main(["prints", "stages.filter"])
    assert (work / "prints" / "stages.filter.json").is_file()


FINGERPRINTED_DAG = """
stages:
  fingerprint:
    cmd: python -m stages.fingerprint fingerprints a.py b.py
    deps: [a.py, b.py, helper_a.py, helper_b.py]
    outs:
      - fingerprints
  a:
    cmd: python a.py
    deps: [fingerprints/a.py.json]
    outs: [a.txt]
  b:
    cmd: python b.py
    deps: [fingerprints/b.py.json]
    outs: [b.txt]
"""


@pytest.mark.slow
def test_dvc_reruns_only_the_stage_whose_fingerprinted_code_changed(tmp_path: Path) -> None:
    """Through DVC itself: the stages depend on files inside the fingerprint stage's output
    folder, and an edit to b's helper reruns the fingerprint stage and b, not a."""
    for name in ("a", "b"):
        (tmp_path / f"helper_{name}.py").write_text(f"TEXT = {name!r}\n")
        (tmp_path / f"{name}.py").write_text(
            f"from helper_{name} import TEXT\nopen('{name}.txt', 'w').write(TEXT)\n"
        )
    (tmp_path / "dvc.yaml").write_text(FINGERPRINTED_DAG)
    run(["git", "init", "-q"], tmp_path)
    run([sys.executable, "-m", "dvc", "init", "-q"], tmp_path)
    first = run([sys.executable, "-m", "dvc", "repro"], tmp_path)
    assert {"fingerprint", "a", "b"} <= stages_run(first), first

    (tmp_path / "helper_b.py").write_text("TEXT = 'b, changed'\n")
    second = run([sys.executable, "-m", "dvc", "repro"], tmp_path)
    ran = stages_run(second)
    assert {"fingerprint", "b"} <= ran and "a" not in ran, second
    assert (tmp_path / "b.txt").read_text() == "b, changed"
