"""What each study quantity is, for the plots and the docs: its label, its unit, the range it
can take (confidence bands are clipped to it) and whether it spans decades (a log axis).

Names follow :data:`sim.study.measures.COMMON_QUANTITIES` and the point functions'
extras; ``logdet_<form>`` covers every Fisher form of ``control.FISHER_FORMS``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Quantity:
    """label : what it is; unit : in parentheses on the axis ("1" for a pure number);
    lo, hi : the range it can take; log : drawn on a log axis (p-values)."""

    label: str
    unit: str
    lo: float = -math.inf
    hi: float = math.inf
    log: bool = False

    @property
    def axis_label(self) -> str:
        return f"{self.label} ({self.unit})"


_COST = "cost per epoch, eq:Cost"
_TV = "mean TV over rows"
QUANTITIES: dict[str, Quantity] = {
    "plan_cost": Quantity("unmasked plan cost", _COST, 0.0),
    "masked_cost": Quantity("masked plan cost", _COST, 0.0),
    "masked_cost_ratio": Quantity("masked / unmasked cost", "ratio", 0.0),
    "masking_converged": Quantity("masking converged", "fraction of seeds", 0.0, 1.0),
    "adversary_tv_policy": Quantity("adversary's error on \u03bc", _TV, 0.0, 1.0),
    "adversary_tv_P": Quantity("adversary's error on P", _TV, 0.0, 1.0),
    "adversary_tv_A": Quantity("adversary's error on A", _TV, 0.0, 1.0),
    "fit_tv_mean": Quantity("paper-model fit: mean TV to counts", _TV, 0.0, 1.0),
    "fit_tv_max": Quantity("paper-model fit: max TV to counts", "TV", 0.0, 1.0),
    "fit_deviance_per_df": Quantity("paper-model fit: deviance / dof", "1", 0.0),
    "fit_p_value": Quantity("paper-model fit: p-value", "1", 0.0, 1.0, log=True),
    "fit_chi_db": Quantity("paper-model fit: \u03c7", "dB", 0.0),
    "fit_cost_r2": Quantity("paper-model fit: cost R\u00b2", "1", -math.inf, 1.0),
    "fit_K_max": Quantity("paper-model fit: max K_i", "1"),
    "robust_cost_std": Quantity("posterior s.d. of the plan's cost", _COST, 0.0),
    "robust_cost_rel_spread": Quantity("posterior 5-95 % cost spread", "relative", 0.0),
    "robust_logdet_std": Quantity("posterior s.d. of log det F", "nats", 0.0),
    "robust_logdet_q05": Quantity("posterior 5 % quantile of log det F", "nats"),
    "robust_logdet_q95": Quantity("posterior 95 % quantile of log det F", "nats"),
    "min_visits": Quantity("fewest visits of a (state, action)", "epochs", 0.0),
    "reachable_states": Quantity("reachable SINR states", "count", 0.0),
    "sinr_mean_db": Quantity("mean measured SINR", "dB"),
    "true_masked_cost_ratio": Quantity("masked plan on the true P: cost / optimum", "ratio", 0.0),
    "true_plan_cost_ratio": Quantity("unmasked plan on the true P: cost / optimum", "ratio", 0.0),
    "true_logdet": Quantity("log det F on the true P", "nats"),
    "logdet_bias": Quantity("log det F: estimated - true", "nats"),
    "crb_tv_policy": Quantity("CRB-implied error on \u03bc at N", _TV, 0.0, 1.0),
    "crb_tv_P": Quantity("CRB-implied error on P at N", _TV, 0.0, 1.0),
    "entropy_rate": Quantity("entropy rate of the observed chain", "nats/epoch", 0.0),
    "fisher_states": Quantity("states of the Fisher matrix", "count", 0.0),
    "smi_loss_mean": Quantity("mean SMI loss SINR/SINR_opt", "ratio", 0.0, 1.0),
    "smi_loss_rmb": Quantity("RMB mean SMI loss (K+2-NM)/(K+1)", "ratio", 0.0, 1.0),
    "smi_loss_gap": Quantity("SMI loss: measured - RMB", "ratio"),
    "jammer_beam_sinr_db": Quantity("SINR of targets in the jammer's beam", "dB"),
    "jammer_beam_dwells": Quantity("target looks in the jammer's beam", "count", 0.0),
    "y": Quantity("synthetic y", "1"),
    "w": Quantity("synthetic w", "1"),
}


def quantity(name: str) -> Quantity:
    """The description of ``name``; unknown names get their own name and no unit."""
    if name in QUANTITIES:
        return QUANTITIES[name]
    if name.startswith("logdet_"):
        return Quantity(f"log det F, form {name[len('logdet_') :]}", "nats")
    if name.startswith("info_per_param_"):
        form = name[len("info_per_param_") :]
        return Quantity(f"log det F / dim F, form {form}", "nats per parameter")
    return Quantity(name, "as reported")


# the listener point's (sim/study/listener_point.py, issue 19)
QUANTITIES.update(
    {
        "listener_intercept_fraction": Quantity(
            "epochs intercepted (training)", "fraction", 0.0, 1.0
        ),
        "listener_mode_accuracy": Quantity("listener's mode read right", "fraction", 0.0, 1.0),
        "listener_state_accuracy": Quantity(
            "listener's own state view right", "fraction", 0.0, 1.0
        ),
        "listener_logdet_mu": Quantity("listener: log det F about \u03bc", "nats"),
        "label_logdet_mu": Quantity("label adversary: log det F about \u03bc", "nats"),
        "listener_info_loss": Quantity("information lost by listening", "nats", 0.0),
        "listener_info_share": Quantity(
            "listener's share of the label information", "geometric mean", 0.0, 1.0
        ),
        "listener_tv_policy": Quantity("listener's error on \u03bc", _TV, 0.0, 1.0),
        "listener_tv_P": Quantity("listener's error on P", _TV, 0.0, 1.0),
        "label_tv_policy": Quantity("label adversary's error on \u03bc", _TV, 0.0, 1.0),
        "label_tv_P": Quantity("label adversary's error on P", _TV, 0.0, 1.0),
        "prior_tv_policy": Quantity("prior mean's error on \u03bc", _TV, 0.0, 1.0),
    }
)
