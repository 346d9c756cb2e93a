"""Fit the paper's parametric model (eq:Cost, eq:TransProb) to an MDP (DESIGN §5).

The bridge from physics to the paper's parameters: given an empirical MDP (transition
counts per action and measured costs), find the K_i, t_u, C_u and chi that make the paper's
model closest to it, and say how close that is.

- :mod:`.transitions`: eq:TransProb by maximum likelihood on the counts (rank-one
  theta = K t^T, Newton), with deviance tests and per-row total variation;
- :mod:`.costs`: eq:Cost by weighted least squares (C_u in closed form, chi by a 1-D search);
- :mod:`.paper_model`: both at once (:func:`fit_paper_model`) and their JSON summary;
- :mod:`.jsonable`: the results as JSON values, arrays with their shapes.
"""

from .costs import CostFit as CostFit
from .costs import fit_costs as fit_costs
from .paper_model import PaperModelFit as PaperModelFit
from .paper_model import fit_paper_model as fit_paper_model
from .transitions import TransitionFit as TransitionFit
from .transitions import fit_transitions as fit_transitions
