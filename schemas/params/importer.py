"""Params section `import_poses`: bring a pose-level dataset into scenes/trajectories/index.

Two formats share one stage: `pose_level` (the documented CSV/Parquet layout, see
benchmarks/assembly/README.md § "Pose-level import format") and `assembly` (the converted
TP-Transformer-assembly dataset in `../shared/data/assembly`).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from schemas.params.base import ParamsSection


class AssemblyImportParams(ParamsSection):
    """Which upstream split manifest and seed define the demos and their split."""

    # a key of splits.json -> files (canonical: n1_v3t3, n2_v3t3, n5_v3t3, n10_v3t3, n15_v3t3)
    manifest: str = Field(default="n15_v3t3", min_length=1)
    seed: int = 9871
    # "<task>/<individual>" objects left out of the scenes (the README's unreliable
    # action_1 bin pose: 40-560 mm away from the same recording's other captures)
    drop_objects: tuple[str, ...] = ("action_1/bin1",)
    # object types whose camera orientation is declared unknown (written as identity,
    # has_orientation = false); positions are kept
    position_only_types: tuple[str, ...] = ()
    # pad every demo to its task's upstream length (demos.upstream_padded_len) by repeating
    # the last pose: the protocol scores padded trajectories
    pad_to_upstream_length: bool = True


class ImportPosesParams(ParamsSection):
    """How to read the dataset and what it declares (orientation, units, task)."""

    format: Literal["pose_level", "assembly"] = "pose_level"
    # dataset directory, relative to the PROJECT root (the folder with pyproject.toml),
    # whatever directory the stage runs in
    source: str = Field(default="data/poses", min_length=1)
    # written to index.source
    name: str = Field(default="poses", min_length=1)
    # used for t = step / rate_hz when a trajectories file has no `t` column
    rate_hz: float = Field(default=12.5, gt=0)
    length_unit: Literal["mm", "m"] = "mm"
    # position-only data is declared here, never encoded as NaN: false means the files have
    # no quaternion columns (or they are ignored) and identity is written, has_orientation=false
    gripper_orientation: bool = True
    object_orientation: bool = True
    # the task of every demo when the dataset has no demos file
    task: str | None = None
    assembly: AssemblyImportParams = AssemblyImportParams()
