"""The analysis pipeline, one function per step, called by run, study and replay alike.

exploration (the engine) -> empirical MDP (``control.estimate_empirical_mdp``) -> plans
(unmasked eq:LPPrim, masked eq:ECCMLog1 at a budget) -> log det F in every form
(``control.fisher.FORMS``) -> the adversary's estimate and errors -> predicted vs realised
closed loop; and the tracks scored against truth (:mod:`~sim.analysis.truth`, OSPA/GOSPA
per epoch, figures in :mod:`~sim.analysis.ground_plots`). :mod:`~sim.analysis.run` strings
the steps together for ``mfrsim run``.
"""

from sim.analysis.run import RunResults as RunResults
from sim.analysis.run import load_run as load_run
from sim.analysis.run import run_scenario as run_scenario
from sim.analysis.truth import GroundHistory as GroundHistory
from sim.analysis.truth import TruthScoring as TruthScoring
from sim.analysis.truth import score_tracks as score_tracks
