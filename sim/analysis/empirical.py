"""Moved to :mod:`control` (issue 15): the state grid, C_rho, the empirical MDP and the
Markov-order test are the control layer's (``control.empirical``, ``control.markov``).
This shim keeps the old import path until its callers import from ``control``; the
scenario's prior is :attr:`sim.scenario.model.ControlSection.prior_alpha`."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from control import EmpiricalMDP as EmpiricalMDP
from control import MarkovTest as MarkovTest
from control import StateGrid as StateGrid
from control import c_rho as c_rho
from control import estimate_empirical_mdp as estimate_empirical_mdp
from control import markov_order_test as markov_order_test
from control import reachable_bins as reachable_bins

if TYPE_CHECKING:
    from sim.scenario.model import ControlSection


def prior_alpha(control_section: ControlSection) -> float | Literal["fitted"]:
    """``control_section.prior_alpha`` (kept for the callers of the old path)."""
    return control_section.prior_alpha
