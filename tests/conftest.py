"""Shared fixtures. Tests that run DVC make their own temporary git repos."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("DVC_NO_ANALYTICS", "1")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
