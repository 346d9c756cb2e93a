"""Adversary: estimates the radar's plan and transition logic from observed trajectories.

DESIGN §6; paper Sec. "Fisher Information for an MDP" (eq:AugTrans, eq:MLE, eq:CLT,
eq:CRB) and Sec. "Masking of Transition Logic" (Fig. "Comparison").

The adversary observes y_k = (x_k, u_k), k = 0..n (:class:`Trajectory`), either sampled
from an MDP and plan (:func:`sample_trajectory`) or supplied (e.g. replayed from an MCAP),
possibly misread through a :class:`Confusion` (:func:`observe`). From it:

* :func:`estimate_mle` — count MLE of the augmented chain A, of P_ij(u) and of mu(u|j);
* :func:`estimate_bayes` — Dirichlet posterior means and credible intervals;
  :func:`fit_dirichlet_concentration` — the prior's alpha by type-II maximum likelihood
  (both on :func:`control.dirichlet_posterior` and :func:`control.fit_dirichlet_concentration`,
  re-exported here);
* :func:`estimate_em` — EM with a known confusion matrix (the count MLE on misread labels
  is biased);
* :func:`estimate_em_joint` — EM (L-BFGS or SQUAREM accelerated) with the state confusion
  estimated jointly and the action confusion known (it is not identifiable from the
  sequence: :mod:`adversary.em_joint`);
* :func:`estimation_error` — total variation per row, summed, and the paper's l1 sum, with
  unvisited rows scored as "uniform" or "exclude" and always counted;
* :func:`crb_comparison`, :func:`error_curve` — N*Cov against F^{-1} of
  :func:`control.fisher.fim` and error against sample size with the CRB prediction.

See docs/adversary.md.
"""

# the Dirichlet maths is the controller's (control.dirichlet); these names stay as aliases
from control import ConcentrationFit as ConcentrationFit
from control import dirichlet_log_marginal as dirichlet_log_marginal
from control import fit_dirichlet_concentration as fit_dirichlet_concentration

# the listening adversary's closed-form Fisher information is the controller's (control
# imports no other package, and masking needs it); re-exported here
from control import intercept_fim as intercept_fim
from control import intercept_logdet as intercept_logdet

from .crb import PREDICTION_MIN_VISITS as PREDICTION_MIN_VISITS
from .crb import CRBComparison as CRBComparison
from .crb import ErrorCurve as ErrorCurve
from .crb import crb_comparison as crb_comparison
from .crb import crb_tv_mean as crb_tv_mean
from .crb import error_curve as error_curve
from .crb import parameter_vector as parameter_vector
from .em import estimate_em as estimate_em
from .em_joint import JointEstimate as JointEstimate
from .em_joint import estimate_em_joint as estimate_em_joint
from .em_joint import hmm_log_likelihood as hmm_log_likelihood
from .error import ComponentError as ComponentError
from .error import ErrorReport as ErrorReport
from .error import TrueModel as TrueModel
from .error import estimation_error as estimation_error
from .estimate import DirichletPrior as DirichletPrior
from .estimate import Estimate as Estimate
from .estimate import estimate_bayes as estimate_bayes
from .estimate import estimate_from_counts as estimate_from_counts
from .estimate import estimate_mle as estimate_mle
from .estimate import transition_counts as transition_counts
from .hmm_fisher import ObservedFIM as ObservedFIM
from .hmm_fisher import observed_fim as observed_fim
from .hmm_fisher import observed_score as observed_score
from .trajectory import Confusion as Confusion
from .trajectory import Trajectory as Trajectory
from .trajectory import observe as observe
from .trajectory import sample_trajectory as sample_trajectory
