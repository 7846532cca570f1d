"""Params section `benchmark` (benchmarks/assembly/params.yaml only): the seed matrix.

Every other section of that file is an ordinary stage section; `seed_params.py` copies them
into `runs/<seed>/params.yaml` with the seed and manifest filled into `import_poses.assembly`.
"""

from __future__ import annotations

from pydantic import Field

from schemas.params.base import ParamsSection


class BenchmarkParams(ParamsSection):
    # a manifest of the dataset's splits.json (K = 1, 2, 5, 10, 15: n<K>_v3t3)
    manifest: str = Field(default="n15_v3t3", min_length=1)
    # the manifest's seeds that are run (the canonical manifests have 9871-9875)
    seeds: tuple[int, ...] = Field(default=(9871, 9872, 9873, 9874, 9875), min_length=1)
    # models trained and scored per seed (entries of section `models`)
    models: tuple[str, ...] = Field(
        default=("mean", "ridge", "frame_mean", "tpgmm", "kmp", "tppromp", "tp_transformer"),
        min_length=1,
    )
    # per-seed run folders, relative to benchmarks/assembly; one folder name (the per-seed
    # stages reach the project root as ../../../..)
    runs: str = Field(default="runs", pattern=r"^[A-Za-z0-9_.-]+$")
    results_json: str = Field(default="results.json", min_length=1)
    results_md: str = Field(default="RESULTS.md", min_length=1)
