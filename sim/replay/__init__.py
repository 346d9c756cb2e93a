"""``mfrsim replay``: a run rebuilt from its MCAP alone (DESIGN §6-§7, docs/replay.md).

- :mod:`~sim.replay.tables`: the log read once into typed tables (span, epochs, scene);
- :mod:`~sim.replay.analyses`: the empirical MDP, Markov test, plans' log det F and the
  check against the run's summary, through the same pipeline functions as ``mfrsim run``
  (:mod:`sim.analysis`);
- :mod:`~sim.replay.adversary`: the adversary's estimates, its error against N, the
  misreading adversary;
- :mod:`~sim.replay.replay`: :func:`replay_log`, the steps together;
- :mod:`~sim.replay.observe`: the misreading adversary;
- :mod:`~sim.replay.plots`: the replay's PNGs;
- :mod:`~sim.replay.animate`: the animated view (``--animate``: run.gif or run.mp4).
- :mod:`~sim.replay.cpi_map`: the per-range-bin detection map of a full-CPI run.
"""

from sim.errors import ReplayError as ReplayError
from sim.replay.animate import animate_replay as animate_replay
from sim.replay.cpi_map import plot_detection_map as plot_detection_map
from sim.replay.replay import ReplayResult as ReplayResult
from sim.replay.replay import ReplaySettings as ReplaySettings
from sim.replay.replay import replay_file as replay_file
from sim.replay.replay import replay_log as replay_log
from sim.replay.replay import write_summary as write_summary
