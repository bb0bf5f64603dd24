"""Shared pytest fixtures; the helper functions and classes live in helpers.py."""

import numpy as np
import pytest


@pytest.fixture
def rng():
    """A seeded random generator, the same in every test."""
    return np.random.default_rng(20200822)
