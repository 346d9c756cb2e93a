"""The run recorder: an MCAP writer in a context manager (DESIGN §7).

>>> with Recorder("run.mcap", scenario_toml=text, seed=7) as rec:   # doctest: +SKIP
...     rec.write("/control/epoch", {"epoch": 0, ...}, time_s=0.0)

What the recorder guarantees:

* **Metadata first.** On entry it writes the MCAP header, then metadata records
  ``mfrsim`` (package version, seed, log format version, schema versions) and ``scenario``
  (the resolved scenario as TOML) before any message, so even a file cut right after them
  says which scenario and seed produced it.
* **One versioned JSON Schema per topic** (``jsonschema`` schema encoding, ``json``
  message encoding), taken from a :class:`~sim.log.schemas.SchemaRegistry`; schema and
  channel are registered on a topic's first message, inside the same chunk.
* **Simulation time.** ``log_time`` and ``publish_time`` are simulation time in ns
  (``time_s`` is rounded to the nearest ns); never wall-clock time.
* **Periodic flush.** A chunk is closed when it exceeds ``chunk_size_bytes``, every
  ``flush_every_messages`` messages and every ``flush_interval_s`` seconds of wall time
  (whichever comes first; ``None`` disables a rule), and on :meth:`Recorder.flush`. A
  killed process leaves a file whose closed chunks the loader (:func:`sim.load_log`)
  recovers in full; at most the open chunk is lost.
* **Clean close.** ``__exit__`` always finishes the file (summary, footer), also on an
  exception and on Ctrl-C (``KeyboardInterrupt``); with ``handle_sigterm=True`` SIGTERM
  is turned into the same path. While the file is open (main thread, Python's default
  SIGINT handler in place), a Ctrl-C that arrives inside mcap's writer is held until the
  writer call returns, so it never leaves a half-written record behind. A final
  ``run_end`` metadata record says ``complete``, ``interrupted`` or ``error`` (with the
  exception's type and message).
* **JSON encoding** of numpy arrays and scalars (``ndarray.tolist()``, ``.item()``). JSON
  has no NaN or infinity: such a value is an error naming the topic; write ``None``
  (``null``) for "no value", as the layer schemas allow.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from sim import __version__
from sim.log.schemas import SchemaRegistry, TopicSchema, default_registry
from sim.scenario.io import scenario_to_toml

#: Version of the log layout (metadata names and keys); bumped on incompatible changes.
LOG_FORMAT_VERSION = 1
#: Metadata record names written by the recorder.
META_RUN, META_SCENARIO, META_END = "mfrsim", "scenario", "run_end"

_COMPRESSION = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if np.iscomplexobj(obj):
            raise TypeError("complex arrays are not JSON; log real and imaginary parts")
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def encode_message(message: Mapping[str, Any]) -> bytes:
    """Compact JSON bytes of ``message`` (numpy arrays/scalars converted; NaN/inf refused)."""
    return json.dumps(
        message, default=_json_default, allow_nan=False, separators=(",", ":")
    ).encode()


def time_ns(time_s: float) -> int:
    """Simulation time in seconds -> integer ns (rounded); must be finite and >= 0."""
    t = float(time_s)
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"simulation time {time_s!r} s must be finite and >= 0")
    return int(round(t * 1e9))


class Recorder:
    """Context manager writing one run's MCAP log (see the module docstring).

    path : output file (parent directories are created).
    registry : topic schemas; default :func:`~sim.log.schemas.default_registry`. The
        recorder takes a copy, so later registrations on the caller's object do not leak in;
        use :meth:`register` to add topics to this recorder.
    scenario_toml : the resolved scenario as TOML text (metadata ``scenario``/``toml``).
    seed : the run's seed (metadata ``mfrsim``/``seed``).
    metadata : extra metadata records ``{name: {key: str}}``, written after the standard ones.
    chunk_size_bytes : close a chunk once its uncompressed size exceeds this (bytes, >= 1).
    flush_every_messages : close a chunk every this many messages (``None``: no such rule).
    flush_interval_s : close a chunk when this much wall time has passed since the last
        flush (s, ``None``: no such rule). Wall time only decides chunk boundaries, never
        content, so the decoded log does not depend on it.
    compression : ``"zstd"`` or ``"none"``.
    validate : validate every message against its topic's schema before writing (slower;
        used by the tests); a bad message raises ``ValueError`` naming topic and field.
    handle_sigterm : while open (main thread only), SIGTERM raises KeyboardInterrupt so the
        file is finished cleanly.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        registry: SchemaRegistry | None = None,
        scenario_toml: str | None = None,
        seed: int | None = None,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        chunk_size_bytes: int = 1 << 20,
        flush_every_messages: int | None = None,
        flush_interval_s: float | None = 5.0,
        compression: str = "zstd",
        validate: bool = False,
        handle_sigterm: bool = False,
    ) -> None:
        if (
            isinstance(chunk_size_bytes, bool)
            or not isinstance(chunk_size_bytes, int)
            or (chunk_size_bytes < 1)
        ):
            raise ValueError(f"Recorder: chunk_size_bytes {chunk_size_bytes!r} must be an int >= 1")
        if flush_every_messages is not None and (
            isinstance(flush_every_messages, bool)
            or not isinstance(flush_every_messages, int)
            or flush_every_messages < 1
        ):
            raise ValueError(
                f"Recorder: flush_every_messages {flush_every_messages!r} must be None or >= 1"
            )
        if flush_interval_s is not None and not (float(flush_interval_s) > 0):
            raise ValueError(f"Recorder: flush_interval_s {flush_interval_s!r} must be None or > 0")
        if compression not in _COMPRESSION:
            raise ValueError(f"Recorder: compression {compression!r} not in {sorted(_COMPRESSION)}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise ValueError(f"Recorder: seed {seed!r} must be an int or None")
        self.path = Path(path)
        self.registry = (registry or default_registry()).copy()
        self._scenario_toml = scenario_toml
        self._seed = seed
        self._extra_metadata = {k: dict(v) for k, v in (metadata or {}).items()}
        self._chunk_size = chunk_size_bytes
        self._flush_every = flush_every_messages
        self._flush_interval = None if flush_interval_s is None else float(flush_interval_s)
        self._compression = compression
        self._validate = validate
        self._handle_sigterm = handle_sigterm
        self._file: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._validators: dict[str, Any] = {}
        self._since_flush = 0
        self._last_flush = 0.0
        self._old_handlers: dict[int, Any] = {}
        self._in_writer = False
        self._pending_signal: int | None = None
        self.message_count = 0
        self.flush_count = 0

    @classmethod
    def from_scenario(cls, path: str | os.PathLike[str], scenario: Any, **kw: Any) -> Recorder:
        """A recorder for one run of ``scenario`` (a :class:`sim.Scenario`).

        Writes the resolved scenario as TOML and its seed into the metadata and takes
        chunk size and compression from ``[run]``; ``kw`` overrides any other setting.
        The engine flushes every ``run.log_flush_every_epochs`` epochs with :meth:`flush`.
        """

        settings: dict[str, Any] = {
            "scenario_toml": scenario_to_toml(scenario),
            "seed": scenario.run.seed,
            "chunk_size_bytes": scenario.run.log_chunk_size_bytes,
            "compression": scenario.run.log_compression,
        }
        settings.update(kw)
        return cls(path, **settings)

    # -- lifecycle ------------------------------------------------------------------
    def __enter__(self) -> Recorder:
        self.open()
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> None:
        if exc_type is None:
            self.close("complete")
        elif issubclass(exc_type, KeyboardInterrupt):
            self.close("interrupted")
        else:
            self.close("error", f"{exc_type.__name__}: {exc}")

    def open(self) -> None:
        """Create the file and write header and metadata (``__enter__`` calls this)."""
        if self._file is not None:
            raise RuntimeError(f"Recorder: {self.path.name} is already open")

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        self._writer = Writer(
            self._file,
            chunk_size=self._chunk_size,
            compression=_COMPRESSION[self._compression],
            enable_data_crcs=True,  # lets the loader detect damage in metadata and indexes
        )
        self._writer.start(profile="", library=f"mfrsim {__version__}")
        run = {
            "package": "mfrsim",
            "package_version": __version__,
            "log_format_version": str(LOG_FORMAT_VERSION),
            "time_unit": "simulation time, ns",
            "schemas": json.dumps(
                {t: self.registry[t].name for t in self.registry}, sort_keys=True
            ),
        }
        if self._seed is not None:
            run["seed"] = str(self._seed)
        self._writer.add_metadata(META_RUN, run)
        if self._scenario_toml is not None:
            self._writer.add_metadata(META_SCENARIO, {"toml": self._scenario_toml})
        for name, data in self._extra_metadata.items():
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._file.flush()
        self._last_flush = time.monotonic()
        if threading.current_thread() is threading.main_thread():
            # Ctrl-C (and SIGTERM if asked) inside mcap's writer would leave a half-written
            # record in the open chunk: defer it to the end of the writer call.
            if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
                self._old_handlers[signal.SIGINT] = signal.signal(signal.SIGINT, self._on_signal)
            if self._handle_sigterm:
                self._old_handlers[signal.SIGTERM] = signal.signal(signal.SIGTERM, self._on_signal)

    def close(self, status: str = "complete", error: str = "") -> None:
        """Write ``run_end`` metadata, finish the MCAP (summary, footer) and close the file.

        Safe to call twice. If finishing fails (e.g. the interrupt hit inside the writer),
        the file is still closed: its flushed chunks remain readable by the loader.
        """
        if self._file is None:
            return
        self._in_writer = True
        try:
            assert self._writer is not None
            self._writer.flush()
            end = {"status": status, "messages": str(self.message_count)}
            if error:
                end["error"] = error
            self._writer.add_metadata(META_END, end)
            self._writer.finish()
        finally:
            self._file.close()
            self._file = None
            self._writer = None
            self._in_writer = False
            for signum, old in self._old_handlers.items():
                signal.signal(signum, old)
            self._old_handlers.clear()
        self._raise_pending()

    def _on_signal(self, signum: int, frame: Any) -> None:
        if self._in_writer:
            self._pending_signal = signum
            return
        raise KeyboardInterrupt(_signal_text(signum))

    def _raise_pending(self) -> None:
        if self._pending_signal is not None:
            signum, self._pending_signal = self._pending_signal, None
            raise KeyboardInterrupt(_signal_text(signum))

    # -- writing --------------------------------------------------------------------
    def register(self, topic_schema: TopicSchema, *, replace: bool = False) -> None:
        """Add a topic schema to this recorder (before the topic's first message)."""
        if topic_schema.topic in self._channels:
            raise ValueError(
                f"Recorder: topic {topic_schema.topic} already has messages; register it first"
            )
        self.registry.register(topic_schema, replace=replace)
        self._validators.pop(topic_schema.topic, None)

    def _channel(self, topic: str) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            ts = self.registry[topic]
            assert self._writer is not None
            sid = self._writer.register_schema(ts.name, "jsonschema", ts.encoded())
            meta = {"schema_version": str(ts.version), "description": ts.description}
            if hasattr(ts, "channel_metadata"):  # a foreign schema says where it comes from
                meta |= ts.channel_metadata()
            ch = self._writer.register_channel(topic, "json", sid, meta)
            self._channels[topic] = ch
            self._sequence[topic] = 0
        return ch

    def write(
        self,
        topic: str,
        message: Mapping[str, Any],
        *,
        time_s: float | None = None,
        t_ns: int | None = None,
    ) -> None:
        """Log ``message`` on ``topic`` at simulation time ``time_s`` (s) or ``t_ns`` (ns)."""
        if self._writer is None:
            raise RuntimeError("Recorder: write() outside the 'with' block (file not open)")
        try:
            data = encode_message(message)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"Recorder.write: message on {topic} is not valid JSON: {exc}"
            ) from None
        self.write_encoded(topic, data, time_s=time_s, t_ns=t_ns)

    def write_encoded(
        self, topic: str, data: bytes, *, time_s: float | None = None, t_ns: int | None = None
    ) -> None:
        """Log one message already encoded as JSON bytes (the caller's duty: compact,
        no NaN; ``validate=True`` still checks it against the topic's schema)."""
        if self._writer is None:
            raise RuntimeError("Recorder: write() outside the 'with' block (file not open)")
        if (time_s is None) == (t_ns is None):
            raise ValueError("Recorder.write: give exactly one of time_s and t_ns")
        if t_ns is None:
            assert time_s is not None
            t_ns = time_ns(time_s)
        elif isinstance(t_ns, bool) or not isinstance(t_ns, int | np.integer) or t_ns < 0:
            raise ValueError(f"Recorder.write: t_ns {t_ns!r} must be an int >= 0")
        if self._validate:
            self._check(topic, data)
        self._in_writer = True
        try:
            ch = self._channel(topic)
            seq = self._sequence[topic]
            self._sequence[topic] = seq + 1
            self._writer.add_message(ch, int(t_ns), data, int(t_ns), sequence=seq)
            self.message_count += 1
        finally:
            self._in_writer = False
        if self._pending_signal is not None:
            self._raise_pending()
        self._since_flush += 1
        if (self._flush_every is not None and self._since_flush >= self._flush_every) or (
            self._flush_interval is not None
            and time.monotonic() - self._last_flush >= self._flush_interval
        ):
            self.flush()

    def _check(self, topic: str, data: bytes) -> None:
        v = self._validators.get(topic)
        if v is None:
            v = self._validators[topic] = self.registry[topic].validator()
        errors = sorted(v.iter_errors(json.loads(data)), key=lambda e: list(e.absolute_path))
        if errors:
            where = "/".join(str(p) for p in errors[0].absolute_path) or "(message)"
            raise ValueError(
                f"Recorder.write: message on {topic} breaks {self.registry[topic].name} "
                f"at {where}: {errors[0].message}"
            )

    def flush(self) -> None:
        """Close the open chunk and push everything to the OS (no fsync)."""
        if self._writer is None:
            return
        self._in_writer = True
        try:
            self._writer.flush()
        finally:
            self._in_writer = False
        self._since_flush = 0
        self._last_flush = time.monotonic()
        self.flush_count += 1
        self._raise_pending()


def _signal_text(signum: int) -> str:
    return signal.Signals(signum).name
