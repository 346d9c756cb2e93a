"""Scenarios: TOML files -> validated frozen dataclasses (DESIGN §8).

- :mod:`~sim.scenario.fields`: the field specs (unit, default, range, rule) and the
  validating builder; every problem of a file is reported at once (:class:`ConfigError`).
- :mod:`~sim.scenario.radar`, :mod:`~sim.scenario.environment`,
  :mod:`~sim.scenario.targets`: the physics sections (platform and radar; clutter, terrain
  regions, jammers; trajectories), each with ``to_config()`` into the layer's own dataclass
  where the layer has one (:mod:`~sim.scenario.sections` imports them all at once).
- :mod:`~sim.scenario.model`: the control, adversary and run sections.
- :mod:`~sim.scenario.scenario`: the :class:`Scenario` with its cross-section rules.
- :mod:`~sim.scenario.io`: TOML reading, ``--set`` overrides, ``--seed``, TOML writing.
- :mod:`~sim.scenario.docs`: ``python -m sim.scenario.docs`` writes docs/scenarios.md and
  scenarios/default.toml from the specs.
"""

from sim.scenario.fields import ConfigError as ConfigError
from sim.scenario.fields import Issue as Issue
from sim.scenario.fields import units as units
from sim.scenario.io import add_scenario_arguments as add_scenario_arguments
from sim.scenario.io import load_scenario as load_scenario
from sim.scenario.io import scenario_from_args as scenario_from_args
from sim.scenario.io import scenario_from_dict as scenario_from_dict
from sim.scenario.io import scenario_to_toml as scenario_to_toml
from sim.scenario.scenario import Scenario as Scenario
