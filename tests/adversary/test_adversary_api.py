"""Every public adversary function documents each of its parameters (python-control style)."""

import inspect

import adversary as adv

PUBLIC = [getattr(adv, name) for name in dir(adv) if not name.startswith("_")]


def test_every_public_parameter_is_documented():
    missing = []
    for obj in PUBLIC:
        if not inspect.isfunction(obj):
            continue
        doc = inspect.getdoc(obj) or ""
        for name in inspect.signature(obj).parameters:
            if name not in doc:
                missing.append(f"{obj.__name__}({name})")
    assert not missing, missing


def test_issue_public_names_exist():
    for name in (
        "sample_trajectory",
        "observe",
        "estimate_mle",
        "estimate_bayes",
        "estimation_error",
        "crb_comparison",
    ):
        assert callable(getattr(adv, name))
