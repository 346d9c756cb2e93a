r"""Masking the sensing plan: minimise the adversary's Fisher information (paper Sec.
"Minimizing Fisher Information to Mask Sensing Plan", DESIGN §5 "Masking problems").

Every objective is, with P fixed, a difference of convex functions of the occupation
measure pi (X, U): L(pi) = a sum_j log pi_X(j) + b sum log pi(i,u) + kappa, with (a, b,
kappa) from the Fisher form (:data:`control.fisher.FORMS`; well posed for masking:
"exact", "paper", "structured_mu").

=======================  =====================================================================
module                   what it implements
=======================  =====================================================================
:mod:`.problem`          eq:ECCMLog1, total-cost perturbation: :class:`MaskingProblem` solved
                         by budget (min L s.t. c0 . pi <= (1 + b) c0 . pi0, gamma reported) or
                         by gamma; :func:`mask_budget`, :func:`mask_gamma`,
                         :func:`masking_front` (the Pareto front, warm-started)
:mod:`.result`           :class:`MaskingResult` and :func:`kkt_residual` (stationarity
                         residual computed afresh at the answer, for every solver)
:mod:`.common`           the DC split of L, the occupation polytope (eq:LPPrim) as matrices,
                         checks of pi0 and of the descent settings
:mod:`.ccp`              the convex–concave procedure (CCP), its steps as cvxpy + Clarabel
                         programs (the "clarabel" route; gamma mode and floors always)
:mod:`.barrier`          the default ("newton") route's CCP steps: barrier Newton for the DC
                         forms, policy iteration on the Lagrangian for the concave form's LPs
:mod:`.polish`           Newton on the KKT equations (dense, or block-structured with an
                         inertia second-order check)
:mod:`.edges`            edge search for a concave L (the paper's form): the minimiser lies
                         on an edge of the polytope between deterministic plans
:mod:`.multistart`       the paper-style baseline: SLSQP from N random starts, best-of-N and
                         the averaged policy reported separately
:mod:`.cost`             eq:ECCMLogCost, Algorithm 1: block coordinate descent over c and pi
:mod:`.transition`       eq:ECCMLogTransition, Algorithm 2: block coordinate descent over P
                         (exponential cone) and pi, with the l1 perturbation penalty
:mod:`.paper_objectives` the three objectives with their Fisher terms as printed
                         (:func:`literal_term`) or as the library's log det
                         (:func:`library_term`)
:mod:`.intercept`        the form "intercept": the listener's closed-form FIM
                         (:mod:`control.intercept_fisher`) by SLSQP at a budget
:mod:`.maxent`           the maximum-entropy baseline (Savas et al. 2020) at the same budget
=======================  =====================================================================
"""

from .cost import CostMaskingResult as CostMaskingResult
from .cost import mask_costs as mask_costs
from .edges import enumerate_edges as enumerate_edges
from .intercept import InterceptMaskingResult as InterceptMaskingResult
from .intercept import mask_intercept as mask_intercept
from .maxent import MaxEntropyResult as MaxEntropyResult
from .maxent import entropy as entropy
from .maxent import max_entropy_plan as max_entropy_plan
from .multistart import MultistartResult as MultistartResult
from .multistart import masking_multistart as masking_multistart
from .paper_objectives import FisherTerm as FisherTerm
from .paper_objectives import ObjectiveValue as ObjectiveValue
from .paper_objectives import eccm_log1 as eccm_log1
from .paper_objectives import eccm_log_cost as eccm_log_cost
from .paper_objectives import eccm_log_transition as eccm_log_transition
from .paper_objectives import library_term as library_term
from .paper_objectives import literal_term as literal_term
from .paper_objectives import transition_perturbation as transition_perturbation
from .problem import MaskingProblem as MaskingProblem
from .problem import mask_budget as mask_budget
from .problem import mask_gamma as mask_gamma
from .problem import masking_front as masking_front
from .result import KKT_TOL as KKT_TOL
from .result import MaskingResult as MaskingResult
from .result import kkt_residual as kkt_residual
from .transition import TransitionMaskingResult as TransitionMaskingResult
from .transition import mask_transitions as mask_transitions
