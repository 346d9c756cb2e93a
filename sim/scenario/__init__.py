"""Scenarios: TOML files -> validated frozen dataclasses (DESIGN §8).

- :mod:`~sim.scenario.fields`: the field specs (unit, default, range, rule) and the
  validating builder; every problem of a file is reported at once (:class:`ConfigError`).
- :mod:`~sim.scenario.sections`: the physics sections (platform, radar, environment,
  targets), each with ``to_config()`` into the layer's own dataclass.
- :mod:`~sim.scenario.model`: the control, adversary and run sections and the
  :class:`Scenario` with its cross-section rules.
- :mod:`~sim.scenario.io`: TOML reading, ``--set`` overrides, ``--seed``, TOML writing.
- :mod:`~sim.scenario.docs`: ``python -m sim.scenario.docs`` writes docs/scenarios.md and
  scenarios/default.toml from the specs.
"""

from sim.scenario.fields import ConfigError as ConfigError
from sim.scenario.fields import Issue as Issue
from sim.scenario.io import add_scenario_arguments as add_scenario_arguments
from sim.scenario.io import load_scenario as load_scenario
from sim.scenario.io import scenario_from_args as scenario_from_args
from sim.scenario.io import scenario_from_dict as scenario_from_dict
from sim.scenario.io import scenario_to_toml as scenario_to_toml
from sim.scenario.model import Scenario as Scenario
