r"""The ``/foxglove/scene`` entities of a run (``foxglove.SceneUpdate``, docs/runlog.md).

The platform, the true targets with velocity arrows, the confirmed / tentative tracks as
their 1-sigma position ellipses (the (x, y) block of ``Track.P``) with history line strips
and ids, every dwell's beam wedge coloured by mode, the jammers (red when on) and, every
``run.log_flush_every_epochs`` epochs, the static surveillance region and terrain regions.
JSON encoding is most of the logging cost (benchmarks/bench_logging.py), so what repeats
(history points, wedges, static entities) is encoded once and spliced in as text.
"""

from __future__ import annotations

import functools
import json
import math
from collections import deque
from typing import Any

import numpy as np

from sim.log.foxglove import (
    LINE_LIST,
    LINE_LOOP,
    ellipse_2d,
    entity,
    line,
    pose,
    quat_towards,
    quat_z,
    rgba,
    stamp,
    triangles,
    vec3,
)

#: one colour per action (in control.actions order), cycled
MODE_COLOURS = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.58, 0.4, 0.74))
HISTORY = 12  # track positions kept for the history line strips
ARROW_S = 30.0  # velocity arrows show this many seconds of flight

# placeholders of the parts spliced into an encoded SceneUpdate (SceneEncoder.encode)
_TS, _LINES, _POINTS, _TRIS = '"@ts@"', "@lines@", "@points@", "@triangles@"


