"""Perception: readers for the lab's raw files (DLC CSV, calibration, NDI), triangulation and
template fitting (formats.md §§1-5)."""
