"""Replay, part 1: open a run's MCAP once and read it into typed tables.

:func:`open_run_log` reads the file with :func:`sim.load_log` (which recovers every closed
chunk of a damaged file) and refuses, with a :class:`ReplayError` naming the file, a file
that is not MCAP or an MCAP that holds neither this project's metadata nor its topics.
:class:`Span` states what was recovered: the simulation time of the last recovered
message, the messages per topic, the bytes used. :func:`epoch_table` and
:func:`scene_table` rebuild the state-action trajectory, detections and tracks from the
topics of :func:`sim.log.run_topics.run_registry` (docs/engine.md, docs/runlog.md).
:func:`read_run` does all of it once and returns a :class:`LoggedRun`, on which every
analysis of :mod:`sim.replay.replay` runs (none re-reads the raw log).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim import __version__
from sim.errors import ReplayError
from sim.log.reader import RunLog, load_log
from sim.log.recorder import LOG_FORMAT_VERSION, META_RUN
from sim.log.run_topics import RUN_TOPICS

PHASES = ("warmup", "exploration", "closed_loop")
#: The topics `mfrsim run` writes (sim.log.run_topics.RUN_TOPICS); replay needs /control/epoch.
PROJECT_TOPICS = RUN_TOPICS


@dataclass(frozen=True)
class Span:
    """What part of the run a (possibly damaged) log holds.

    complete : the file has its footer and the writer's run_end status is "complete".
    writer_status : run_end status ("complete", "interrupted", "error") or None if the
        writer was killed before writing it.
    last_time_s : simulation time (s) of the last recovered message (None if none).
    last_epoch_time_s : simulation time (s) of the last recovered /control/epoch.
    messages : {topic: messages recovered}; last_time_s_per_topic : {topic: s}.
    bytes_used, file_size : bytes of the file kept by the loader, and its size.
    stopped_at, reason : where and why reading stopped (None when complete).
    n_chunks, undecodable : chunks recovered, messages skipped as invalid JSON.
    """

    complete: bool
    writer_status: str | None
    last_time_s: float | None
    last_epoch_time_s: float | None
    messages: dict[str, int]
    last_time_s_per_topic: dict[str, float]
    bytes_used: int
    file_size: int
    stopped_at: int | None
    reason: str | None
    n_chunks: int
    undecodable: int
    recovery: dict[str, Any] = field(default_factory=dict)
    losses: tuple[str, ...] = ()

    @property
    def truncated(self) -> bool:
        return not self.complete

    @property
    def damaged(self) -> bool:
        """Damaged byte ranges, a damaged summary or a data CRC mismatch (not a clean cut)."""
        r = self.recovery
        return bool(
            [d for d in r.get("damaged_ranges", []) if not d["truncated"]]
            or str(r.get("summary_section", "")).startswith("damaged")
            or r.get("data_crc_ok") is False
        )

    def describe(self) -> str:
        """One line for plots and the console: up to which simulation time the data hold."""
        t = "no message" if self.last_time_s is None else f"t <= {self.last_time_s:g} s"
        if self.complete:
            return f"complete run log: {t}"
        if self.damaged:
            lo = self.recovery.get("loss") or {}
            n_lost = lo.get("messages_lost")
            lost = "messages lost: " + ("unknown" if n_lost is None else str(n_lost))
            if lo.get("topics"):
                lost += " (" + ", ".join(sorted(lo["topics"])) + ")"
            if lo.get("t_first_s") is not None or lo.get("t_last_s") is not None:
                a, b = lo.get("t_first_s"), lo.get("t_last_s")
                lost += f" in t {'?' if a is None else f'{a:g}'}-{'?' if b is None else f'{b:g}'} s"
            if lo.get("metadata_lost"):
                lost += "; metadata lost: " + ", ".join(lo["metadata_lost"])
            n_bad = len(self.recovery.get("damaged_ranges", []))
            return (
                f"DAMAGED log ({n_bad} damaged byte range(s), {lo.get('bytes_damaged', 0)} "
                f"bytes; {lost}): holds {t}, {sum(self.messages.values())} messages"
            )
        if self.stopped_at is None:  # the file is whole, the run was not
            return (
                f"INCOMPLETE run ({self.reason}): holds {t}, {sum(self.messages.values())} messages"
            )
        return (
            f"TRUNCATED log ({self.reason or 'writer did not finish'}): holds {t}, "
            f"{sum(self.messages.values())} messages, {self.bytes_used} of "
            f"{self.file_size} bytes"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "complete": self.complete,
            "truncated": self.truncated,
            "writer_status": self.writer_status,
            "holds_up_to_s": self.last_time_s,
            "last_epoch_time_s": self.last_epoch_time_s,
            "messages_per_topic": dict(sorted(self.messages.items())),
            "messages": sum(self.messages.values()),
            "last_time_s_per_topic": dict(sorted(self.last_time_s_per_topic.items())),
            "bytes_used": self.bytes_used,
            "file_size": self.file_size,
            "stopped_at_byte": self.stopped_at,
            "stop_reason": self.reason,
            "chunks": self.n_chunks,
            "undecodable_messages": self.undecodable,
            "recovery": self.recovery,
            "losses": list(self.losses),
            "description": self.describe(),
        }


def open_run_log(path: str | os.PathLike[str]) -> RunLog:
    """Load a run's MCAP for replay (complete or damaged).

    Raises FileNotFoundError for a missing file and :class:`ReplayError` for a file that is
    not MCAP, or an MCAP with neither the ``mfrsim`` metadata record nor any of
    :data:`PROJECT_TOPICS` (e.g. some other program's recording).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"replay: {p} does not exist or is not a file")
    if p.stat().st_size < 16:  # magic (8 bytes) + the first record's opcode and length
        raise ReplayError(
            f"replay: {p.name} has {p.stat().st_size} bytes: empty or cut before its first "
            "record, so nothing can be recovered"
        )
    try:
        log = load_log(p)
    except ValueError as exc:
        raise ReplayError(f"replay: {p.name} is not an MCAP file ({exc})") from None
    ours = [t for t in PROJECT_TOPICS if t in log.topics]
    meta = log.metadata.get(META_RUN, {}).get("package") == "mfrsim"
    if not ours and not meta and not log.recovery.complete and not log.topics:
        raise ReplayError(
            f"replay: {p.name} was cut before any of its records could be recovered "
            f"({log.recovery.summary()})"
        )
    version = log.format_version
    if version is not None and version != str(LOG_FORMAT_VERSION):
        raise ReplayError(
            f"replay: {p.name}: log_format_version {version!r} in its 'mfrsim' metadata is not "
            f"one this mfrsim ({__version__}) reads (it reads version {LOG_FORMAT_VERSION}); "
            "replay it with the mfrsim version that wrote it"
        )
    if not ours and not meta:
        found = sorted(log.topics) or "none"
        raise ReplayError(
            f"replay: {p.name} is an MCAP file but not an mfrsim run log: no 'mfrsim' "
            f"metadata and none of the topics {list(PROJECT_TOPICS)} (topics found: {found}; "
            f"{log.recovery.summary()})"
        )
    return log


def recovered_span(log: RunLog) -> Span:
    """The :class:`Span` of ``log`` (simulation times from the messages' log_time)."""
    rec = log.recovery
    counts: dict[str, int] = {}
    last: dict[str, float] = {}
    for m in log.messages:
        counts[m.topic] = counts.get(m.topic, 0) + 1
        last[m.topic] = max(last.get(m.topic, 0.0), m.log_time_ns / 1e9)
    t_last = max(last.values()) if last else None
    complete = rec.complete and rec.status == "complete"
    reason = rec.error
    if rec.complete and not complete:
        reason = f"writer finished with status {rec.status!r}"
    losses = list(rec.losses)
    if rec.status != "complete":
        losses.append(
            "no run_end record (the writer was killed, or the record was lost)"
            if rec.status is None
            else f"the writer closed the run as {rec.status!r}"
        )
    return Span(
        complete=complete,
        writer_status=rec.status,
        last_time_s=t_last,
        last_epoch_time_s=last.get("/control/epoch"),
        messages=counts,
        last_time_s_per_topic=last,
        bytes_used=rec.bytes_read,
        file_size=rec.file_size,
        stopped_at=None if complete else rec.stopped_at,
        reason=None if complete else reason,
        n_chunks=rec.n_chunks,
        undecodable=rec.undecodable,
        recovery=rec.to_dict(),
        losses=tuple(losses),
    )


_EPOCH_INT = ("epoch", "state", "action", "next_state", "n_detections")
_EPOCH_FLOAT = ("t_s", "sinr_db", "resource_cost", "time_used_s", "energy_j")


def epoch_table(log: RunLog) -> dict[str, dict[str, np.ndarray]]:
    """Per phase (:data:`PHASES`), the /control/epoch columns in epoch order.

    Columns: epoch, state (raw SINR bin x_k, -1 before the first), action u_k, next_state
    (bin of rho_k, i.e. x_{k+1}), n_detections (int); t_s, sinr_db (rho_k), resource_cost
    (C_u,k), time_used_s, energy_j (float). A phase with no recovered epoch has length 0.
    """
    rows = sorted(log.records("/control/epoch"), key=lambda r: r["epoch"])
    out: dict[str, dict[str, np.ndarray]] = {}
    for ph in PHASES:
        sel = [r for r in rows if r.get("phase") == ph]
        cols: dict[str, np.ndarray] = {}
        for k in _EPOCH_INT:
            cols[k] = np.array([int(r.get(k, -1)) for r in sel], dtype=np.int64)
        for k in _EPOCH_FLOAT:
            cols[k] = np.array([float(r.get(k, math.nan)) for r in sel], dtype=float)
        out[ph] = cols
    return out


@dataclass(frozen=True, eq=False)
class SceneTable:
    """Detections and tracks in the frame moving with the platform (m).

    det_t_s, det_x_m, det_y_m, det_sinr_db : (D,) detections; det_target (D,) int, -1 for a
        false alarm. trk_id, trk_t_s, trk_x_m, trk_y_m (T,) and trk_confirmed (T,) bool: one
        row per track per epoch. The platform is at the origin; x along its flight (+x).
    platform_velocity_mps : the v_p used to move the tracks (global frame) into this frame,
        None when the scenario metadata is missing (tracks then stay in the global frame).
    """

    det_t_s: np.ndarray
    det_x_m: np.ndarray
    det_y_m: np.ndarray
    det_sinr_db: np.ndarray
    det_target: np.ndarray
    trk_id: np.ndarray
    trk_t_s: np.ndarray
    trk_x_m: np.ndarray
    trk_y_m: np.ndarray
    trk_confirmed: np.ndarray
    platform_velocity_mps: float | None

    def to_dict(self) -> dict[str, Any]:
        """Counts (JSON-ready): detections, false alarms, per-target detections, tracks."""
        true = self.det_target[self.det_target >= 0]
        per = {
            str(int(k)): int(n) for k, n in zip(*np.unique(true, return_counts=True), strict=True)
        }
        conf_ids = np.unique(self.trk_id[self.trk_confirmed])
        per_epoch = {}
        for t, c in zip(self.trk_t_s, self.trk_confirmed, strict=True):
            per_epoch[float(t)] = per_epoch.get(float(t), 0) + int(c)
        return {
            "detections": int(self.det_t_s.size),
            "false_alarms": int(np.sum(self.det_target < 0)),
            "detections_per_target": per,
            "detection_sinr_db_median": (
                float(np.median(self.det_sinr_db)) if self.det_sinr_db.size else None
            ),
            "track_ids": int(np.unique(self.trk_id).size),
            "confirmed_track_ids": int(conf_ids.size),
            "track_rows": int(self.trk_id.size),
            "max_confirmed_at_once": max(per_epoch.values(), default=0),
            "frame": (
                "platform (x along track, m)"
                if self.platform_velocity_mps is not None
                else "global (platform position unknown)"
            ),
        }


def scene_table(
    log: RunLog, epoch_times: dict[int, float], platform_velocity_mps: float | None
) -> SceneTable:
    """Detections (ground range, global azimuth CCW from +x) and track states [x, vx, y, vy]
    of the log, in the platform frame. The platform position is not logged: it is x_p(t) =
    v_p t, y_p = 0 (sim.engine.scene.Scene starts at the origin and flies along +x)."""
    dt, dx, dy, ds, dtg = [], [], [], [], []
    for r in log.records("/physical/detections"):
        t = epoch_times.get(int(r["epoch"]))
        if t is None:
            continue
        for d in r.get("detections", []):
            az = math.radians(d["azimuth_deg"])
            dt.append(t)
            dx.append(d["range_m"] * math.cos(az))
            dy.append(d["range_m"] * math.sin(az))
            ds.append(d["sinr_db"])
            dtg.append(-1 if d.get("target") is None else int(d["target"]))
    ti, tt, tx, ty, tc = [], [], [], [], []
    vp = 0.0 if platform_velocity_mps is None else platform_velocity_mps
    for r in log.records("/tracking/tracks"):
        t = epoch_times.get(int(r["epoch"]))
        if t is None:
            continue
        for tr in r.get("tracks", []):
            s = tr["state"]
            half = len(s) // 2  # CV [x, vx, y, vy]; NCA [x, vx, ax, y, vy, ay]
            ti.append(int(tr["id"]))
            tt.append(t)
            tx.append(s[0] - vp * t)
            ty.append(s[half])
            tc.append(tr["status"] == "confirmed")
    f = lambda v: np.array(v, dtype=float)  # noqa: E731
    return SceneTable(
        f(dt),
        f(dx),
        f(dy),
        f(ds),
        np.array(dtg, dtype=np.int64),
        np.array(ti, dtype=np.int64),
        f(tt),
        f(tx),
        f(ty),
        np.array(tc, dtype=bool),
        platform_velocity_mps,
    )


def _last(log: RunLog, topic: str) -> dict[str, Any] | None:
    rec = log.records(topic)
    return rec[-1] if rec else None


def _scenario(log: RunLog):
    if log.scenario_toml is None:
        return None, "no 'scenario' metadata record"
    try:
        return log.scenario(), ""
    except Exception as exc:  # noqa: BLE001 - a log from another version: say so, go on
        return None, f"scenario metadata does not parse: {type(exc).__name__}: {exc}"


def _action_labels(mdp: dict | None, scn, epoch_rows: list[dict]) -> tuple[str, ...]:
    if mdp is not None:
        return tuple(mdp["mdp"]["action_labels"])
    if scn is not None:
        return tuple(scn.control.actions)
    seen: dict[int, str] = {}
    for r in epoch_rows:
        seen.setdefault(int(r["action"]), r.get("action_label", f"u{r['action']}"))
    U = max(seen, default=-1) + 1
    return tuple(seen.get(u, f"u{u}") for u in range(U))


@dataclass(frozen=True, eq=False)
class LoggedRun:
    """A run log read once (:func:`read_run`).

    span : what was recovered; epochs : {phase: columns} (:func:`epoch_table`); scene :
    :class:`SceneTable`; scenario : the logged scenario or None (``scenario_note`` says why);
    action_labels; mdp, estimate, summary : the last /control/mdp, /adversary/estimate and
    /run/summary message (None when not recovered); plans : the /control/plan messages;
    metadata, seed, package_version, topic_schemas : from the file.
    """

    span: Span
    epochs: dict[str, dict[str, np.ndarray]]
    scene: SceneTable
    scenario: Any
    scenario_note: str
    action_labels: tuple[str, ...]
    mdp: dict[str, Any] | None
    plans: tuple[dict[str, Any], ...]
    estimate: dict[str, Any] | None
    summary: dict[str, Any] | None
    metadata: dict[str, dict[str, str]]
    seed: int | None
    package_version: str | None
    topic_schemas: dict[str, str]
    scenario_in_metadata: bool


def read_run(log: RunLog) -> LoggedRun:
    """Read every table replay needs from ``log``, once."""
    scn, note = _scenario(log)
    epochs = epoch_table(log)
    mdp = _last(log, "/control/mdp")
    labels = _action_labels(mdp, scn, log.records("/control/epoch"))
    times = {
        int(k): float(t)
        for ph in PHASES
        for k, t in zip(epochs[ph]["epoch"], epochs[ph]["t_s"], strict=True)
    }
    vp = float(scn.platform.velocity_mps) if scn is not None else None
    return LoggedRun(
        span=recovered_span(log),
        epochs=epochs,
        scene=scene_table(log, times, vp),
        scenario=scn,
        scenario_note=note,
        action_labels=labels,
        mdp=mdp,
        plans=tuple(log.records("/control/plan")),
        estimate=_last(log, "/adversary/estimate"),
        summary=_last(log, "/run/summary"),
        metadata=log.metadata,
        seed=log.seed,
        package_version=log.package_version,
        topic_schemas={t: i.schema_name for t, i in sorted(log.topics.items())},
        scenario_in_metadata=log.scenario_toml is not None,
    )
