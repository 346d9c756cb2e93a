"""Control layer: the MDP, the LP sensing plan, the adversary's Fisher information, masking.

Implements the paper's Sec. "Fisher Information for a Markov Decision Process" and
"Minimizing Fisher Information to Mask Sensing Plan" (DESIGN §5). Conventions
(pymdptoolbox): P (U, X, X) with P[u, i, j] = P_ij(u); c (X, U); occupation measure pi (X, U).
"""

from . import fisher as fisher
from .mdp import MDP as MDP
from .mdp import random_mdp as random_mdp
