"""The multi-timescale engine (DESIGN §2): moving scene, dwells, epochs.

- :mod:`~sim.engine.scene`: :class:`MovingScene`, the truth that evolves between epochs
  (targets, platform, jammer on/off) -- not to be confused with :class:`physical.Scene`,
  the static geometry one CPI sees;
- :mod:`~sim.engine.radar`: the radar and its modes (the actions);
- :mod:`~sim.engine.targets`: the targets' geometry from the array and their returns;
- :mod:`~sim.engine.dwell`: one CPI on one look (fast timescale), through ``physical``;
- :mod:`~sim.engine.epoch`: one decision epoch of dwells and track updates (intermediate),
  with its settings and results in :mod:`~sim.engine.epoch_types` and the detections'
  measurement model in :mod:`~sim.engine.measurement`;
- :mod:`~sim.engine.engine`: :class:`Engine`, one scenario and seed, with one verb per
  phase (``warm_up``, ``explore``, ``closed_loop``) around ``step`` (slow timescale).
"""

from sim.engine.engine import SUBSYSTEMS as SUBSYSTEMS
from sim.engine.engine import Engine as Engine
from sim.engine.engine import EpochRecord as EpochRecord
from sim.engine.engine import resolve_background as resolve_background
from sim.engine.epoch_types import EpochConfig as EpochConfig
from sim.engine.epoch_types import EpochResult as EpochResult
from sim.engine.epoch_types import Truth as Truth
from sim.engine.scene import MovingScene as MovingScene
