"""Which module defines each registered model. `protocol.get_model_class(name)` imports that
module alone, so a stage that fits a baseline does not pay for importing torch (~2 s);
`import_all()` imports every model module (each decorates its class with
`tptraj.models.protocol.register`).

An entry of params `models` configures the registered model of its own name, or, with a
`class` key, the one that names (`ridge_strong: {class: ridge, default_lambda: 10}`): two
configurations of one model then train and are scored side by side, each under its own key."""

import importlib
from collections.abc import Mapping

MODULES: dict[str, str] = {
    "mean": "tptraj.models.reference",
    "frame_mean": "tptraj.models.reference",
    "ridge": "tptraj.models.reference",
    "ridge_select": "tptraj.models.reference",
    "tpgmm": "tptraj.models.tpgmm",
    "kmp": "tptraj.models.kmp",
    "tppromp": "tptraj.models.tppromp",
    "tp_transformer": "tptraj.models.transformer.policy",
    "tp_transformer_ensemble": "tptraj.models.ensemble",
}


CLASS_KEY = "class"


def class_of(key: str, entry: object, source: str = "params.yaml") -> str:
    """The registered model that entry `key` of params `models` (in file `source`) configures:
    its `class`, else the key itself."""
    if isinstance(entry, Mapping) and CLASS_KEY in entry:
        name = entry[CLASS_KEY]
        if not isinstance(name, str) or not name:
            raise ValueError(
                f"{source}: models.{key}.{CLASS_KEY}: expected a registered model's name "
                f"(one of {sorted(MODULES)}), got {name!r}"
            )
        return name
    return str(key)


def classes_of(models: Mapping[str, object] | None, source: str = "params.yaml") -> dict[str, str]:
    """{entry key: registered model} of a params `models` section (None: no section)."""
    if models is not None and not isinstance(models, Mapping):
        raise ValueError(
            f"{source}: params 'models': expected a mapping of model entries, "
            f"got {type(models).__name__}"
        )
    return {str(k): class_of(str(k), entry, source) for k, entry in (models or {}).items()}


def import_all() -> None:
    for module in sorted(set(MODULES.values())):
        importlib.import_module(module)
