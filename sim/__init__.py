"""Simulation layer: scenarios, the multi-timescale engine, the MCAP log, replay, studies, CLI.

`sim` is the only package that imports the others (DESIGN §1): it reads TOML scenarios into
the layers' frozen dataclasses and translates between them. One folder per role:

=================  ==========================================================================
``scenario/``      field specs, sections, TOML I/O, ``--set`` overrides, generated key docs
``engine/``        the moving scene, dwells, epochs, the :class:`~sim.engine.Engine`
``analysis/``      the one pipeline: exploration -> empirical MDP -> plans -> log det F ->
                   adversary -> predicted vs realised closed loop (run, study, replay)
``log/``           MCAP schemas and their registry, recorder, reader
``replay/``        ``mfrsim replay``: a run rebuilt from its log
``study/``         parameter studies: spec, point registry, executors, report
``paper/``         ``mfrsim paper``: the paper's Sec. V
``cli/``           the ``mfrsim`` command
``errors.py``      user-facing errors and exit codes
``jsonio.py``      the one JSON policy of every result file
=================  ==========================================================================
"""

import os

# One BLAS thread unless the caller chose otherwise: the engine's matrices are small
# (NM <= 128), and on a shared 2-core machine OpenBLAS's spinning worker threads doubled the
# CPU time of `mfrsim run` (user 35 s vs 17 s; docs/engine.md). Only effective when numpy
# is imported after sim (as by the mfrsim command).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from importlib.metadata import PackageNotFoundError, version  # noqa: E402

try:
    __version__ = version("mfrsim")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+local"

from sim.analysis import RunResults as RunResults  # noqa: E402
from sim.analysis import load_run as load_run  # noqa: E402
from sim.errors import ReplayError as ReplayError  # noqa: E402
from sim.errors import StudyFileError as StudyFileError  # noqa: E402
from sim.log import Recorder as Recorder  # noqa: E402
from sim.log import RunLog as RunLog  # noqa: E402
from sim.log import SchemaRegistry as SchemaRegistry  # noqa: E402
from sim.log import TopicSchema as TopicSchema  # noqa: E402
from sim.log import default_registry as default_registry  # noqa: E402
from sim.log import load_log as load_log  # noqa: E402
from sim.replay import ReplayResult as ReplayResult  # noqa: E402
from sim.replay import replay_file as replay_file  # noqa: E402
from sim.replay import replay_log as replay_log  # noqa: E402
from sim.scenario import ConfigError as ConfigError  # noqa: E402
from sim.scenario import Scenario as Scenario  # noqa: E402
from sim.scenario import add_scenario_arguments as add_scenario_arguments  # noqa: E402
from sim.scenario import load_scenario as load_scenario  # noqa: E402
from sim.scenario import scenario_from_args as scenario_from_args  # noqa: E402
from sim.scenario import scenario_to_toml as scenario_to_toml  # noqa: E402
from sim.study import StudyResult as StudyResult  # noqa: E402
from sim.study import StudySpec as StudySpec  # noqa: E402
from sim.study import load_study as load_study  # noqa: E402
from sim.study import run_study as run_study  # noqa: E402
