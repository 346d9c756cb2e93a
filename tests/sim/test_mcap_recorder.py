"""The MCAP recorder and loader on complete files, checked against mcap's own readers."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from sim import Recorder, TopicSchema, default_registry, load_log
from sim.log.schemas import SchemaRegistry

LAYER_TOPICS = (
    "/physical/cpi",
    "/physical/detections",
    "/tracking/tracks",
    "/control/epoch",
    "/control/plan",
    "/adversary/estimate",
)


def example_messages(k: int) -> dict[str, dict]:
    """One valid message per layer topic for epoch k (numpy values on purpose)."""
    rng = np.random.default_rng(k)
    return {
        "/physical/cpi": {
            "epoch": k,
            "dwell": 2 * k,
            "mode": "fine_scan",
            "beam_azimuth_deg": -12.5,
            "n_pulses": np.int64(16),
            "n_range_bins": 64,
            "training_cells": 48,
            "clutter_rank": 28,
            "peak_power_w": 1e4,
            "range_m": np.linspace(1e4, 2e4, 4),
            "sinr_db": [1.5, None, 3.25, 7.0],
            "statistic": rng.random(4),
        },
        "/physical/detections": {
            "epoch": k,
            "dwell": 2 * k,
            "detections": [
                {
                    "range_m": 15e3,
                    "azimuth_deg": 3.0,
                    "range_rate_mps": -120.0,
                    "sinr_db": 14.2,
                    "statistic": 0.4,
                    "target": 1,
                },
                {"range_m": 21e3, "azimuth_deg": -7.0, "sinr_db": 9.1, "target": None},
            ],
        },
        "/tracking/tracks": {
            "epoch": k,
            "tracks": [
                {
                    "id": 3,
                    "status": "confirmed",
                    "state": [1.0, 2.0, 3.0, 4.0],
                    "covariance_diag": [1.0, 1.0, 0.1, 0.1],
                    "class": "fighter",
                    "nis": 1.2,
                }
            ],
        },
        "/control/epoch": {
            "epoch": k,
            "phase": "exploration" if k < 5 else "closed_loop",
            "state": k % 10,
            "action": k % 4,
            "action_label": "fine_scan",
            "sinr_db": None if k == 3 else 2.5 * k,
            "cost": np.float32(0.25),
            "next_state": (k + 1) % 10,
        },
        "/control/plan": {
            "epoch": k,
            "kind": "masked",
            "policy": np.full((10, 4), 0.25),
            "occupation": np.full((10, 4), 0.025),
            "average_cost": 0.5,
            "logdet_fisher": None,
            "fisher_form": "exact",
        },
        "/adversary/estimate": {
            "epoch": k,
            "estimator": "mle",
            "n_samples": 100 * k,
            "policy": np.full((10, 4), 0.25),
            "tv_error": 0.1,
            "unvisited_rows": 3,
        },
    }


def _plain(x):
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else o))


def write_run(path, n_epochs=12, **kw):
    expected = []
    with Recorder(path, scenario_toml='name = "t"\n', seed=11, validate=True, **kw) as rec:
        for k in range(n_epochs):
            for topic, msg in example_messages(k).items():
                t = 0.5 * k + 1e-3 * LAYER_TOPICS.index(topic)
                rec.write(topic, msg, time_s=t)
                expected.append((topic, int(round(t * 1e9)), _plain(msg)))
    return expected


def test_round_trip_matches_what_was_written(tmp_path):
    f = tmp_path / "run.mcap"
    expected = write_run(f)
    log = load_log(f)
    assert log.recovery.complete and log.recovery.status == "complete"
    assert log.recovery.error is None and log.recovery.stopped_at is None
    got = [(m.topic, m.log_time_ns, m.data) for m in log.messages]
    assert got == expected
    assert log.seed == 11 and log.scenario_toml == 'name = "t"\n'
    from sim import __version__

    assert log.package_version == __version__
    assert set(log.topics) == set(LAYER_TOPICS)
    assert log.topics["/control/epoch"].schema_name == "mfrsim.control.epoch.v1"
    assert log.topics["/control/epoch"].schema_version == 1
    assert log.topics["/control/epoch"].count == 12


def test_mcaps_own_indexed_reader_agrees(tmp_path):
    """Peer check: mcap's seeking reader (summary, indexes) reads the same messages."""
    f = tmp_path / "run.mcap"
    expected = write_run(f)
    with open(f, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(expected)
        got = [
            (ch.topic, msg.log_time, json.loads(msg.data))
            for _, ch, msg in reader.iter_messages(log_time_order=False)
        ]
        for sc in summary.schemas.values():
            assert sc.encoding == "jsonschema"
        for ch in summary.channels.values():
            assert ch.message_encoding == "json"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert got == expected
    assert meta["mfrsim"]["seed"] == "11" and meta["run_end"]["status"] == "complete"


def test_metadata_is_written_before_any_schema_channel_or_message(tmp_path):
    f = tmp_path / "run.mcap"
    write_run(f, n_epochs=2)
    with open(f, "rb") as fh:
        kinds = [type(r) for r in StreamReader(fh, emit_chunks=True).records]
    assert kinds[0] is Header
    assert kinds[1:3] == [Metadata, Metadata]
    first_data = min(kinds.index(k) for k in (Chunk, Schema, Channel, Message) if k in kinds)
    assert first_data == 3


def test_every_recorded_message_validates_against_its_schema(tmp_path):
    f = tmp_path / "run.mcap"
    write_run(f)
    log = load_log(f)
    n = 0
    for topic, info in log.topics.items():
        assert info.schema["$id"] == info.schema_name
        assert info.schema["version"] == info.schema_version
        jsonschema.Draft202012Validator.check_schema(info.schema)
        v = jsonschema.Draft202012Validator(info.schema)
        for rec in log.records(topic):
            v.validate(rec)
            n += 1
    assert n == 12 * len(LAYER_TOPICS)


def test_validation_rejects_a_bad_message_with_topic_and_field(tmp_path):
    with Recorder(tmp_path / "r.mcap", validate=True) as rec:
        bad = example_messages(0)["/control/epoch"] | {"phase": "warmup"}
        with pytest.raises(
            ValueError,
            match=r"/control/epoch breaks mfrsim\.control\.epoch\.v1 "
            r"at phase: 'warmup' is not one of",
        ):
            rec.write("/control/epoch", bad, time_s=0.0)
        with pytest.raises(ValueError, match=r"at \(message\): 'cost' is a required property"):
            rec.write(
                "/control/epoch",
                {k: v for k, v in example_messages(0)["/control/epoch"].items() if k != "cost"},
                time_s=0.0,
            )
        with pytest.raises(KeyError, match="no schema registered for topic '/nope'"):
            rec.write("/nope", {}, time_s=0.0)


def test_nan_and_bad_times_are_refused(tmp_path):
    with Recorder(tmp_path / "r.mcap") as rec:
        msg = example_messages(1)["/control/epoch"] | {"cost": float("nan")}
        with pytest.raises(ValueError, match="message on /control/epoch is not valid JSON"):
            rec.write("/control/epoch", msg, time_s=0.0)
        ok = example_messages(1)["/control/epoch"]
        with pytest.raises(ValueError, match=r"simulation time -1.0 s must be finite and >= 0"):
            rec.write("/control/epoch", ok, time_s=-1.0)
        with pytest.raises(ValueError, match="exactly one of time_s and t_ns"):
            rec.write("/control/epoch", ok)
        rec.write("/control/epoch", ok, t_ns=7)
    assert load_log(tmp_path / "r.mcap").log_time_ns("/control/epoch").tolist() == [7]


def test_log_time_is_simulation_time_in_ns(tmp_path):
    f = tmp_path / "r.mcap"
    times = [0.0, 1e-9, 0.5, 1234.000000001]
    with Recorder(f) as rec:
        for k, t in enumerate(times):
            rec.write("/control/epoch", example_messages(k)["/control/epoch"], time_s=t)
    assert load_log(f).log_time_ns("/control/epoch").tolist() == [
        0,
        1,
        500_000_000,
        1_234_000_000_001,
    ]


@pytest.mark.parametrize(
    ("exc", "status"), [(RuntimeError, "error"), (KeyboardInterrupt, "interrupted")]
)
def test_exception_inside_the_block_still_finishes_the_file(tmp_path, exc, status):
    f = tmp_path / "r.mcap"
    with pytest.raises(exc):
        with Recorder(f, flush_interval_s=None) as rec:
            for k in range(5):
                rec.write("/control/epoch", example_messages(k)["/control/epoch"], time_s=k)
            raise exc("boom")
    log = load_log(f)
    assert log.recovery.complete and log.recovery.n_messages == 5
    assert log.recovery.status == status
    if status == "error":
        assert log.metadata["run_end"]["error"] == "RuntimeError: boom"
    with open(f, "rb") as fh:  # the indexed reader works too: the summary was written
        assert make_reader(fh).get_summary().statistics.message_count == 5


def test_flush_every_messages_sets_chunk_boundaries(tmp_path):
    f = tmp_path / "r.mcap"
    with Recorder(f, flush_every_messages=7, flush_interval_s=None) as rec:
        for k in range(30):
            rec.write("/control/epoch", example_messages(k)["/control/epoch"], time_s=k)
    with open(f, "rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk)]
    # 30 messages in chunks of 7: 7, 7, 7, 7, 2
    assert len(chunks) == 5
    assert load_log(f).recovery.n_chunks == 5


def test_arrays_give_columns(tmp_path):
    f = tmp_path / "run.mcap"
    write_run(f, n_epochs=6)
    a = load_log(f).arrays("/control/epoch")
    assert a["epoch"].dtype == np.int64 and a["epoch"].tolist() == list(range(6))
    assert np.isnan(a["sinr_db"][3]) and a["sinr_db"][4] == 10.0
    assert a["log_time_ns"].tolist() == [int(round(0.5 * k * 1e9)) + 3_000_000 for k in range(6)]
    assert a["phase"].dtype == object and a["phase"][5] == "closed_loop"
    p = load_log(f).arrays("/control/plan")
    assert p["policy"].shape == (6, 10, 4)
    c = load_log(f).arrays("/physical/cpi")
    assert c["sinr_db"].shape == (6, 4) and np.isnan(c["sinr_db"][0, 1])
    m = load_log(f).arrays("/missing")
    assert list(m) == ["log_time_ns"] and m["log_time_ns"].size == 0


def test_registry_rules():
    reg = default_registry()
    assert set(reg) == set(LAYER_TOPICS)
    extra = TopicSchema(
        "/sim/progress", 1, {"type": "object", "properties": {"k": {"type": "integer"}}}
    )
    reg.register(extra)
    with pytest.raises(ValueError, match="already has mfrsim.sim.progress.v1"):
        reg.register(extra)
    with pytest.raises(ValueError, match="needs a higher version, got 1"):
        reg.register(extra, replace=True)
    reg.register(TopicSchema("/sim/progress", 2, {"type": "object"}), replace=True)
    assert reg["/sim/progress"].name == "mfrsim.sim.progress.v2"
    assert "/sim/progress" not in default_registry()  # fresh registries are independent
    with pytest.raises(ValueError, match="topic 'control/epoch' must look like"):
        TopicSchema("control/epoch", 1, {"type": "object"})
    with pytest.raises(ValueError, match="version 0 must be an int >= 1"):
        TopicSchema("/a/b", 0, {"type": "object"})
    with pytest.raises(ValueError, match="invalid JSON Schema"):
        TopicSchema("/a/b", 1, {"type": "object", "properties": {"x": {"type": "nope"}}})
    assert isinstance(reg.copy(), SchemaRegistry)


def test_engine_topics_can_be_added_to_a_recorder(tmp_path):
    f = tmp_path / "r.mcap"
    with Recorder(f, validate=True) as rec:
        rec.register(
            TopicSchema(
                "/sim/progress",
                1,
                {"type": "object", "properties": {"k": {"type": "integer"}}, "required": ["k"]},
            )
        )
        rec.write("/sim/progress", {"k": 1}, time_s=0.0)
        with pytest.raises(ValueError, match="already has messages"):
            rec.register(TopicSchema("/sim/progress", 2, {"type": "object"}), replace=True)
    assert load_log(f).records("/sim/progress") == [{"k": 1}]


def test_bad_recorder_settings():
    with pytest.raises(ValueError, match="chunk_size_bytes 0 must be an int >= 1"):
        Recorder("x.mcap", chunk_size_bytes=0)
    with pytest.raises(ValueError, match="compression 'lz5' not in"):
        Recorder("x.mcap", compression="lz5")
    with pytest.raises(ValueError, match="flush_every_messages 0 must be None or >= 1"):
        Recorder("x.mcap", flush_every_messages=0)
    with pytest.raises(RuntimeError, match="outside the 'with' block"):
        Recorder("x.mcap").write("/control/epoch", {}, time_s=0.0)


def test_not_an_mcap_file_is_a_clear_error(tmp_path):
    f = tmp_path / "x.mcap"
    f.write_bytes(b"hello world, not mcap")
    with pytest.raises(ValueError, match=r"x.mcap: not an MCAP file"):
        load_log(f)


def test_from_scenario_logs_the_resolved_scenario(tmp_path):
    from sim import load_scenario

    s = load_scenario(
        None,
        overrides=[
            "radar.array.n_elements=16",
            "radar.processing.training_cells=300",  # >= N M + 1 = 257 for 16 x 16
            "radar.modes.fine_scan.n_beams=32",
            "radar.modes.coarse_scan.n_beams=20",
        ],
        seed=77,
    )
    f = tmp_path / "run.mcap"
    with Recorder.from_scenario(f, s, flush_interval_s=None) as rec:
        rec.write("/control/epoch", example_messages(0)["/control/epoch"], time_s=0.0)
    log = load_log(f)
    assert log.seed == 77
    assert log.scenario() == s


def test_runlog_doc_lists_every_layer_topic_and_metadata_key(tmp_path):
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "runlog.md").read_text()
    for topic in default_registry():
        assert f"| `{topic}` |" in text, topic
    f = tmp_path / "r.mcap"
    write_run(f, n_epochs=1)
    meta = load_log(f).metadata
    for name, keys in meta.items():
        assert f"`{name}`" in text, name
        for k in keys:
            assert f"`{k}`" in text, (name, k)


def test_ctrl_c_inside_the_mcap_writer_is_deferred_to_the_end_of_the_call(tmp_path):
    """A SIGINT delivered while mcap's Writer.add_message runs must not cut a record."""
    import os
    import signal

    f = tmp_path / "r.mcap"
    msgs = [example_messages(k)["/control/epoch"] for k in range(3)]
    with pytest.raises(KeyboardInterrupt, match="SIGINT"):
        with Recorder(f, flush_interval_s=None) as rec:
            rec.write("/control/epoch", msgs[0], time_s=0.0)
            real = rec._writer.add_message
            state = {"inside": None}

            def interrupted_add_message(*a, **kw):
                os.kill(os.getpid(), signal.SIGINT)  # handler runs here, mid-call
                state["inside"] = True  # reached: the interrupt did not stop this call
                return real(*a, **kw)

            rec._writer.add_message = interrupted_add_message
            rec.write("/control/epoch", msgs[1], time_s=1.0)
            rec.write("/control/epoch", msgs[2], time_s=2.0)  # never reached
    assert state["inside"] is True
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    log = load_log(f)
    assert log.recovery.complete and log.recovery.status == "interrupted"
    assert log.records("/control/epoch") == [_plain(m) for m in msgs[:2]]
