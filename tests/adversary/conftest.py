"""Fixtures: a small interior MDP and plan (every P and mu entry > 0, so every FIM exists)."""

import numpy as np
import pytest

from control import random_mdp


@pytest.fixture
def small_mdp():
    return random_mdp(3, 2, np.random.default_rng(5), concentration=3.0)


@pytest.fixture
def small_policy():
    return np.array([[0.3, 0.7], [0.6, 0.4], [0.5, 0.5]])
