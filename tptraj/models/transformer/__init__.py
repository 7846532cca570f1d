"""The TP-Transformer (thesis §3.4): `configuration` (token layout, sizes), `modeling` (the
network), `policy` (the registered TrajectoryModel: loss, training, inference)."""

from tptraj.models.transformer.configuration import NetworkConfig, Vocabulary
from tptraj.models.transformer.modeling import TPTransformerNet, count_parameters
from tptraj.models.transformer.policy import TPTransformer

__all__ = ["NetworkConfig", "TPTransformer", "TPTransformerNet", "Vocabulary", "count_parameters"]
