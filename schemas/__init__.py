"""Pydantic models: the single source of truth for every artifact and params section."""

from schemas.contract import ArtifactRow, ContractError, arrow_schema, validate_frame
from schemas.demos import IndexRow, SceneRow, TrajectoryRow

__all__ = [
    "ArtifactRow",
    "ContractError",
    "IndexRow",
    "SceneRow",
    "TrajectoryRow",
    "arrow_schema",
    "validate_frame",
]
