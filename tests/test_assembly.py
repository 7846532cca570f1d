"""The assembly benchmark: dataset adapter, manifest splits, protocol scoring, RESULTS.md."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from schemas.contract import validate_frame
from schemas.demos import IndexRow, SceneRow, TrajectoryRow
from schemas.params.importer import AssemblyImportParams, ImportPosesParams
from schemas.params.sections import SECTIONS
from schemas.params.transformer import TransformerEnsembleParams
from tptraj import io
from tptraj.benchmark import (
    aggregate,
    demo_scores,
    render_results,
    seed_params,
    transformer_entry,
)
from tptraj.importers import DatasetFormatError, import_assembly, manifest_roles, project_root
from tptraj.models.protocol import model_config

ROOT = project_root(Path(__file__).parent)
DATASET = (ROOT / "../shared/data/assembly").resolve()
BENCH = ROOT / "benchmarks" / "assembly"
needs_dataset = pytest.mark.skipif(
    not (DATASET / "splits.json").is_file(),
    reason=f"assembly dataset absent: expected ../shared/data/assembly beside the project "
    f"root ({DATASET})",
)


# --- a tiny hand-made dataset in the assembly layout -----------------------------------------


def _tiny() -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, dict]:
    recs = ["r1", "r2", "r3", "r4"]
    demos = pd.DataFrame(
        {
            "demo_id": [f"a0/{r}" for r in recs],
            "task": "a0",
            "recording_id": recs,
            "n_steps": [4, 4, 3, 4],
            "eligible": [True, True, True, False],
            "exclusion_reason": [None, None, None, "bad"],
            "upstream_padded_len": 4,
        }
    )
    objects = []
    for r in recs:
        for cap in (0, 1):
            for ind, typ in (("jig1", "jig"), ("bin1", "bin")):
                objects.append(
                    {
                        "demo_id": f"a0/{r}",
                        "individual": ind,
                        "object": typ,
                        "is_initial": cap == 0,
                        "capture_idx": cap,
                        "x": 100.0 + cap,
                        "y": 2.0,
                        "z": 3.0,
                        "qx": 0.0,
                        "qy": 0.0,
                        "qz": 0.6,
                        "qw": 0.8,
                    }
                )
    traj = []
    for r, n in zip(recs, demos["n_steps"], strict=True):
        for s in range(n):
            traj.append(
                {
                    "demo_id": f"a0/{r}",
                    "step": s,
                    "t_seconds": 1.5 * s,
                    "x": float(s),
                    "y": 0.0,
                    "z": 0.0,
                    "qx": 0.0,
                    "qy": 0.0,
                    "qz": 0.0,
                    "qw": 1.0,
                }
            )
    splits = {
        "files": {
            "m": {
                "meta": {"seeds": [7, 8]},
                "splits": {
                    "a0": {
                        "7": {"train": ["r1"], "valid": ["r3"], "test": []},
                        "8": {"train": ["r1", "r2"], "valid": [], "test": ["r3"]},
                    }
                },
            }
        }
    }
    return demos, objects_frame(objects), pd.DataFrame(traj), splits


def objects_frame(rows: list[dict]) -> pd.DataFrame:
    return pd.DataFrame(rows)


def _params(seed: int, **kw) -> ImportPosesParams:
    return ImportPosesParams(
        format="assembly",
        name="assembly",
        assembly=AssemblyImportParams(manifest="m", seed=seed, **kw),
    )


def test_adapter_splits_excludes_pads_and_drops_with_reasons():
    demos, objects, traj, splits = _tiny()
    result = import_assembly(demos, objects, traj, splits, _params(7, drop_objects=("a0/bin1",)))
    validate_frame(result.scenes, SceneRow)
    validate_frame(result.trajectories, TrajectoryRow)
    validate_frame(result.index, IndexRow)
    assert dict(zip(result.index["demo_id"], result.index["split"], strict=True)) == {
        "a0/r1": "train",
        "a0/r3": "val",
    }
    reasons = {e["demo_id"]: e["reason"] for e in result.report["excluded"]}
    assert reasons == {
        "a0/r2": "not in manifest m seed 7 (train/valid/test)",
        "a0/r4": "not eligible upstream: bad",
    }
    # r3 has 3 steps: padded to 4 by repeating the last pose
    r3 = result.trajectories[result.trajectories["demo_id"] == "a0/r3"]
    np.testing.assert_allclose(r3["x"], [0.0, 1.0, 2.0, 2.0])
    np.testing.assert_allclose(r3["t"], [0.0, 1.5, 3.0, 3.0])
    assert result.report["padded"] == [{"demo_id": "a0/r3", "from": 3, "to": 4}]
    # only the initial (ZED) object rows, without the dropped bin
    assert list(result.scenes["individual"]) == ["jig1", "jig1"]
    np.testing.assert_allclose(result.scenes["x"], 100.0)
    assert result.report["dropped_objects"][0]["object"] == "a0/bin1"
    assert result.report["object_rows_not_initial_unused"] == 4


def test_adapter_position_only_types_and_other_seed():
    demos, objects, traj, splits = _tiny()
    result = import_assembly(demos, objects, traj, splits, _params(8, position_only_types=("bin",)))
    assert list(result.index["split"]) == ["train", "train", "test"]
    bins = result.scenes[result.scenes["object_type"] == "bin"]
    assert not bins["has_orientation"].any()
    np.testing.assert_array_equal(
        bins[["qx", "qy", "qz", "qw"]].to_numpy(), np.tile([0, 0, 0, 1.0], (3, 1))
    )
    assert result.scenes[result.scenes["object_type"] == "jig"]["has_orientation"].all()


def test_manifest_errors_are_clear():
    _, _, _, splits = _tiny()
    with pytest.raises(DatasetFormatError, match=r"no manifest 'n9' \(available: \['m'\]\)"):
        manifest_roles(splits, "n9", 7)
    with pytest.raises(DatasetFormatError, match=r"has no seed 5 \(seeds: \[7, 8\]\)"):
        manifest_roles(splits, "m", 5)
    splits["files"]["m"]["splits"]["a0"]["7"]["test"] = ["r1"]
    with pytest.raises(DatasetFormatError, match="'a0/r1' is both 'train' and 'test'"):
        manifest_roles(splits, "m", 7)


# --- scoring under the protocol, on hand-made numbers ---------------------------------------


def _traj(demo: str, xs: list[float], q: list[list[float]] | None = None) -> pd.DataFrame:
    n = len(xs)
    q_arr = np.tile([0, 0, 0, 1.0], (n, 1)) if q is None else np.asarray(q, float)
    df = pd.DataFrame(
        {
            "demo_id": demo,
            "step": np.arange(n),
            "t": np.arange(n) / 12.5,
            "x": xs,
            "y": 0.0,
            "z": 0.0,
        }
    )
    df[["qx", "qy", "qz", "qw"]] = q_arr
    return df


def test_demo_scores_include_step_zero_and_ignore_quaternion_sign():
    truth = pd.concat([_traj("a", [0, 0, 0, 0]), _traj("b", [0, 0])])
    half = [0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)]  # 45° about z
    pred = pd.concat(
        [_traj("a", [3, 1, 1, 3], [[0, 0, 0, -1.0]] * 4), _traj("b", [0, 4], [half, half])]
    )
    got = demo_scores(pred, truth, {"a": True, "b": False}).set_index("demo_id")
    assert got.loc["a", "ade_mm"] == pytest.approx(2.0)  # (3+1+1+3)/4: step 0 counts
    assert got.loc["a", "ndq"] == pytest.approx(0.0)  # -q is the same rotation
    assert got.loc["b", "ade_mm"] == pytest.approx(2.0)
    assert math.isnan(got["ndq"].to_numpy()[1])  # position-only: not applicable, not 0
    truth_b = _traj("b", [0, 0])
    got_b = demo_scores(_traj("b", [0, 0], [half, half]), truth_b, {"b": True})
    assert got_b["ndq"].iloc[0] == pytest.approx(2 * np.sin(np.pi / 16))  # NDQ = 2 sin(θ/4)
    with pytest.raises(ValueError, match="prediction has 3 steps, ground truth 2"):
        demo_scores(_traj("b", [0, 0, 0]), truth_b, {"b": True})


def test_aggregate_follows_the_protocol_on_hand_numbers():
    rows = []
    # model m: task A seeds 1,2 with 2 demos; task B seeds 1,2 with 1 demo
    for seed, a_vals, b_val in ((1, (10.0, 20.0), 40.0), (2, (30.0, 50.0), 60.0)):
        for k, v in enumerate(a_vals):
            rows.append(("m", "A", seed, f"A{k}", v, 0.1 * seed))
        rows.append(("m", "B", seed, "B0", b_val, float("nan")))
    per_demo = pd.DataFrame(rows, columns=["model", "task", "seed", "demo_id", "ade_mm", "ndq"])
    out = aggregate(per_demo)["m"]
    # per-seed means of A: 15, 40 -> mean 27.5, std (ddof=1) = 25/sqrt(2)
    assert out["tasks"]["A"]["ade_mm"]["mean"] == pytest.approx(27.5)
    assert out["tasks"]["A"]["ade_mm"]["std"] == pytest.approx(25 / np.sqrt(2))
    assert out["tasks"]["A"]["ndq"]["mean"] == pytest.approx(0.15)
    assert out["tasks"]["A"]["per_seed"]["2"]["ade_mm"] == pytest.approx(40.0)
    assert out["tasks"]["B"]["ade_mm"]["mean"] == pytest.approx(50.0)
    assert out["tasks"]["B"]["ndq"]["mean"] is None
    # overall = mean of the task means (27.5 + 50) / 2; std over seeds of (27.5, 50)
    assert out["overall"]["ade_mm"]["mean"] == pytest.approx(38.75)
    assert out["overall"]["ade_mm"]["std"] == pytest.approx(np.std([27.5, 50.0], ddof=1))
    one = aggregate(per_demo[per_demo["seed"] == 1])["m"]
    assert one["overall"]["ade_mm"]["std"] is None and one["overall"]["ade_mm"]["n_seeds"] == 1
    with pytest.raises(ValueError, match=r"task 'B' has seeds \[1\], other tasks have \[1, 2\]"):
        aggregate(per_demo.drop(index=per_demo.index[-1]))


def test_seed_params_fill_the_seed_and_manifest():
    bench: dict[str, Any] = {
        "benchmark": {"manifest": "n5_v3t3", "seeds": [1, 2], "models": ["mean"]},
        "models": {"mean": {}},
        "import_poses": {"format": "assembly", "assembly": {"seed": 0, "manifest": "x"}},
        "paths": {"demos": "data/demos"},
    }
    out = seed_params(bench, 2)
    assert out["import_poses"]["assembly"] == {"seed": 2, "manifest": "n5_v3t3"}
    assert out["paths"] == bench["paths"] and bench["import_poses"]["assembly"]["seed"] == 0
    with pytest.raises(ValueError, match=r"seed 3 is not in benchmark.seeds \[1, 2\]"):
        seed_params(bench, 3)
    bench["models"]["ridge"] = {}
    with pytest.raises(ValueError, match="must list exactly the entries of section 'models'"):
        seed_params(bench, 1)


PUBLISHED = {
    "exp2_ade_mm_mean_over_actions": {"K": [15], "TP-Transformer": [17.8], "TP-GMM": [58.6]},
    "exp2_ndq_mean_over_actions": {"K": [15], "TP-Transformer": [0.026]},
    "exp2_ade_mm_per_action_mean_std": {"TP-Transformer": {"A": [[19.0, 5.0]]}},
}


def test_results_table_puts_ours_next_to_published():
    per_demo = pd.DataFrame(
        [("ridge", "A", s, "d", 10.0 + s, 0.02) for s in (1, 2)],
        columns=["model", "task", "seed", "demo_id", "ade_mm", "ndq"],
    )
    results = {"models": aggregate(per_demo), "meta": {"seeds": [1, 2]}}
    text = render_results(results, PUBLISHED, "n15_v3t3", 15)
    assert "| ours: ridge | 11.5 ± 0.7 | 11.50 ± 0.71 | 0.020 ± 0.000 |" in text
    assert "| published: TP-Transformer | 19.0 ± 5.0 | 17.8 | 0.026 |" in text
    assert "| published: TP-GMM | — | 58.6 | — |" in text
    assert "re-anchors on the *true* gripper pose" in text and "open-loop" in text
    assert "hull position residual" not in text
    results["meta"]["hull_position_residual"] = {"ridge": {"2": 1.0, "1": 0.25}}
    text = render_results(results, PUBLISHED, "n15_v3t3", 15)
    assert (
        "`ridge` chose its hull position residual on the validation demos after training: "
        "0.25 / 1 (seeds" in text
    )


def test_results_table_names_only_the_counterparts_it_shows():
    per_demo = pd.DataFrame(
        [(m, "A", 1, "d", 10.0, 0.02) for m in ("tp_transformer_ensemble", "tpgmm")],
        columns=["model", "task", "seed", "demo_id", "ade_mm", "ndq"],
    )
    results = {"models": aggregate(per_demo), "meta": {"seeds": [1]}}
    text = render_results(results, PUBLISHED, "n15_v3t3", 15)
    assert "`tp_transformer_ensemble` ↔ TP-Transformer, `tpgmm` ↔ TP-GMM." in text
    assert "`tp_transformer` ↔" not in text and "`tppromp`" not in text


def test_transformer_entry_finds_the_network_of_a_single_model_or_an_ensemble():
    single: dict[str, Any] = {"ridge": {}, "tp_transformer": {"d_model": 16}}
    assert transformer_entry(single) == ("tp_transformer", {"d_model": 16}, 1)
    ensemble: dict[str, Any] = {
        "ridge": {},
        "tp_transformer_ensemble": {"members": 2, "model": {"d_model": 8}},
    }
    name, network, members = transformer_entry(ensemble)
    assert (name, network, members) == ("tp_transformer_ensemble", {"d_model": 8}, 2)
    network["max_epochs"] = 7  # the same object: k_sweep.py scales the epochs in place
    assert ensemble["tp_transformer_ensemble"]["model"]["max_epochs"] == 7
    # the schema's defaults where the entry leaves members and model out
    default = TransformerEnsembleParams().members
    assert transformer_entry({"tp_transformer_ensemble": {}})[1:] == ({}, default)
    neither: dict[str, Any] = {"ridge": {}}
    for models in (neither, {**single, **ensemble}):
        with pytest.raises(ValueError, match="exactly one of"):
            transformer_entry(models)


# --- on the real dataset ------------------------------------------------------------------


def test_benchmark_params_file_is_valid():
    data = io.read_params_file(BENCH / "params.yaml")
    for section, model in SECTIONS.items():
        if section in data:
            model.model_validate(data[section])
    assert data["import_poses"]["source"] == "../shared/data/assembly"
    for name in data["benchmark"]["models"]:
        model_config(name, BENCH / "params.yaml")
    seed_params(data, data["benchmark"]["seeds"][0])


@needs_dataset
def test_real_dataset_import_follows_the_manifest():
    from tptraj.importers import read_dataset

    params = ImportPosesParams(
        format="assembly",
        source=str(DATASET),
        name="assembly",
        assembly=AssemblyImportParams(seed=9873),
    )
    result = read_dataset(params)
    splits = io.read_json(DATASET / "splits.json")["files"]["n15_v3t3"]["splits"]
    index = result.index
    for task in ("action_0", "action_1", "action_2"):
        rows = index[index["task"] == task]
        for upstream, ours in (("train", "train"), ("valid", "val"), ("test", "test")):
            want = {f"{task}/{r}" for r in splits[task]["9873"][upstream]}
            assert set(rows.loc[rows["split"] == ours, "demo_id"]) == want
    n_all = len(pd.read_parquet(DATASET / "demos.parquet"))
    assert len(index) == 63 and len(result.report["excluded"]) == n_all - 63
    lengths = index.groupby("task")["n_steps"].unique()
    assert {t: list(v) for t, v in lengths.items()} == {
        "action_0": [150],
        "action_1": [186],
        "action_2": [197],
    }
    # the action_1 bin is dropped; every other demo has the four objects
    per_demo = result.scenes.groupby("demo_id").size()
    assert set(per_demo[index.loc[index["task"] == "action_1", "demo_id"]]) == {3}
    assert set(per_demo[index.loc[index["task"] != "action_1", "demo_id"]]) == {4}
    # the constant home pose (README: std < 2 mm)
    assert max(result.report["initial_gripper_position_std_mm"]) < 2.0


def _stage_commands(dvc: dict, seed: int, models: list[str], runs: str) -> list[tuple[str, str]]:
    """(wdir relative to benchmarks/assembly, cmd) of every stage of benchmarks/assembly/dvc.yaml
    for one seed, in DAG order, with the seed/model placeholders filled as DVC would."""
    out = []
    variables = {f"${{{k}}}": str(v) for entry in dvc.get("vars", []) for k, v in entry.items()}
    for name, stage in dvc["stages"].items():
        body = stage.get("do", stage)
        items: list[dict[str, str]] = [{}]
        if "foreach" in stage:
            items = [{"${item}": str(seed)}]
        if "matrix" in stage:
            items = [{"${item.seed}": str(seed), "${item.model}": m} for m in models]
        for subs in items:
            subs = {**subs, **variables, "${benchmark.runs}": runs}
            wdir, cmd = body.get("wdir", "."), body["cmd"]
            for key, value in subs.items():
                wdir, cmd = wdir.replace(key, value), cmd.replace(key, value)
            assert "${" not in cmd + wdir, f"dvc.yaml stage {name}: unresolved {cmd} {wdir}"
            out.append((wdir, cmd))
    return out


@pytest.mark.slow
@needs_dataset
def test_one_seed_end_to_end_in_a_temp_copy(tmp_path):
    """The benchmark's stage commands for 1 seed, fast models only (≤ ~60 s), outside the repo."""
    import os
    import shlex
    import subprocess
    import sys

    import yaml

    from schemas.params.prep import AlignParams

    if "method" not in AlignParams.model_fields:
        pytest.skip(
            "align.method (none = no DTW) is not in AlignParams yet; the benchmark "
            "needs it (the assembly data is phase-aligned with repeated time stamps)"
        )
    bench = tmp_path / "proj" / "benchmarks" / "assembly"
    bench.mkdir(parents=True)
    (tmp_path / "proj" / "pyproject.toml").write_text("")
    for name in ("dvc.yaml", "seed_params.py", "score.py", "make_results.py"):
        (bench / name).write_text((BENCH / name).read_text())
    params = io.read_params_file(BENCH / "params.yaml")
    models = ["mean", "ridge", "tp_transformer"]
    params["benchmark"].update(seeds=[9871], models=models)
    params["models"] = {
        "mean": {},
        "ridge": {},
        # distilled as the committed ensemble's third member is: the real rotated copies
        # must pass the teacher's rigidity check
        "tp_transformer": {
            "preset": "default",
            "max_epochs": 2,
            "d_model": 16,
            "d_ff": 32,
            "distill": {"weight": 0.5},
        },
    }
    params["import_poses"]["source"] = str(DATASET)
    params["augment"]["copies"] = 1
    params["train"]["threads"] = 1
    (bench / "params.yaml").write_text(yaml.safe_dump(params))
    dvc = yaml.safe_load((BENCH / "dvc.yaml").read_text())
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    for wdir, cmd in _stage_commands(dvc, 9871, models, params["benchmark"]["runs"]):
        argv = shlex.split(cmd)
        argv[0] = sys.executable if argv[0] == "python" else argv[0]
        done = subprocess.run(
            argv,
            cwd=bench / wdir,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert done.returncode == 0, f"{cmd} (in {wdir}) failed:\n{done.stderr[-3000:]}"
    results = io.read_json(bench / "results.json")
    assert sorted(results["models"]) == sorted(models)
    for name in models:
        ade = results["models"][name]["overall"]["ade_mm"]
        assert ade["n_seeds"] == 1 and 1.0 < ade["mean"] < 500.0
    # the per-step mean ignores the scene: the dataset README's K=15 value is 66 mm over 5
    # seeds; one seed's value must be of that order
    assert 40.0 < results["models"]["mean"]["overall"]["ade_mm"]["mean"] < 90.0
    text = (bench / "RESULTS.md").read_text()
    assert "| ours: ridge |" in text and "| published: TP-Transformer |" in text
    report = io.read_json(bench / "runs" / "9871" / "reports" / "import_poses.json")
    assert report["n_demos"] == 63


def _bench_script(name: str) -> Any:
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _k_sweep() -> Any:
    return _bench_script("k_sweep")


def test_scene_noise_orientation_floor_is_zero_only_when_the_features_explain_it() -> None:
    from tptraj.geometry import quat_about_axis

    noise = _bench_script("scene_noise")
    rng = np.random.default_rng(0)
    yaw = rng.uniform(-0.3, 0.3, size=12)  # one heading per demo, turning over 5 steps
    angles = yaw[:, None] * np.linspace(0.5, 1.0, 5)[None]
    quats = quat_about_axis(np.array([0.0, 0.0, 1.0]), angles)  # (12, 5, 4)
    flipped = np.where(rng.random((12, 5, 1)) < 0.5, -quats, quats)  # q and -q: one rotation
    features = yaw[:, None]  # (12, 1); the ridge fits its own intercept
    mean = noise.loo_orientation(flipped, features, None)
    assert mean > 0.05  # the headings differ and the mean cannot know them
    # a near-linear function of a feature: the leave-one-out ridge all but recovers it
    assert noise.loo_orientation(flipped, features, 1e-9) < 0.02 * mean


def test_k_sweep_gives_every_k_the_same_optimizer_steps() -> None:
    sweep = _k_sweep()
    entry = {"batch_size": 32, "max_epochs": 40, "warmup_epochs": 2}
    got = {k: sweep.scaled_epochs(entry, 10, k) for k in (1, 2, 5, 10, 15)}
    assert got == {1: (320, 16), 2: (213, 11), 5: (107, 5), 10: (58, 3), 15: (40, 2)}
    for k, (epochs, _) in got.items():  # 3 tasks x K demos x 11 (original + 10 copies)
        steps = epochs * math.ceil(3 * k * 11 / 32)
        assert abs(steps - 640) <= math.ceil(3 * k * 11 / 32) / 2, (k, steps)


def test_k_sweep_reaggregates_a_seed_subset_by_the_protocol_rule() -> None:
    sweep = _k_sweep()
    committed = io.read_json(BENCH / "results.json")
    every = sweep.on_seeds(committed, committed["meta"]["seeds"])
    one = sweep.on_seeds(committed, [9871])
    for name, entry in committed["models"].items():
        overall = entry["overall"]["ade_mm"]
        assert math.isclose(every["models"][name]["overall"]["ade_mm"]["mean"], overall["mean"])
        assert math.isclose(every["models"][name]["overall"]["ade_mm"]["std"], overall["std"])
        by_task = [t["per_seed"]["9871"]["ade_mm"] for t in entry["tasks"].values()]
        assert math.isclose(one["models"][name]["overall"]["ade_mm"]["mean"], np.mean(by_task))


def test_k_sweep_marks_rows_whose_transformer_settings_differ_from_the_committed_run() -> None:
    sweep = _k_sweep()
    committed = io.read_json(BENCH / "results.json")
    entry = {"d_model": 128, "max_epochs": 40, "patience": 40, "attention_dropout": 0.0}

    def run(k: int, **changes: Any) -> dict:
        models = {"tp_transformer": {**entry, **changes}}
        return {"meta": {**committed["meta"], "models": models}, "models": committed["models"]}

    unrecorded = {k: v for k, v in committed["meta"].items() if k != "models"}
    earlier = {"meta": unrecorded, "models": committed["models"]}
    pair = {"tp_transformer_ensemble": {"members": 2, "model": {**entry, "max_epochs": 58}}}
    paired = {"meta": {**committed["meta"], "models": pair}, "models": committed["models"]}
    rows = [(1, run(1, max_epochs=320, patience=320)), (2, run(2, d_model=64)), (5, earlier)]

    # ensembles that differ only in their members' overrides (a row run before a member was
    # distilled, against the committed run with it)
    def ensemble(overrides: list[dict]) -> dict:
        trio = {"members": 3, "model": entry, "member_overrides": overrides}
        models = {"tp_transformer_ensemble": trio}
        return {"meta": {**committed["meta"], "models": models}, "models": committed["models"]}

    mixed = [{}, {"hidden_orientation_types": ["bolt"]}]
    rendered = sweep.render(
        [(1, ensemble(mixed)), (15, ensemble([*mixed, {"distill": {"weight": 0.5}}]))], 40
    )
    assert f"| differ: member_overrides={mixed} |" in rendered
    text = sweep.render([*rows, (10, paired), (15, run(15))], 40)
    table = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if "|" in line}
    assert table["1"].endswith("| same |")  # the epochs are what the sweep scales
    assert table["2"].endswith("| differ: d_model=64 |")
    assert table["5"].endswith("| not recorded |")
    assert table["10"].endswith("| differ: entry=tp_transformer_ensemble, members=2 |")
    assert table["15"].endswith("| same |")
    choice = {"tp_transformer_ensemble": {"9871": 1.0, "9872": 0.5}}
    chosen = {
        "meta": {**committed["meta"], "hull_position_residual": choice},
        "models": committed["models"],
    }
    text = sweep.render([(2, chosen), (15, committed)], 40)
    assert "per seed (1: the positions as predicted): K=2: 1 / 0.5" in text
