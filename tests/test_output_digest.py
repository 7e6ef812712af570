"""Outputs of ``convert`` and ``infer`` on the demo recording match digests recorded earlier.

A refactor must not change what afford-logs writes. The digests cover every message (topic,
log time, payload) and the metadata records; the stage timings of ``/afford/frame`` vary run to
run and are left out. Floats of the messages afford-logs computes are compared as sums to 1e-5
and each message's point labels as a histogram to a few points (float sums may differ in the
last bits between CPUs); everything else is exact. Re-record the digests only in a commit that
changes the output on purpose and says so.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

DEMO_LABELS = "grasp, contain, wrap_grasp, pourable, support, cut"

# Recorded on the behaviour of commit 7fe37b8 (before the code-health refactor of issue 10);
# the score sums were re-recorded from the same behaviour when the scores left the digest.
# Re-recorded for issue 11 (same shipped model): synthetic recordings carry a D435i
# accelerometer stream (convert and infer carry it), and infer gives the model each object in
# the gravity-aligned object frame and writes orientation / up / up_source in /afford/frame.
# INFER_DIGEST re-recorded for issue 13: the image localizer is the default (the same objects,
# their pixel sets differ at the rims); the output of the DBSCAN one is unchanged.
# Both infer digests re-recorded for issue 11's shipped model (the distilled student trained
# on shapes + scan crops): the labels and scores change, the objects do not.
# Both re-recorded for issue 13: the model's neighbourhoods at inference come from KD-trees,
# exact where float32 cdist rounded (11 of 329,286 points change label, the objects do not).
# INFER_DIGEST re-recorded for issue 13's faster image localizer: each plane's noise band is
# measured on the pixel subgrid and tested in float32 (3 of 329,286 points change object at
# a band's edge, 2 labels follow); the DBSCAN output is unchanged.
# All three re-recorded from the same code (commit cf985ac) when the floats and the labels left
# the digests: on another CPU (AMD EPYC with AVX2) that code failed all three, while the image
# localizer's score sums agreed to 1e-6 and the DBSCAN one's to 0.5 %; floats differing in
# their last bits from CPU to CPU, hashed rounded to 1e-6 or bit for bit, are the likely cause.
# Now every float of a computed message is compared as sums with a tolerance, each message's
# labels as a histogram (LABEL_FLIPS), the other integers exactly.
# Both infer sums re-recorded for issue 13's pykdtree map back: a point of an object of at most
# 2048 points (every point sampled, the sample repeated) takes the first of its copies in FPS
# order, where open3d's KD-tree took any copy (the model scores copies a little apart); the
# digests, every label and every object are unchanged, the score sums moved by up to 1.3e-5.
# Both infer sums re-recorded for the shipped model fine-tuned from the distilled one (train
# --init, 8 epochs at lr 1e-4): the labels and scores change; the digests and objects do not.
# Both infer sums and INFER_DIGEST re-recorded for the shipped model fine-tuned on partial views
# from every side (synth dataset --sides any): labels and scores change, and with them an
# object's per-frame label summary in /afford/frame of the image localizer's output (the
# per-recording dominant labels stay); objects unchanged.
# Both infer sums and INFER_DIGEST re-recorded for issue 13: objects of at most 2048 points take
# their FPS order from QuickFPS (exact FPS from another first point) instead of the plain loop;
# their samples' order, and with it labels and scores, change; the objects do not.
# Both infer sums re-recorded for issue 13: QuickFPS's tree height follows the object's size
# (6, not 7, from 20,000 to 50,000 points): the largest object's sample changes; digests do not.
# Both infer sums and INFER_DIGEST re-recorded for issue 13: the image localizer fits its planes
# on a subgrid of ~8,000 pixels (stride 6 at 640x480, was 4) and ends the plane search at a
# support-like sheet within 10 cm of the table: objects' rims move (606 of the 2.86 M object
# points of bench_infer's 100 frames change object, every object found as before), labels
# follow.
# To re-record (only in a commit that changes the output on purpose and says so):
# AFFORD_LOGS_RECORD_DIGESTS=1 pytest tests/test_output_digest.py -s, then paste the digests.
DIGESTS = Path(__file__).parent / "digests"
CONVERT_DIGEST = "a9bd2450d5142443d7f4c1a4b95ecf0a53a56892457979a87a78ace45602ff6b"
CONVERT_SUMS = DIGESTS / "convert_sums.json"
INFER_DIGEST = "c1337cb4a1e0d8788fbcb465d923bfd65b0359b8d4184a7c840235a186caad77"
INFER_SUMS = DIGESTS / "infer_sums.json"
# --localizer dbscan: the localizer of every digest before the image one became the default
# (issue 13); its output must stay what it was. Its voxel grid and DBSCAN take coordinates
# that differ in the last bits on another CPU, so its points may differ there: on that CPU
# its sums moved by up to 0.5 % (the image localizer's by 1e-6).
INFER_DIGEST_DBSCAN = "001a1a2390feb6c6424856da9265c2496cf75a1852f250d0fa88f2d40891165e"
INFER_SUMS_DBSCAN = DIGESTS / "infer_sums_dbscan.json"

_FIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def _canonical(value: object, floats: dict[str, list[float]], path: str = "") -> object:
    """Turn a decoded ROS 2 message into plain JSON-able data; its floats go to ``floats``.

    Every float is replaced by ``"f"`` in the structure that is hashed and added, under its
    field path (list positions left out), to a running [sum, sum of squares] in ``floats``:
    a value computed in float32 may differ in its last bit on another CPU, and a digest of
    rounded values then flips wherever a value lies near a rounding edge.
    """
    if isinstance(value, float):
        acc = floats.setdefault(path or "value", [0.0, 0.0])
        acc[0] += value
        acc[1] += value * value
        return "f"
    if isinstance(value, (bytes, bytearray, memoryview)):
        return hashlib.sha256(bytes(value)).hexdigest()
    if isinstance(value, (list, tuple)):
        return [_canonical(v, floats, path) for v in value]
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f":
            return _canonical(value.tolist(), floats, path)
        return hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest()
    if isinstance(value, dict):
        return {str(k): _canonical(v, floats, f"{path}.{k}".lstrip(".")) for k, v in value.items()}
    if hasattr(value, "__slots__") or hasattr(value, "__dict__"):
        names = getattr(value, "__slots__", None) or sorted(vars(value))
        return {
            n: _canonical(getattr(value, n), floats, f"{path}.{n}".lstrip("."))
            for n in names
            if not n.startswith("_")
        }
    return value


def _cloud_arrays(msg: object) -> np.ndarray:
    fields = msg.fields  # type: ignore[attr-defined]
    dtype = np.dtype(
        {
            "names": [f.name for f in fields],
            "formats": [_FIELD_DTYPES[f.datatype] for f in fields],
            "offsets": [f.offset for f in fields],
            "itemsize": msg.point_step,  # type: ignore[attr-defined]
        }
    )
    return np.frombuffer(bytes(msg.data), dtype=dtype)  # type: ignore[attr-defined]


_NOT_LABELS = ("x", "y", "z", "rgb", "rgba", "score")  # the float fields that are no label
LABEL_FLIPS = 3  # labels per message that may go to another label (ties to 1e-6, see below)


def _cloud_digest(msg: object, floats: dict[str, list[float]]) -> str:
    """Digest of a PointCloud2 but its float32 fields, whose sums go to ``floats``.

    The layout, the header, the point count and every integer field (object ids, pixel
    indices) must be identical; packed colour (``rgb``) is compared as its 32 bits. Coordinates
    and probabilities may move in the last bits (a numerically equivalent rewrite, another
    CPU's float sums), so per field their sum and sum of squares are kept to be compared with a
    tolerance. The label of each point is the argmax of its probabilities, which such last
    bits can flip where two labels tie to 1e-6 (about one point in 10^5-10^6): the labels go
    to ``floats`` as their histogram (``affordance_id.counts``), compared to a few points.
    """
    fields = msg.fields  # type: ignore[attr-defined]
    arr = _cloud_arrays(msg)
    h = hashlib.sha256()
    h.update(json.dumps([(f.name, f.datatype, f.offset) for f in fields]).encode())
    h.update(json.dumps(_canonical(msg.header, floats, "header")).encode())  # type: ignore[attr-defined]
    h.update(str(len(arr)).encode())
    label_fields = [f.name for f in fields if f.datatype == 7 and f.name not in _NOT_LABELS]
    for name in arr.dtype.names or ():
        col = arr[name]
        if name == "affordance_id":
            counts = np.bincount(col.astype(np.int64), minlength=len(label_fields))
            floats["affordance_id.counts"] = [float(c) for c in counts]
        elif name in ("rgb", "rgba") or col.dtype.kind != "f":
            h.update(name.encode())
            h.update(np.ascontiguousarray(col).tobytes())
        else:
            c = col.astype(np.float64)
            floats[name] = [float(c.sum()), float((c * c).sum())]
    return h.hexdigest()


# what afford-logs writes from its own computation: decoded and split as above; every other
# message is carried over from the input (or a copy of its bytes) and hashed as it is
_COMPUTED_TOPICS = ("/afford/frame", "/afford/points", "/camera/depth/points")


def output_digest(path: Path) -> tuple[str, list[dict[str, list[float]]]]:
    """Return a sha256 over the metadata and every message of an MCAP, and the float sums.

    See the module docstring; the second item has one entry per computed message (topics in
    ``_COMPUTED_TOPICS``), with [sum, sum of squares] per float field.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    h = hashlib.sha256()
    sums: list[dict[str, list[float]]] = []
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for meta in reader.iter_metadata():
            h.update(json.dumps([meta.name, sorted(meta.metadata.items())]).encode())
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            h.update(f"{channel.topic}|{schema.name}|{message.log_time}|".encode())
            if channel.topic not in _COMPUTED_TOPICS:
                h.update(hashlib.sha256(message.data).digest())
                continue
            floats: dict[str, list[float]] = {}
            decoded = reader_decode(reader, schema, channel, message)
            if hasattr(decoded, "fields"):
                h.update(_cloud_digest(decoded, floats).encode())
            else:
                data = _canonical(decoded, floats)
                assert isinstance(data, dict)
                data.pop("timings", None)
                floats = {k: v for k, v in floats.items() if not k.startswith("timings")}
                h.update(json.dumps(data, sort_keys=True).encode())
            sums.append(floats)
    return h.hexdigest(), sums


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
    inf_dbscan = d / "infer-dbscan.mcap"
    runner = CliRunner()
    for args in (
        ["synth", "recording", str(rec), "--layout", "realsense-ros1", "--frames", "12",
         "--objects", "3", "--seed", "1"],
        ["convert", str(rec), "-o", str(conv)],
        ["infer", str(rec), "-o", str(inf), "--labels", DEMO_LABELS, "--quiet"],
        ["infer", str(rec), "-o", str(inf_dbscan), "--labels", DEMO_LABELS, "--quiet",
         "--localizer", "dbscan"],
    ):  # fmt: skip
        result = runner.invoke(cli_main, args, catch_exceptions=False)
        assert result.exit_code == 0, result.output
    return {"convert": conv, "infer": inf, "infer-dbscan": inf_dbscan}


@pytest.mark.parametrize(
    ("output", "expected", "sums_file"),
    [
        ("convert", CONVERT_DIGEST, CONVERT_SUMS),
        ("infer", INFER_DIGEST, INFER_SUMS),
        ("infer-dbscan", INFER_DIGEST_DBSCAN, INFER_SUMS_DBSCAN),
    ],
    ids=["convert", "infer-image", "infer-dbscan"],
)
def test_output_matches_recorded_digest(
    demo_outputs: dict[str, Path], output: str, expected: str, sums_file: Path
) -> None:
    digest, sums = output_digest(demo_outputs[output])
    if os.environ.get("AFFORD_LOGS_RECORD_DIGESTS"):  # re-recording: see the comment above
        sums_file.write_text(json.dumps(sums) + "\n")
        print(f"{output}: {digest}")
    assert digest == expected
    recorded = json.loads(sums_file.read_text())
    assert len(sums) == len(recorded)
    for k, (message, ref) in enumerate(zip(sums, recorded, strict=True)):
        assert sorted(message) == sorted(ref), k
        for name, values in ref.items():
            if name.endswith(".counts"):  # a label histogram: each flip moves one point
                assert len(message[name]) == len(values), (k, name)
                moved = sum(abs(a - b) for a, b in zip(message[name], values, strict=True))
                assert moved <= 2 * LABEL_FLIPS, (k, name, message[name], values)
                continue
            total, squares = values
            assert message[name][0] == pytest.approx(total, rel=1e-5, abs=1e-3), (k, name)
            assert message[name][1] == pytest.approx(squares, rel=1e-5, abs=1e-3), (k, name)
