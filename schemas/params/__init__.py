"""Params sections: one pydantic model per section of params.yaml (unknown keys are errors).

Each stage module lives in its own file here; `SECTIONS` maps section name -> model, so a
whole params.yaml can be checked at once (tests do this for every shipped params file).
"""

from schemas.params.base import ParamsSection, PathsParams, SceneParams

SECTIONS: dict[str, type[ParamsSection]] = {
    "paths": PathsParams,
    "scene": SceneParams,
}

__all__ = ["SECTIONS", "ParamsSection", "PathsParams", "SceneParams"]