def _dumps(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def _template(e: dict) -> str:
    """An entity's JSON with its timestamp left as a placeholder (``.replace(_TS, ...)``)."""
    return _dumps({**e, "timestamp": "@ts@"})


@functools.cache
def _line_json(colour: tuple[float, ...], thickness: float) -> tuple[str, str]:
    """The JSON of a line strip of ``colour`` (r, g, b, a) around its points: (head, tail)."""
    text = _dumps(line([], rgba(*colour), thickness=thickness) | {"points": _POINTS})
    head, tail = text.split(f'"{_POINTS}"')
    return head + "[", "]" + tail


class SceneEncoder:
    """Builds each epoch's SceneUpdate (:meth:`encode`); keeps the track histories and the
    encoded parts that repeat. ``engine`` (set by the logger's ``attach``) gives the beam
    widths and the jammer schedule; without it the beams are 0.05 rad and jammers on."""

    def __init__(self, scenario, labels: tuple[str, ...]) -> None:
        self.scn, self.labels = scenario, labels
        self.engine = None
        self._history: dict[int, deque] = {}
        self._wedges: dict[tuple[int, float], tuple] = {}
        self._static_entities: list[str] | None = None
        self._platform: str | None = None
        e = scenario.environment
        self._reach_m = 1.1 * max(abs(v) for v in (*e.surveillance_x_m, *e.surveillance_y_m))

    def encode(self, r, plat) -> bytes:
        """The epoch's SceneUpdate as JSON bytes. The parts that repeat (history points,
        beam wedges, the static entities) are encoded once and spliced in as text: JSON
        encoding is most of the logging cost (benchmarks/bench_logging.py)."""
        res, t = r.result, r.result.t_s
        life = self.scn.run.epoch_s
        ts = _dumps(stamp(t))
        if self._platform is None:
            cube = {"pose": pose(), "size": vec3(1500, 500, 300), "color": rgba(1, 1, 1)}
            self._platform = _template(
                entity("platform", t, "platform", lifetime_s=life, cubes=[cube])
            )
        parts = [
            self._platform.replace(_TS, ts),
            _dumps(self._truth(res, t, life)),
            *self._tracks(res, t, life),
            self._beams(r, t, life),
            _dumps(self._jammers(t, life, plat)),
        ]
        if r.k % self.scn.run.log_flush_every_epochs == 0:
            if self._static_entities is None:
                self._static_entities = [_template(e) for e in self._static(t)]
            parts += [e.replace(_TS, ts) for e in self._static_entities]
        return ('{"deletions":[],"entities":[' + ",".join(parts) + "]}").encode()

    def _truth(self, res, t: float, life: float) -> dict:
        tr = res.truth
        spheres, arrows = [], []
        if tr is not None:
            for p, v in zip(tr.position_m, tr.velocity_mps, strict=True):
                spheres.append({"pose": pose(vec3(*p)), "size": vec3(700, 700, 700)})
                sp = math.sqrt(float(v[0]) ** 2 + float(v[1]) ** 2 + float(v[2]) ** 2)
                if sp > 0:
                    arrows.append(
                        {
                            "pose": pose(vec3(*p), quat_towards(v)),
                            "shaft_length": 0.8 * ARROW_S * sp,
                            "shaft_diameter": 150.0,
                            "head_length": 0.2 * ARROW_S * sp,
                            "head_diameter": 400.0,
                            "color": rgba(0.2, 0.9, 0.2),
                        }
                    )
            for s in spheres:
                s["color"] = rgba(0.2, 0.9, 0.2)
        return entity(
            "truth",
            t,
            "world",
            lifetime_s=life,
            metadata={"targets": str(len(spheres))},
            spheres=spheres,
            arrows=arrows,
        )

    def _tracks(self, res, t: float, life: float) -> list[str]:
        seen = set()
        out = []
        for status, colour in (("confirmed", rgba(0.3, 0.6, 1.0, 0.6)), ("tentative", None)):
            colour = colour or rgba(1.0, 0.85, 0.2, 0.5)
            head, tail = _line_json(tuple(colour.values()), 1.5)
            spheres, texts, lines = [], [], []
            for trk in res.tracks:
                if trk.status != status:
                    continue
                i, j = trk.position_index
                x, y = float(trk.x[i]), float(trk.x[j])
                P = trk.P
                a, b, ang = ellipse_2d(((P[i, i], P[i, j]), (P[j, i], P[j, j])))
                spheres.append(
                    {
                        "pose": pose(vec3(x, y, 0.0), quat_z(ang)),
                        "size": vec3(2 * a, 2 * b, 100.0),
                        "color": colour,
                    }
                )
                texts.append(
                    {
                        "pose": pose(vec3(x, y, 800.0)),
                        "billboard": True,
                        "font_size": 12.0,
                        "scale_invariant": True,
                        "color": colour,
                        "text": f"T{trk.track_id}",
                    }
                )
                h = self._history.setdefault(trk.track_id, deque(maxlen=HISTORY))
                h.append(_dumps(vec3(x, y, 0.0)))  # encoded once, sent HISTORY times
                seen.add(trk.track_id)
                if len(h) > 1:
                    lines.append(head + ",".join(h) + tail)
            e = entity(
                f"tracks/{status}", t, "world", lifetime_s=life, spheres=spheres, texts=texts
            )
            e["lines"] = _LINES
            out.append(_dumps(e).replace(f'"{_LINES}"', "[" + ",".join(lines) + "]"))
        for gone in set(self._history) - seen:
            del self._history[gone]
        return out

    def _beams(self, r, t: float, life: float) -> str:
        eng = self.engine
        bg = None if eng is None else eng.epoch_config.background_mode
        by_mode: dict[int, list[str]] = {}
        for d in r.result.dwells:
            mode = bg if d.background and bg is not None else r.action
            wedge = self._wedges.get((mode, d.look_rad))
            if wedge is None:  # looks sit on a grid: a few wedges per run, encoded once
                half = 0.5 * (eng.physics.beamwidth_rad(mode, d.look_rad) if eng else 0.05)
                R, a0, a1 = self._reach_m, d.look_rad - half, d.look_rad + half
                pts = (
                    vec3(0.0, 0.0, 0.0),
                    vec3(R * math.sin(a0), R * math.cos(a0)),
                    vec3(R * math.sin(a1), R * math.cos(a1)),
                )
                wedge = self._wedges[(mode, d.look_rad)] = ",".join(_dumps(p) for p in pts)
            by_mode.setdefault(mode, []).append(wedge)
        tris = []
        for m, wedges in sorted(by_mode.items()):
            tri = triangles([], rgba(*MODE_COLOURS[m % len(MODE_COLOURS)], 0.25))
            tri["points"] = _POINTS
            tris.append(_dumps(tri).replace(f'"{_POINTS}"', "[" + ",".join(wedges) + "]"))
        modes = ",".join(self.labels[m] for m in sorted(by_mode))
        e = entity("beams", t, "array", lifetime_s=life, metadata={"modes": modes})
        e["triangles"] = _TRIS
        return _dumps(e).replace(f'"{_TRIS}"', "[" + ",".join(tris) + "]")

    def _jammers(self, t: float, life: float, plat) -> dict:
        jams = self.scn.environment.jammers
        on = self.engine.scene.jammer_on if self.engine is not None else (True,) * len(jams)
        spheres, segs = [], []
        for j, is_on in zip(jams, on, strict=True):
            p = vec3(j.position_m[0], j.position_m[1], j.position_m[2] - float(plat[2]))
            c = rgba(1.0, 0.15, 0.15) if is_on else rgba(0.5, 0.5, 0.5)
            spheres.append({"pose": pose(p), "size": vec3(1500, 1500, 1500), "color": c})
            if is_on:
                segs += [vec3(0.0, 0.0, 0.0), p]
        lines = [line(segs, rgba(1.0, 0.15, 0.15, 0.6), kind=LINE_LIST)] if segs else []
        return entity(
            "jammers",
            t,
            "platform",
            lifetime_s=life,
            metadata={j.name: ("on" if o else "off") for j, o in zip(jams, on, strict=True)},
            spheres=spheres,
            lines=lines,
        )

    def _static(self, t: float) -> list[dict]:
        e = self.scn.environment
        z = -self.scn.platform.altitude_m
        (x0, x1), (y0, y1) = e.surveillance_x_m, e.surveillance_y_m
        box = [vec3(x0, y0, z), vec3(x1, y0, z), vec3(x1, y1, z), vec3(x0, y1, z)]
        out = [
            entity(
                "surveillance",
                t,
                "platform",
                lines=[line(box, rgba(1, 1, 1, 0.8), kind=LINE_LOOP)],
            )
        ]
        for reg in e.clutter_regions:
            r0, r1 = reg.range_min_m, min(reg.range_max_m, self._reach_m)
            if r0 >= r1:
                continue
            az = np.radians(np.linspace(reg.azimuth_min_deg, reg.azimuth_max_deg, 25))
            ring = [(math.sin(a), math.cos(a)) for a in az]
            pts = []
            for (s0, c0), (s1, c1) in zip(ring[:-1], ring[1:], strict=True):
                a, b = vec3(r0 * s0, r0 * c0, z), vec3(r1 * s0, r1 * c0, z)
                c, d = vec3(r1 * s1, r1 * c1, z), vec3(r0 * s1, r0 * c1, z)
                pts += [a, b, c, a, c, d]
            g = min(max((reg.gamma_db + 40.0) / 40.0, 0.0), 1.0)  # -40..0 dB: dark..bright
            out.append(
                entity(
                    f"terrain/{reg.name}",
                    t,
                    "platform",
                    metadata={"gamma_db": f"{reg.gamma_db:g}"},
                    triangles=[triangles(pts, rgba(0.55 * g, 0.4 * g + 0.1, 0.2, 0.25))],
                )
            )
        return out
