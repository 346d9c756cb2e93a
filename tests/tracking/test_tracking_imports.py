"""tracking imports no other project package, and re-exports its public names."""

import ast
import inspect
from pathlib import Path

import tracking

PKG = Path(tracking.__file__).resolve().parent
OTHERS = {"physical", "control", "adversary", "sim"}


def test_tracking_imports_no_other_project_package():
    for path in PKG.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            assert not {n.split(".")[0] for n in names} & OTHERS, (path.name, names)


def test_public_names_of_the_issue_are_exported():
    for name in (
        "Measurement",
        "measurement_from_detection",
        "Tracker",
        "Track",
        "nees",
        "nis",
        "ospa",
        "gospa",
    ):
        assert hasattr(tracking, name), name


def test_every_parameter_of_the_configuration_surface_is_documented():
    # python-control style: each constructor field / function parameter a user sets is named
    # in the docstring of its class or function
    surface = [
        tracking.Measurement,
        tracking.measurement_from_detection,
        tracking.Tracker,
        tracking.Track,
        tracking.TrackManagement,
        tracking.MeasurementInitiator,
        tracking.TargetClass,
        tracking.GNNAssociator,
        tracking.ospa,
        tracking.gospa,
        tracking.track_quality,
    ]
    missing = []
    for obj in surface:
        doc = inspect.getdoc(obj) or ""
        for name in inspect.signature(obj).parameters:
            if name not in doc:
                missing.append(f"{obj.__name__}({name})")
    assert not missing, missing
