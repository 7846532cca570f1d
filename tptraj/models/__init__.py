"""Trajectory models behind one estimator protocol (see protocol.py)."""
