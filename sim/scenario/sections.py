"""The physics sections of a scenario in one import (the sections were here before they were
split by role): :mod:`~sim.scenario.radar` (platform, array, waveform, processing, modes),
:mod:`~sim.scenario.environment` (clutter, terrain regions, jammers) and
:mod:`~sim.scenario.targets` (trajectories, RCS classes).
"""

from sim.scenario.environment import ClutterRegion as ClutterRegion
from sim.scenario.environment import ClutterSection as ClutterSection
from sim.scenario.environment import EnvironmentSection as EnvironmentSection
from sim.scenario.environment import JammerSection as JammerSection
from sim.scenario.radar import MODE_NAMES as MODE_NAMES
from sim.scenario.radar import SCAN_MODES as SCAN_MODES
from sim.scenario.radar import ArraySection as ArraySection
from sim.scenario.radar import ModeSection as ModeSection
from sim.scenario.radar import ModesSection as ModesSection
from sim.scenario.radar import PlatformSection as PlatformSection
from sim.scenario.radar import ProcessingSection as ProcessingSection
from sim.scenario.radar import RadarSection as RadarSection
from sim.scenario.radar import WaveformSection as WaveformSection
from sim.scenario.targets import RCS_CLASSES as RCS_CLASSES
from sim.scenario.targets import Manoeuvre as Manoeuvre
from sim.scenario.targets import TargetSection as TargetSection
