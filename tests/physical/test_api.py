"""The physical layer's public face: every re-exported name is documented."""

import inspect

import physical


def test_every_public_name_has_a_docstring():
    public = [n for n in dir(physical) if not n.startswith("_")]
    issue_names = {"steering_vector", "clutter_covariance", "jammer_covariance", "optimal_sinr",
                   "adaptive_sinr", "sample_covariance", "anmf", "lr_anmf", "kelly_glrt", "amf",
                   "detection_threshold", "simulate_cpi", "process_cpi", "target_sinr"}  # fmt: skip
    assert issue_names <= set(public)
    for name in public:
        obj = getattr(physical, name)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__ and len(obj.__doc__.strip()) > 20, name


def test_detector_registry_maps_scenario_names_to_functions():
    assert physical.DETECTORS["lr-anmf"] is physical.lr_anmf
    assert set(physical.DETECTORS) == {"anmf", "amf", "kelly", "lr-anmf"}
