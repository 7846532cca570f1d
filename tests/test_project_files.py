"""The shipped params.yaml / dvc.yaml are consistent with the schemas and the stage modules."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest
import yaml

from schemas.params import SECTIONS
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


def test_model_entries_validate_with_their_config() -> None:
    from tptraj.models.protocol import get_model_class

    models = read_params_file(ROOT / "params.yaml")["models"]
    for name, config in models.items():
        get_model_class(name).config_class.model_validate(config or {})


def test_dvc_stage_commands_point_at_modules() -> None:
    text = (ROOT / "dvc.yaml").read_text()
    yaml.safe_load(text)
    modules = set(re.findall(r"python -m ([A-Za-z0-9_.]+)", text))
    assert modules, "dvc.yaml runs no stage module"
    for module in modules:
        assert importlib.util.find_spec(module) is not None, f"dvc.yaml runs missing {module}"
