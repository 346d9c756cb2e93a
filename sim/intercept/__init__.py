"""The listening adversary (issue 19, docs/intercept.md): an intercept receiver on the
engine's epochs (:mod:`sim.intercept.receiver`, physics in :mod:`physical.intercept`), its
mode classifier and state view (:mod:`sim.intercept.classify`), their training on labelled
emissions and the EM estimate of the plan in ``mfrsim run`` (:mod:`sim.intercept.listener`),
its MCAP topics (:mod:`sim.intercept.topics`) and its replay (:mod:`sim.intercept.replay`).
"""

from sim.intercept.classify import ModeClassifier as ModeClassifier
from sim.intercept.classify import StateView as StateView
from sim.intercept.listener import InterceptObserver as InterceptObserver
from sim.intercept.listener import ListenerTraining as ListenerTraining
from sim.intercept.listener import listen as listen
from sim.intercept.listener import listener_rng as listener_rng
from sim.intercept.listener import listener_rngs as listener_rngs
from sim.intercept.listener import make_interceptor as make_interceptor
from sim.intercept.listener import observed_sequence as observed_sequence
from sim.intercept.listener import train_listener as train_listener
from sim.intercept.receiver import FEATURES as FEATURES
from sim.intercept.receiver import EpochIntercepts as EpochIntercepts
from sim.intercept.receiver import Interceptor as Interceptor
from sim.intercept.topics import LISTENER_TOPICS as LISTENER_TOPICS
