"""The analysis pipeline, one function per step, called by run, study and replay alike.

exploration (the engine) -> empirical MDP (``control.estimate_empirical_mdp``) -> plans
(unmasked eq:LPPrim, masked eq:ECCMLog1 at a budget) -> log det F in every form
(``control.fisher.FORMS``) -> the adversary's estimate and errors -> predicted vs realised
closed loop; and the tracks scored against truth (:mod:`~sim.analysis.truth`, OSPA/GOSPA
per epoch, figures in :mod:`~sim.analysis.ground_plots`). :mod:`~sim.analysis.run` strings
the steps together for ``mfrsim run``; :mod:`~sim.analysis.stap` and
:mod:`~sim.analysis.stap_plots` are the STAP plots of a ring (SINR loss against Doppler,
angle-Doppler spectrum) of ``mfrsim stap`` and ``mfrsim run``.
"""

from sim.analysis.run import RunResults as RunResults
from sim.analysis.run import load_run as load_run
from sim.analysis.run import run_scenario as run_scenario
from sim.analysis.stap import StapView as StapView
from sim.analysis.stap import sinr_loss_curves as sinr_loss_curves
from sim.analysis.stap import stap_view as stap_view
from sim.analysis.stap_plots import write_stap as write_stap
from sim.analysis.truth import GroundHistory as GroundHistory
from sim.analysis.truth import TruthScoring as TruthScoring
from sim.analysis.truth import score_tracks as score_tracks
