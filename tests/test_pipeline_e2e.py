"""End to end: `dvc repro` of the whole DAG on a tiny config, in a temporary git+DVC repo.

Then the team-cache workflow of the README: push to a local-directory remote, clone afresh,
`dvc pull`, and the clone's `dvc repro` recomputes nothing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow

TINY = {
    "simulate": {"demos_per_task": 8},
    "filter": {"split": {"train": 6, "val": 1, "test": 1}},
    "augment": {"copies": 1},
    "models": {
        "tp_transformer": {
            "preset": "default",
            "max_epochs": 2,
            "d_model": 16,
            "n_heads": 2,
            "d_ff": 32,
        }
    },
}


def run(args: list[str], cwd: Path) -> str:
    env = {
        **os.environ,
        "DVC_NO_ANALYTICS": "1",
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
    }
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{' '.join(args)} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout + proc.stderr


def dvc(*args: str, cwd: Path) -> str:
    return run([sys.executable, "-m", "dvc", *args], cwd)


def stages_run(dvc_output: str) -> set[str]:
    """The stages a `dvc repro` / `dvc exp run` ran, from its "Running stage '<name>':" lines."""
    lines = dvc_output.splitlines()
    return {line.split("'")[1] for line in lines if line.startswith("Running stage")}


def reproduced(project: Path) -> None:
    """`dvc repro` once, for a test that runs alone (`-k`) on the module's tiny project."""
    if not (project / "dvc.lock").exists():
        dvc("repro", cwd=project)


def git(*args: str, cwd: Path) -> str:
    return run(["git", *args], cwd)


def merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for key, value in override.items():
        out[key] = merge(base.get(key) or {}, value) if isinstance(value, dict) else value
    return out


def make_tiny_project(proj: Path) -> Path:
    """A git repo at `proj` holding the project's files (dvc.lock and the assembly benchmark
    left out) with params.yaml merged with TINY."""
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for rel in files:
        src = ROOT / rel
        if not src.is_file() or rel == "dvc.lock" or rel.startswith(("benchmarks/assembly/",)):
            continue
        dst = proj / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    params = yaml.safe_load((proj / "params.yaml").read_text())
    (proj / "params.yaml").write_text(yaml.safe_dump(merge(params, TINY), sort_keys=False))
    git("init", "-q", cwd=proj)
    git("add", "-A", cwd=proj)
    git("commit", "-qm", "tiny project", cwd=proj)
    return proj


@pytest.fixture(scope="module")
def tiny_project(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_tiny_project(tmp_path_factory.mktemp("e2e") / "proj")


def test_repro_runs_every_stage_and_scores_every_model(tiny_project: Path) -> None:
    out = dvc("repro", cwd=tiny_project)
    for stage in (
        "simulate",
        "triangulate",
        "fit_poses",
        "filter",
        "align",
        "normalise",
        "augment",
        "train@tp_transformer",
        "train@tpgmm",
        "evaluate",
    ):
        assert f"Running stage '{stage}'" in out, stage
    metrics = json.loads((tiny_project / "eval" / "metrics.json").read_text())
    models = yaml.safe_load((tiny_project / "params.yaml").read_text())["models"]
    text = json.dumps(metrics)
    for name in models:
        assert name in text, f"eval/metrics.json has no entry for {name}"
    assert (tiny_project / "eval" / "predictions.parquet").exists()
    again = dvc("repro", cwd=tiny_project)
    assert "Running stage" not in again, again


def test_team_cache_round_trip(tiny_project: Path, tmp_path: Path) -> None:
    reproduced(tiny_project)
    remote = tmp_path / "team-cache"
    dvc("remote", "add", "-d", "team", str(remote), cwd=tiny_project)
    git("add", "-A", cwd=tiny_project)
    git("commit", "-qm", "results + remote", cwd=tiny_project)
    dvc("push", cwd=tiny_project)
    clone = tmp_path / "clone"
    git("clone", "-q", str(tiny_project), str(clone), cwd=tmp_path)
    dvc("pull", cwd=clone)
    status = dvc("status", cwd=clone)
    assert "up to date" in status, status
    out = dvc("repro", cwd=clone)
    assert "Running stage" not in out, out


def test_a_train_param_reruns_only_train_and_evaluate_and_plots_draw_the_curves(
    tiny_project: Path,
) -> None:
    """README: `dvc exp run -S train.seed=…` reruns the training stages and evaluate, nothing
    upstream; `dvc plots show` renders the transformer's per-epoch curves."""
    reproduced(tiny_project)
    seed = yaml.safe_load((tiny_project / "params.yaml").read_text())["train"]["seed"]
    out = dvc("exp", "run", "-S", f"train.seed={seed + 1}", cwd=tiny_project)
    ran = stages_run(out)
    models = yaml.safe_load((tiny_project / "params.yaml").read_text())["models"]
    assert ran == {f"train@{name}" for name in models} | {"evaluate"}, out
    dvc("plots", "show", "-o", "plots_html", cwd=tiny_project)
    html = (tiny_project / "plots_html" / "index.html").read_text()
    for curve in ("dvclive/tp_transformer/plots/metrics", "val_ade_mm", "train_loss"):
        assert curve in html, f"dvc plots show: no {curve} in index.html"


def test_an_edit_to_one_models_code_refits_only_that_model(tiny_project: Path) -> None:
    """`train@<model>` depends on its own model's code (fingerprints/stages.train-<model>.json),
    not on every model's: editing TP-ProMP's module refits TP-ProMP and re-evaluates, and
    neither the transformer nor the data stages rerun; nor do they when the edit is undone."""
    reproduced(tiny_project)
    module = tiny_project / "tptraj" / "models" / "tppromp.py"
    original = module.read_text()
    module.write_text(original + "\n# an edit that changes no behaviour\n")
    try:
        edited = dvc("repro", cwd=tiny_project)
    finally:
        module.write_text(original)
    assert stages_run(edited) == {"fingerprint", "train@tppromp", "evaluate"}, edited
    # the fingerprint stage may come back from DVC's run cache instead of running
    reverted = dvc("repro", cwd=tiny_project)
    assert stages_run(reverted) - {"fingerprint"} == {"train@tppromp", "evaluate"}, reverted


def test_a_second_configuration_of_a_model_is_trained_and_scored_beside_it(
    tiny_project: Path,
) -> None:
    """README "Two configurations of one model": an entry naming its model in `class` gets
    its own train stage, whose fingerprint JSON is that model's code, and evaluate scores it
    beside the others; no other model refits."""
    reproduced(tiny_project)
    params_file = tiny_project / "params.yaml"
    original = params_file.read_text()
    params = yaml.safe_load(original)
    params["models"]["ridge_stiff"] = {"class": "ridge", "lambdas": [1.0e4]}
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    try:
        out = dvc("repro", cwd=tiny_project)
        assert stages_run(out) == {"fingerprint", "train@ridge_stiff", "evaluate"}, out
        prints = tiny_project / "fingerprints"
        stiff = json.loads((prints / "stages.train-ridge_stiff.json").read_text())
        assert (
            stiff["files"] == json.loads((prints / "stages.train-ridge.json").read_text())["files"]
        )
        saved = json.loads((tiny_project / "models" / "ridge_stiff" / "config.json").read_text())
        assert saved["model"] == "ridge" and saved["config"]["lambdas"] == [1.0e4]
        scores = json.loads((tiny_project / "eval" / "metrics.json").read_text())["models"]
        ade = {name: scores[name]["all"]["ade_mm"] for name in ("ridge", "ridge_stiff")}
        assert ade["ridge"] != ade["ridge_stiff"], ade
    finally:
        params_file.write_text(original)
