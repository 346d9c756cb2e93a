"""Simulation layer: scenarios, the multi-timescale engine, the MCAP log, replay, studies, CLI.

`sim` is the only package that imports the others (DESIGN §1): it reads TOML scenarios into
the layers' frozen dataclasses and translates between them.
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

from .fieldspec import ConfigError as ConfigError
from .mcapload import RunLog as RunLog
from .mcapload import load_log as load_log
from .mcaplog import Recorder as Recorder
from .mcapschemas import SchemaRegistry as SchemaRegistry
from .mcapschemas import TopicSchema as TopicSchema
from .mcapschemas import default_registry as default_registry
from .replay import ReplayResult as ReplayResult
from .replay import replay_file as replay_file
from .replay import replay_log as replay_log
from .replay_io import ReplayError as ReplayError
from .run import RunResults as RunResults
from .run import load_run as load_run
from .scenario import Scenario as Scenario
from .scenario_io import add_scenario_arguments as add_scenario_arguments
from .scenario_io import load_scenario as load_scenario
from .scenario_io import scenario_from_args as scenario_from_args
from .scenario_io import scenario_to_toml as scenario_to_toml
from .study import StudyResult as StudyResult
from .study import run_study as run_study
from .study_spec import StudyFileError as StudyFileError
from .study_spec import StudySpec as StudySpec
from .study_spec import load_study as load_study
