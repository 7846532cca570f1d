"""Which module defines each registered model. `protocol.get_model_class(name)` imports that
module alone, so a stage that fits a baseline does not pay for importing torch (~2 s);
`import_all()` imports every model module (each decorates its class with
`tptraj.models.protocol.register`)."""

import importlib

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


def import_all() -> None:
    for module in sorted(set(MODULES.values())):
        importlib.import_module(module)
