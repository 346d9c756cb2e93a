r"""The companion topics of a run: the scene and the numbers in Foxglove's own types.

Alongside the ``mfrsim.*`` topics (replay's source), ``mfrsim run`` writes (docs/runlog.md):

* ``/foxglove/tf`` (``foxglove.FrameTransforms``): ``world`` -> ``platform`` (the
  platform's true position) -> ``array`` (rotated by the crab angle: array azimuth phi is
  ground azimuth phi + crab, physical.config);
* ``/foxglove/scene`` (``foxglove.SceneUpdate``, :mod:`sim.log.foxglove_scene`) every
  epoch: the platform, the true targets with 30 s velocity arrows, the confirmed /
  tentative tracks as their 1-sigma position ellipses (the 2-D tracker's (x, y) block of
  ``Track.P``, on the ground) with their last 12 positions as line strips and their ids,
  every dwell's beam as a wedge of its half-power width coloured by mode, the jammers (red
  when on); and every ``run.log_flush_every_epochs`` epochs the static surveillance region
  and terrain regions (lifetime 0: they stay);
* ``/foxglove/angle_doppler`` (``foxglove.RawImage``, ``32FC1``), once at the first epoch
  per action mode: the MVDR angle-Doppler spectrum (:func:`physical.angle_doppler_spectrum`)
  of the interference covariance of the clutter ring at the middle of the surveillance
  region, broadside; columns spatial frequency -0.5..0.5, rows Doppler +0.5 (top) ..
  -0.5, brightness 0..1 = peak - 60 dB .. peak;
* ``/foxglove/cpi`` (``foxglove.RawImage``, ``32FC1``, full-CPI fidelity) every epoch: per
  illuminated (dwell, target) window one row, per range bin under test one column, the
  detector's statistic over twice its threshold (0.5 = the threshold), clipped to 1;
* ``/foxglove/log`` (``foxglove.Log``): the run's start, every plan's solver outcome
  (status, convergence, a masking budget ending at its bound), both Markov tests and every
  result warning (WARNING, or ERROR when it fails the run);
* ``/plot/epoch`` (mfrsim JSON) every epoch: flat numbers and labels for the Plot and State
  Transitions panels (``/plot/epoch.sinr_db``, ``.mode``, ...);
* ``/plot/adversary`` (mfrsim JSON) every closed-loop epoch from the second: the
  adversary's running count MLE (:func:`adversary.estimate_from_counts`) scored by
  :func:`adversary.estimation_error` against the masked plan and the empirical P, the same
  numbers as ``/adversary/estimate`` at the end.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

import adversary
import physical
from sim.log.foxglove import (
    WellKnownTopic,
    log_message,
    quat_z,
    raw_image_32fc1,
    stamp,
    vec3,
)
from sim.log.foxglove_scene import SceneEncoder
from sim.log.schemas import TopicSchema

COMPANION_TOPICS = (
    "/foxglove/tf",
    "/foxglove/scene",
    "/foxglove/angle_doppler",
    "/foxglove/cpi",
    "/foxglove/log",
    "/plot/epoch",
    "/plot/adversary",
)
SPECTRUM_DB = 60.0  # dynamic range of the angle-Doppler image


def _num():
    return {"type": "number"}


def companion_schemas() -> list:
    """The companion topics' schemas (Foxglove's official ones and two mfrsim ones)."""
    i0 = {"type": "integer", "minimum": 0}
    plot_epoch = {
        "type": "object",
        "properties": {
            "epoch": i0,
            "t_s": _num(),
            "phase": {"type": "string"},
            "state": {"type": "integer", "minimum": -1},
            "next_state": i0,
            "action": i0,
            "mode": {"type": "string"},
            "sinr_db": _num(),
            "resource_cost": _num(),
            "n_detections": i0,
            "n_confirmed_tracks": i0,
            "n_tentative_tracks": i0,
            "n_true_targets": i0,
        },
        "additionalProperties": False,
    }
    plot_epoch["required"] = list(plot_epoch["properties"])
    plot_adv = {
        "type": "object",
        "properties": {
            "epoch": i0,
            "t_s": _num(),
            "n_transitions": i0,
            "tv_error_policy": _num(),
            "tv_error_P": _num(),
        },
        "additionalProperties": False,
    }
    plot_adv["required"] = list(plot_adv["properties"])
    return [
        WellKnownTopic("/foxglove/tf", "FrameTransforms", "world -> platform -> array"),
        WellKnownTopic("/foxglove/scene", "SceneUpdate", "targets, tracks, beams, jammers"),
        WellKnownTopic(
            "/foxglove/angle_doppler", "RawImage", "MVDR angle-Doppler spectrum of a ring"
        ),
        WellKnownTopic("/foxglove/cpi", "RawImage", "full CPI: statistic / (2 threshold)"),
        WellKnownTopic("/foxglove/log", "Log", "solver outcomes, tests, warnings"),
        TopicSchema("/plot/epoch", 1, plot_epoch, "one epoch's numbers for Plot panels"),
        TopicSchema(
            "/plot/adversary", 1, plot_adv, "the adversary's running TV errors (closed loop)"
        ),
    ]


class CompanionLogger:
    """Engine observer writing the companion topics (module doc); ``rec`` None: nothing.

    ``rec`` : a recorder with a ``topics`` set (:class:`sim.log.run_topics.TopicSelection`);
    unselected topics are not even built. Call :meth:`attach` with the engine before the
    first epoch. ``seconds`` is the wall time spent (console only)."""

    def __init__(self, rec, scenario, labels: tuple[str, ...]) -> None:
        self.rec, self.scn, self.labels = rec, scenario, labels
        self.on = frozenset(COMPANION_TOPICS) & frozenset(getattr(rec, "topics", ()))
        self.seconds = 0.0
        self.engine = None
        self.scene = SceneEncoder(scenario, labels)
        self._adv: dict[str, Any] | None = None

    def attach(self, engine) -> None:
        self.engine = self.scene.engine = engine

    # ------------------------------------------------------------------ per epoch
    def __call__(self, r) -> None:
        if self.rec is None or not self.on:
            return
        t0 = time.perf_counter()
        res, k = r.result, r.k
        t = res.t_s
        tr = res.truth
        plat = res.platform_position_m if tr is None else tr.platform_position_m
        if "/foxglove/tf" in self.on:
            self._write("/foxglove/tf", self._tf(t, plat), t)
        if "/foxglove/scene" in self.on:
            self.rec.write_encoded("/foxglove/scene", self.scene.encode(r, plat), time_s=t)
        if k == 0 and "/foxglove/angle_doppler" in self.on:
            for img in self.spectrum_images(t):
                self.rec.write("/foxglove/angle_doppler", img, time_s=t)
        if "/foxglove/cpi" in self.on and any(d.cpi for d in res.dwells):
            self.rec.write("/foxglove/cpi", self._cpi_image(res), time_s=t)
        if "/plot/epoch" in self.on:
            conf = sum(1 for x in res.tracks if x.status == "confirmed")
            self.rec.write(
                "/plot/epoch",
                {
                    "epoch": k,
                    "t_s": t,
                    "phase": r.phase,
                    "state": r.state_bin,
                    "next_state": r.next_bin,
                    "action": r.action,
                    "mode": self.labels[r.action],
                    "sinr_db": r.sinr_db,
                    "resource_cost": r.resource_cost,
                    "n_detections": len(res.detections),
                    "n_confirmed_tracks": conf,
                    "n_tentative_tracks": len(res.tracks) - conf,
                    "n_true_targets": res.n_true_targets,
                },
                time_s=t,
            )
        if self._adv is not None and r.phase == "closed_loop":
            self._adversary_step(r)
        self.seconds += time.perf_counter() - t0

    def _write(self, topic: str, message: dict, t: float) -> None:
        self.rec.write(topic, message, time_s=t)

    def _tf(self, t: float, plat) -> dict:
        crab = math.radians(self.scn.platform.crab_deg)
        ts = stamp(t)
        return {
            "transforms": [
                {
                    "timestamp": ts,
                    "parent_frame_id": "world",
                    "child_frame_id": "platform",
                    "translation": vec3(*plat),
                    "rotation": quat_z(0.0),
                },
                {
                    "timestamp": ts,
                    "parent_frame_id": "platform",
                    "child_frame_id": "array",
                    "translation": vec3(0.0, 0.0, 0.0),
                    "rotation": quat_z(-crab),
                },
            ]
        }

    # ------------------------------------------------------------------ images
    def spectrum_images(self, t: float) -> list[dict]:
        """One RawImage per action mode: the MVDR angle-Doppler spectrum (module doc)."""
        eng = self.engine
        if eng is None:
            return []
        e = self.scn.environment
        ground = 0.5 * (e.surveillance_y_m[0] + e.surveillance_y_m[1])
        slant = math.hypot(ground, self.scn.platform.altitude_m)
        jam_on = eng.scene.jammer_on
        plat0 = (0.0, 0.0, self.scn.platform.altitude_m)
        jams = tuple(j.to_config(plat0) for j, o in zip(e.jammers, jam_on, strict=True) if o)
        out = []
        for u, name in enumerate(self.labels):
            sc = eng.physics.scenes[u]
            cl = sc.clutter
            if cl is not None:
                cl = dataclasses.replace(cl, gamma_db=float(e.gamma_db_at(ground, 0.0)))
            sc = dataclasses.replace(sc, clutter=cl, jammers=jams)
            R = physical.interference_covariance(sc, slant)
            spec = physical.angle_doppler_spectrum(
                R, n_elements=sc.array.n_elements, n_pulses=sc.waveform.n_pulses, method="mvdr"
            )
            db = spec.power_db
            img = np.clip((db - (db.max() - SPECTRUM_DB)) / SPECTRUM_DB, 0.0, 1.0)[::-1]
            out.append(raw_image_32fc1(t, f"angle_doppler/{name}", img))
        return out

    def _cpi_image(self, res) -> dict:
        rows = [
            np.minimum(np.asarray(o.statistics) / (2.0 * np.asarray(o.thresholds)), 1.0)
            for d in res.dwells
            for _, _, o in d.cpi
        ]
        w = max(len(x) for x in rows)
        img = np.zeros((len(rows), w))
        for i, x in enumerate(rows):
            img[i, : len(x)] = np.maximum(x, 0.0)
        return raw_image_32fc1(res.t_s, "cpi", img)

    # ------------------------------------------------------------------ analysis
    def watch_adversary(self, bin_map: np.ndarray, P: np.ndarray, policy: np.ndarray) -> None:
        """From now on, score the adversary's running estimate every closed-loop epoch."""
        if self.rec is None or "/plot/adversary" not in self.on:
            return
        U, X = P.shape[0], P.shape[1]
        self._adv = {
            "bin_map": np.asarray(bin_map),
            "truth": adversary.TrueModel(np.asarray(P), np.asarray(policy)),
            "X": X,
            "U": U,
            "N": np.zeros((X * U, X * U)),
            "prev": None,
        }

    def _adversary_step(self, r) -> None:
        a = self._adv
        m = int(a["bin_map"][r.state_bin]) * a["U"] + r.action
        if a["prev"] is not None:
            a["N"][a["prev"], m] += 1.0
            self._write_adversary(r.k, r.t_s)
        a["prev"] = m

    def _write_adversary(self, k: int, t: float) -> None:
        a = self._adv
        est = adversary.estimate_from_counts(a["N"], a["X"], a["U"])
        err = adversary.estimation_error(est, a["truth"], "uniform")
        self.rec.write(
            "/plot/adversary",
            {
                "epoch": k,
                "t_s": t,
                "n_transitions": est.n_transitions,
                "tv_error_policy": err.policy.tv_sum,
                "tv_error_P": err.P.tv_sum,
            },
            time_s=t,
        )

    def finish_adversary(self, k: int, t: float, last_state_bin: int) -> None:
        """The last transition (its next action repeated, as the run's final estimate
        counts it), so the final running error equals ``/adversary/estimate``'s."""
        a = self._adv
        if a is None or a["prev"] is None:
            return
        u = a["prev"] % a["U"]
        a["N"][a["prev"], int(a["bin_map"][last_state_bin]) * a["U"] + u] += 1.0
        self._write_adversary(k, t)
        self._adv = None

    def log_analysis(self, t: float, plans: dict, tests: dict, warnings: list) -> None:
        """/foxglove/log: each plan's solver outcome, both Markov tests, every warning."""
        if self.rec is None or "/foxglove/log" not in self.on:
            return
        for kind, p in plans.items():
            info, level = p.info, "info" if p.converged else "error"
            bits = [
                f"solver {info.get('solver', 'lp')} status {info.get('status', 'optimal')!r}",
                "converged" if p.converged else "NOT converged",
            ]
            if info.get("budget_active"):
                bits.append(
                    f"ends at its cost bound (budget {info.get('budget')}, multiplier "
                    f"{info.get('multiplier', float('nan')):.4g})"
                )
            if info.get("budget_clipped_to_b_max"):
                level = "warning" if level == "info" else level
                bits.append(f"budget clipped to its bound b_max = {info.get('b_max'):.4g}")
            if info.get("floor_binds"):
                level = "warning" if level == "info" else level
                bits.append("ends at the occupation floor pi_min")
            self.log(t, level, f"{kind} plan: cost {p.cost:.4g}; " + "; ".join(bits), "plans")
        for name, test in tests.items():
            d = test.to_dict()
            self.log(
                t,
                "info",
                f"Markov test {name}: p = {d['p_value']}, G = {d['statistic']}, "
                f"{d['dof']} dof, {d['n_transitions']} transitions",
                "markov_test",
            )
        for w in warnings:
            self.log(t, "error" if w.fails else "warning", f"[{w.code}] {w.message}", "warnings")

    def log(self, t: float, level: str, message: str, name: str) -> None:
        if self.rec is not None and "/foxglove/log" in self.on:
            self.rec.write("/foxglove/log", log_message(t, level, message, name), time_s=t)
