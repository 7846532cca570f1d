"""tptraj: learn a gripper trajectory from a few demonstrations (TP-Transformer and baselines)."""

__version__ = "0.1.0"
