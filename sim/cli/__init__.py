"""The ``mfrsim`` command line (DESIGN §8): one module per subcommand.

:mod:`sim.cli.main` builds the parser and maps errors to exit codes (:mod:`sim.errors`); each
subcommand module (``plan``, ``mask``, ``validate``, ``study``, ``run``, ``paper``,
``replay``) exposes ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int`` and is the
only place that prints. The work itself lives in the role packages
(:mod:`sim.analysis`, :mod:`sim.replay`, :mod:`sim.study`, :mod:`sim.paper`).
"""

from sim.cli.main import COMMANDS as COMMANDS
from sim.cli.main import build_parser as build_parser
from sim.cli.main import main as main
from sim.errors import EXIT_BAD_INPUT as EXIT_BAD_INPUT
from sim.errors import EXIT_FAILED as EXIT_FAILED
from sim.errors import EXIT_OK as EXIT_OK
from sim.errors import InputError as InputError
