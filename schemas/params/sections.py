"""`SECTIONS`: section name -> pydantic model, so a whole params.yaml can be checked at once
(tests do this for every shipped params file, and the benchmark's seed_params.py for each
generated one)."""

from schemas.params.base import ParamsSection, PathsParams, SceneParams
from schemas.params.benchmark import BenchmarkParams
from schemas.params.evaluate import EvaluateParams
from schemas.params.importer import ImportPosesParams
from schemas.params.perception import FitPosesParams, TriangulateParams
from schemas.params.prep import AlignParams, AugmentParams, FilterParams, NormaliseParams
from schemas.params.simulate import SimulateParams
from schemas.params.train import TrainParams

SECTIONS: dict[str, type[ParamsSection]] = {
    "paths": PathsParams,
    "scene": SceneParams,
    "simulate": SimulateParams,
    "import_poses": ImportPosesParams,
    "benchmark": BenchmarkParams,
    "triangulate": TriangulateParams,
    "fit_poses": FitPosesParams,
    "filter": FilterParams,
    "align": AlignParams,
    "normalise": NormaliseParams,
    "augment": AugmentParams,
    "train": TrainParams,
    "evaluate": EvaluateParams,
}
