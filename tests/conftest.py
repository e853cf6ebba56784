"""Shared fixtures: a tiny Walker constellation and a seeded random generator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dyncrb.constellation import Constellation, WalkerShell


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator (tests never touch numpy's global state)."""
    return np.random.default_rng(20221)


@pytest.fixture
def tiny_walker() -> Constellation:
    """A 4-plane x 5-satellite Walker 20/4/1 shell at 550 km, 53 deg."""
    return Constellation([WalkerShell(4, 5, 1, 550e3, math.radians(53.0))])


@pytest.fixture
def starlink() -> Constellation:
    """Starlink Phase 1 as in the paper: 72 x 22, F = 1, 550 km, 53 deg."""
    return Constellation([WalkerShell(72, 22, 1, 550e3, math.radians(53.0))])
