"""Simulation layer: scenarios, the multi-timescale engine, the MCAP log, replay, studies, CLI.

`sim` is the only package that imports the others (DESIGN §1): it reads TOML scenarios into
the layers' frozen dataclasses and translates between them.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mfrsim")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+local"
