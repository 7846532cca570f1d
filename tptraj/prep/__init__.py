"""Preprocessing: outlier filter, DTW alignment, normalisation, augmentation (thesis §3.3)."""
