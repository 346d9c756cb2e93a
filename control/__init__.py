"""Control layer: the MDP, the LP sensing plan, the adversary's Fisher information, masking.

Implements the paper's Sec. "Fisher Information for a Markov Decision Process" and
"Minimizing Fisher Information to Mask Sensing Plan" (DESIGN §5). Conventions
(pymdptoolbox): P (U, X, X) with P[u, i, j] = P_ij(u); c (X, U); occupation measure pi (X, U).
"""

from . import fisher as fisher
from .fisher import canonical_form as canonical_form
from .fisher import logdet_table as logdet_table
from .fit import CostFit as CostFit
from .fit import PaperModelFit as PaperModelFit
from .fit import TransitionFit as TransitionFit
from .fit import fit_costs as fit_costs
from .fit import fit_paper_model as fit_paper_model
from .fit import fit_transitions as fit_transitions
from .masking import CostMaskingResult as CostMaskingResult
from .masking import FisherTerm as FisherTerm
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
from .masking import mask_transitions as mask_transitions
from .masking import masking_front as masking_front
from .masking import masking_multistart as masking_multistart
from .masking import max_entropy_plan as max_entropy_plan
from .masking import transition_perturbation as transition_perturbation
from .mdp import MDP as MDP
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
from .plan import relative_value_iteration as relative_value_iteration
from .plan import solve_plan as solve_plan
from .plan import stationary_occupation as stationary_occupation

#: The registry of Fisher forms (name -> (form, block)), :data:`control.fisher.FORMS`.
FISHER_FORMS = fisher.FORMS
