"""Control layer: the MDP, the sensing plan (policy iteration; LP and RVI cross-checks),
the adversary's Fisher information, masking.

Implements the paper's Sec. "Fisher Information for a Markov Decision Process" and
"Minimizing Fisher Information to Mask Sensing Plan" (DESIGN §5). Conventions
(pymdptoolbox): P (U, X, X) with P[u, i, j] = P_ij(u); c (X, U); occupation measure pi (X, U).

The empirical MDP (the design card's "discretises SINR into states and derives c(i,u) and
P_ij(u) empirically"): :class:`StateGrid`, :func:`c_rho` (eq:Cost), :func:`reachable_bins`
and :func:`estimate_empirical_mdp` -> :class:`EmpiricalMDP` (module ``empirical``), on the
Dirichlet posterior of the counts, :func:`dirichlet_posterior` / :func:`dirichlet_draws`,
with its prior's strength by type-II maximum likelihood, :func:`fit_dirichlet_concentration`
-> :class:`ConcentrationFit` (module ``dirichlet``; ``adversary.estimate_bayes`` uses the
same posterior); :func:`markov_order_test` -> :class:`MarkovTest` (module ``markov``).
"""

from . import fisher as fisher
from .chains import ChainValues as ChainValues
from .chains import closed_classes as closed_classes
from .chains import evaluate_chain as evaluate_chain
from .dirichlet import ConcentrationFit as ConcentrationFit
from .dirichlet import dirichlet_draws as dirichlet_draws
from .dirichlet import dirichlet_log_marginal as dirichlet_log_marginal
from .dirichlet import dirichlet_mean as dirichlet_mean
from .dirichlet import dirichlet_posterior as dirichlet_posterior
from .dirichlet import fit_dirichlet_concentration as fit_dirichlet_concentration
from .empirical import EmpiricalMDP as EmpiricalMDP
from .empirical import StateGrid as StateGrid
from .empirical import c_rho as c_rho
from .empirical import estimate_empirical_mdp as estimate_empirical_mdp
from .empirical import reachable_bins as reachable_bins
from .fisher import canonical_form as canonical_form
from .fisher import logdet_table as logdet_table
from .fit import CostFit as CostFit
from .fit import PaperModelFit as PaperModelFit
from .fit import TransitionFit as TransitionFit
from .fit import fit_costs as fit_costs
from .fit import fit_paper_model as fit_paper_model
from .fit import fit_transitions as fit_transitions
from .intercept_fisher import intercept_fim as intercept_fim
from .intercept_fisher import intercept_logdet as intercept_logdet
from .intercept_fisher import intercept_logdet_grad as intercept_logdet_grad
from .markov import MarkovPower as MarkovPower
from .markov import MarkovTest as MarkovTest
from .markov import bootstrap_p_value as bootstrap_p_value
from .markov import joint_test as joint_test
from .markov import markov_order_test as markov_order_test
from .markov import markov_power as markov_power
from .masking import CostMaskingResult as CostMaskingResult
from .masking import FisherTerm as FisherTerm
from .masking import InterceptMaskingResult as InterceptMaskingResult
from .masking import MaskingProblem as MaskingProblem
from .masking import MaskingResult as MaskingResult
from .masking import MaxEntropyResult as MaxEntropyResult
from .masking import MultistartResult as MultistartResult
from .masking import ObjectiveValue as ObjectiveValue
from .masking import TransitionMaskingResult as TransitionMaskingResult
from .masking import eccm_log1 as eccm_log1
from .masking import eccm_log_cost as eccm_log_cost
from .masking import eccm_log_transition as eccm_log_transition
from .masking import entropy as entropy
from .masking import enumerate_edges as enumerate_edges
from .masking import kkt_residual as kkt_residual
from .masking import library_term as library_term
from .masking import literal_term as literal_term
from .masking import mask_budget as mask_budget
from .masking import mask_costs as mask_costs
from .masking import mask_gamma as mask_gamma
from .masking import mask_intercept as mask_intercept
from .masking import mask_transitions as mask_transitions
from .masking import masking_front as masking_front
from .masking import masking_multistart as masking_multistart
from .masking import max_entropy_plan as max_entropy_plan
from .masking import transition_perturbation as transition_perturbation
from .mdp import MDP as MDP
from .mdp import feature_state_mdp as feature_state_mdp
from .mdp import random_mdp as random_mdp
from .paper import PaperModelConfig as PaperModelConfig
from .paper import paper_cost as paper_cost
from .paper import paper_model as paper_model
from .paper import paper_transitions as paper_transitions
from .plan import PlanLP as PlanLP
from .plan import PlanResult as PlanResult
from .plan import PlanSolverError as PlanSolverError
from .plan import RVIResult as RVIResult
from .plan import evaluate_policy as evaluate_policy
from .plan import policy_iteration as policy_iteration
from .plan import relative_value_iteration as relative_value_iteration
from .plan import solve_plan as solve_plan
from .plan import stationary_occupation as stationary_occupation
from .state_design import Feature as Feature
from .state_design import StateDesign as StateDesign
from .state_design import fixed_state as fixed_state
from .state_design import homogeneity_p as homogeneity_p
from .state_design import lump_states as lump_states
from .state_design import select_state as select_state
from .support_prior import PriorComparison as PriorComparison
from .support_prior import compare_priors as compare_priors
from .support_prior import support_alpha as support_alpha

#: The registry of Fisher forms (name -> (form, block)), :data:`control.fisher.FORMS`.
FISHER_FORMS = fisher.FORMS
