"""Outputs of ``convert`` and ``infer`` on the demo recording match digests recorded earlier.

A refactor must not change what afford-logs writes. The digests cover every message (topic,
log time, payload) and the metadata records; the stage timings of ``/afford/frame`` vary run to
run and are left out, and per-point scores are compared at 1e-4 (the model's float sums may
differ in the last bits between CPUs). Re-record the digests only in a commit that changes the
output on purpose and says so.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

DEMO_LABELS = "grasp, contain, wrap_grasp, pourable, support, cut"

# Recorded on the behaviour of commit 7fe37b8 (before the code-health refactor of issue 10).
CONVERT_DIGEST = "9b7891c94f17feee11ca4b603b9761b281e4f91d063cd096217957ec90fa9974"
INFER_DIGEST = "a4cd53bb39363f19835189f9356b246277d2eb0ab1dbc59c94c6dec5034ca85b"

_FIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def _canonical(value: object) -> object:
    """Turn a decoded ROS 2 message into plain JSON-able data (floats rounded to 1e-6)."""
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, (bytes, bytearray, memoryview)):
        return hashlib.sha256(bytes(value)).hexdigest()
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return _canonical(value.tolist())
    if hasattr(value, "__slots__") or hasattr(value, "__dict__"):
        names = getattr(value, "__slots__", None) or sorted(vars(value))
        return {n: _canonical(getattr(value, n)) for n in names if not n.startswith("_")}
    return value


def _cloud_digest(msg: object) -> str:
    """Digest of a PointCloud2: integer fields exact, float fields rounded to 1e-4."""
    fields = msg.fields  # type: ignore[attr-defined]
    dtype = np.dtype(
        {
            "names": [f.name for f in fields],
            "formats": [_FIELD_DTYPES[f.datatype] for f in fields],
            "offsets": [f.offset for f in fields],
            "itemsize": msg.point_step,  # type: ignore[attr-defined]
        }
    )
    arr = np.frombuffer(bytes(msg.data), dtype=dtype)  # type: ignore[attr-defined]
    h = hashlib.sha256()
    h.update(json.dumps([(f.name, f.datatype, f.offset) for f in fields]).encode())
    h.update(json.dumps(_canonical(msg.header)).encode())  # type: ignore[attr-defined]
    for name in arr.dtype.names or ():
        col = arr[name]
        if col.dtype.kind == "f":
            col = np.round(col.astype(np.float64), 4)
        h.update(name.encode())
        h.update(np.ascontiguousarray(col).tobytes())
    return h.hexdigest()


def output_digest(path: Path) -> str:
    """Return one sha256 over the metadata and every message of an MCAP (see module doc)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    h = hashlib.sha256()
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for meta in reader.iter_metadata():
            h.update(json.dumps([meta.name, sorted(meta.metadata.items())]).encode())
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            h.update(f"{channel.topic}|{schema.name}|{message.log_time}|".encode())
            if channel.topic == "/afford/frame":
                decoded = _canonical(reader_decode(reader, schema, channel, message))
                assert isinstance(decoded, dict)
                decoded.pop("timings", None)
                h.update(json.dumps(decoded, sort_keys=True).encode())
            elif channel.topic == "/afford/points":
                h.update(_cloud_digest(reader_decode(reader, schema, channel, message)).encode())
            else:
                h.update(hashlib.sha256(message.data).digest())
    return h.hexdigest()


def reader_decode(reader: object, schema: object, channel: object, message: object) -> object:
    """Decode one message with mcap_ros2 (the schema text stored in the file)."""
    from mcap_ros2.decoder import DecoderFactory

    decoder = DecoderFactory().decoder_for(channel.message_encoding, schema)  # type: ignore[attr-defined]
    assert decoder is not None
    return decoder(message.data)  # type: ignore[attr-defined]


@pytest.fixture(scope="module")
def demo_outputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from afford_logs.cli.main import main as cli_main

    d = tmp_path_factory.mktemp("digest")
    rec, conv, inf = d / "synthetic.bag", d / "convert.mcap", d / "infer.mcap"
    runner = CliRunner()
    for args in (
        ["synth", "recording", str(rec), "--layout", "realsense-ros1", "--frames", "12",
         "--objects", "3", "--seed", "1"],
        ["convert", str(rec), "-o", str(conv)],
        ["infer", str(rec), "-o", str(inf), "--labels", DEMO_LABELS, "--quiet"],
    ):  # fmt: skip
        result = runner.invoke(cli_main, args, catch_exceptions=False)
        assert result.exit_code == 0, result.output
    return {"convert": conv, "infer": inf}


def test_convert_output_matches_recorded_digest(demo_outputs: dict[str, Path]) -> None:
    assert output_digest(demo_outputs["convert"]) == CONVERT_DIGEST


def test_infer_output_matches_recorded_digest(demo_outputs: dict[str, Path]) -> None:
    assert output_digest(demo_outputs["infer"]) == INFER_DIGEST
