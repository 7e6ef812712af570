"""batch on a real local Ray cluster (2 CPUs, started once for the module) over real recordings.

The fleet folder holds three synthetic recordings of different layouts (realsense-ros ROS 1
bag, realsense-ros ROS 2 rosbag2 folder, RealSense SDK .db3), a corrupt bag and a text file.
Each batch output is compared with what ``infer_recording`` writes for the same recording. One
test runs the CLI in its own process group and presses Ctrl-C (SIGINT to the group).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from afford_logs.batch import (
    MANIFEST_NAME,
    connect_ray,
    find_recordings,
    plan_items,
    read_manifest,
    run_batch,
)
from afford_logs.errors import ConfigError, RecordingError

LABELS = "grasp, contain, cut"
QUERY = ["grasp", "contain", "cut", "none"]
SCENE = {"objects": 2, "seed": 3, "width": 320, "height": 240, "progress": False}


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[Any]:
    """One local Ray cluster for the module; batch calls in this process reuse it."""
    session = connect_ray(num_cpus=2)
    yield session
    session.close()


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from afford_logs.data.scenes import synth_recording

    root = tmp_path_factory.mktemp("fleet")
    (root / "robot2").mkdir()
    synth_recording(root / "a.bag", layout="realsense-ros1", frames=2, **SCENE)
    synth_recording(root / "robot2" / "b", layout="realsense-ros2", frames=2, **SCENE)
    synth_recording(root / "c.db3", layout="sdk-db3", frames=2, **SCENE)
    (root / "broken.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 8)
    (root / "notes.txt").write_text("not a recording\n")
    return root


# ---------------------------------------------------------------- finding and naming


def test_find_recordings_takes_each_layout_once(fleet: Path, tmp_path: Path) -> None:
    out = fleet / "out"
    out.mkdir(exist_ok=True)
    (out / "old-afford.mcap").write_bytes(b"")  # outputs of an earlier run are not inputs
    (fleet / ".a-afford.mcap.1234abcd.partial").write_bytes(b"")
    try:
        found = find_recordings(sources=[fleet], exclude=[out])
    finally:
        (out / "old-afford.mcap").unlink()
        (fleet / ".a-afford.mcap.1234abcd.partial").unlink()
    names = [p.relative_to(fleet).as_posix() for p in found]
    # the rosbag2 folder is one recording; its .db3 storage file is not searched on its own
    assert names == ["a.bag", "broken.bag", "c.db3", "robot2/b"]
    # a file given directly is taken whatever its name; duplicates collapse
    direct = find_recordings(sources=[fleet / "notes.txt", fleet / "a.bag", fleet / "a.bag"])
    assert direct == [fleet / "a.bag", fleet / "notes.txt"]
    with pytest.raises(RecordingError, match="missing.bag does not exist"):
        find_recordings(sources=[tmp_path / "missing.bag"])


def test_largest_recordings_go_first(fleet: Path, tmp_path: Path) -> None:
    """Workers take the largest recording left (a rosbag2 folder: its files together), so
    that a long one does not start last; ties and unreadable sources keep their order."""
    from afford_logs.batch import largest_first
    from afford_logs.batch_worker import BatchItem

    srcs = [fleet / "broken.bag", fleet / "a.bag", fleet / "robot2" / "b", fleet / "c.db3"]
    srcs += [tmp_path / "gone.bag", tmp_path / "also-gone.bag"]
    items = [BatchItem(src=s, dst=tmp_path / f"{k}.mcap") for k, s in enumerate(srcs)]
    size = {
        k: sum(f.stat().st_size for f in s.rglob("*")) if s.is_dir() else s.stat().st_size
        for k, s in enumerate(srcs[:4])
    }
    order = largest_first(items)
    assert sorted(order) == list(range(6)) and order[-2:] == [4, 5]
    assert [size[k] for k in order[:4]] == sorted(size.values(), reverse=True)
    assert order[3] == 0  # the 2 KB broken file


def test_output_names_and_name_clash(tmp_path: Path) -> None:
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "metadata.yaml").write_text("")
    items = plan_items(
        recordings=[tmp_path / "run.bag", tmp_path / "x"], out_dir=tmp_path, rrd=True
    )
    assert [(i.dst.name, i.rrd.name if i.rrd else None) for i in items] == [
        ("run-afford.mcap", "run-afford.rrd"),
        ("x-afford.mcap", "x-afford.rrd"),
    ]
    with pytest.raises(ConfigError, match=r"run.bag and .*run.db3 would both write run-afford"):
        plan_items(recordings=[tmp_path / "run.bag", tmp_path / "run.db3"], out_dir=tmp_path)


def test_bad_options_fail_before_ray_starts(fleet: Path, tmp_path: Path) -> None:
    (tmp_path / "a-afford.mcap").write_bytes(b"x")
    with pytest.raises(ConfigError, match="1 of 4 outputs already exist .* --resume"):
        run_batch(sources=[fleet], out_dir=tmp_path, labels=LABELS)
    with pytest.raises(ConfigError, match="pick one"):
        run_batch(sources=[fleet], out_dir=tmp_path, labels=LABELS, resume=True, force=True)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="no recordings found in .*empty"):
        run_batch(sources=[tmp_path / "empty"], out_dir=tmp_path / "out", labels=LABELS)


def test_leftovers_of_a_killed_writer_are_removed(tmp_path: Path) -> None:
    from afford_logs.atomic import remove_leftovers

    dst = tmp_path / "run[1]-afford.mcap"  # glob characters in the name stay literal
    code = (
        "import os, signal, sys; from afford_logs.atomic import atomic_output\n"
        "with atomic_output(sys.argv[1]) as tmp:\n"
        "    tmp.write_bytes(b'half'); os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(dst)], timeout=60)
    (tmp_path / ".other-afford.mcap.1234abcd.partial").write_bytes(b"not ours")
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 2 and not dst.exists()
    assert [p.parent for p in remove_leftovers(dst)] == [tmp_path]
    assert [p.name for p in tmp_path.iterdir()] == [".other-afford.mcap.1234abcd.partial"]


# ---------------------------------------------------------------- on the cluster


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return [
            (ch.topic, m.log_time, bytes(m.data))
            for _, ch, m in make_reader(f).iter_messages(log_time_order=True)
        ]


def _cloud(raw: bytes) -> np.ndarray:
    from afford_logs.io.pointcloud2 import decode_pointcloud2

    return decode_pointcloud2(raw)[0]


def _assert_same_output(got: Path, want: Path, *, frames_in: int = 2) -> None:
    """Same messages, same frames and labels; per-point scores equal to 1e-4 (thread counts
    differ between the worker and this process, so float sums may differ in the last bits)."""
    from afford_logs.io.afford_msgs import FRAME_MSGTYPE, afford_typestore
    from afford_logs.io.ros_msgs import header_stamp_ns

    def decode_frame(raw: bytes) -> Any:
        return afford_typestore().deserialize_cdr(raw, FRAME_MSGTYPE)

    a, b = _messages(got), _messages(want)
    assert [(t, lt) for t, lt, _ in a] == [(t, lt) for t, lt, _ in b]
    frames = 0
    for (topic, _, raw_a), (_, _, raw_b) in zip(a, b, strict=True):
        if topic == "/afford/frame":
            fa, fb = decode_frame(raw_a), decode_frame(raw_b)
            assert list(fa.labels) == list(fb.labels) == QUERY
            assert (header_stamp_ns(fa.header), fa.frame_index) == (
                header_stamp_ns(fb.header),
                fb.frame_index,
            )
            assert [(o.id, o.point_count) for o in fa.objects] == [
                (o.id, o.point_count) for o in fb.objects
            ]
            frames += 1
        elif topic == "/afford/points":
            ca, cb = _cloud(raw_a), _cloud(raw_b)
            assert ca.dtype == cb.dtype and len(ca) == len(cb) > 0
            for name in ca.dtype.names or ():
                if ca[name].dtype.kind == "f":
                    assert np.allclose(ca[name], cb[name], atol=1e-4), name
                else:
                    assert (ca[name] == cb[name]).all(), name
        else:
            assert raw_a == raw_b, topic
    assert frames == frames_in


def test_batch_outputs_manifest_and_resume(
    ray_cluster: Any, fleet: Path, tiny_model: Path, tmp_path: Path
) -> None:
    """Acceptance: 3 complete outputs equal to infer's, 4 manifest rows, non-zero exit; resume."""
    from afford_logs.cli.main import main
    from afford_logs.infer import infer_recording
    from afford_logs.model.runtime import load_inference_predictor

    out = tmp_path / "out"
    args = ["batch", str(fleet), "-o", str(out), "--labels", LABELS, "--model", str(tiny_model)]
    began = time.time()
    res = CliRunner().invoke(main, [*args, "--workers", "2", "--quiet"])
    assert res.exit_code == 1, res.output
    assert "3 ok, 0 skipped, 1 failed" in res.output
    assert "error: 1 of 4 recordings failed" in res.output

    rows = {Path(r["source"]).name: r for r in read_manifest(out / MANIFEST_NAME)}
    assert sorted(rows) == ["a.bag", "b", "broken.bag", "c.db3"]
    broken = rows.pop("broken.bag")
    assert broken["status"] == "failed" and broken["frames"] == 0
    assert "broken.bag cannot be read as a ROS 1 bag" in broken["error"]
    assert not (out / "broken-afford.mcap").exists()
    predictor = load_inference_predictor(tiny_model)  # what infer loads
    for name, row in rows.items():
        assert row["status"] == "ok" and row["error"] is None, row
        assert row["frames"] == 2 and len(row["objects_per_frame"]) == 2, row
        assert min(row["objects_per_frame"]) >= 1 and row["seconds"] > 0
        stem = Path(name).stem
        assert row["output"] == str(out / f"{stem}-afford.mcap")
        want = tmp_path / f"{stem}-infer.mcap"
        infer_recording(
            src=row["source"], dst=want, labels=LABELS, predictor=predictor, progress=False
        )
        _assert_same_output(Path(row["output"]), want)
    assert len({r["worker"] for r in rows.values()} | {broken["worker"]}) == 2  # both worked
    assert all(began <= r["started"] <= time.time() for r in [*rows.values(), broken])
    assert sorted(p.name for p in out.iterdir()) == [
        "a-afford.mcap", "b-afford.mcap", "c-afford.mcap", MANIFEST_NAME,
    ]  # fmt: skip

    # --resume: the three complete outputs are checked and skipped, the corrupt file fails again
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.glob("*.mcap")}
    res = CliRunner().invoke(main, [*args, "--resume", "--quiet"])
    assert res.exit_code == 1, res.output
    assert "0 ok, 3 skipped, 1 failed" in res.output
    rows2 = {Path(r["source"]).name: r for r in read_manifest(out / MANIFEST_NAME)}
    assert len(rows2) == 4 and rows2["broken.bag"]["status"] == "failed"
    for name in rows:
        assert rows2[name]["status"] == "skipped", rows2[name]
        assert "complete" in rows2[name]["note"] and rows2[name]["frames"] == 2
        assert rows2[name]["objects_per_frame"] == rows[name]["objects_per_frame"]
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.mcap")} == mtimes

    # an output damaged after the run, or written for other labels, is not complete: the
    # worker (called here without Ray, it is a plain class) runs the recording again
    from afford_logs.batch import BatchItem, Status
    from afford_logs.batch_worker import InferWorker
    from afford_logs.io.infer_output import check_infer_output

    with pytest.raises(RecordingError, match="written for labels grasp, contain, cut, none"):
        check_infer_output(out / "a-afford.mcap", labels=["grasp", "none"])
    damaged = out / "c-afford.mcap"
    damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])
    with pytest.raises(RecordingError, match="c-afford.mcap"):
        check_infer_output(damaged, labels=QUERY)
    import torch

    threads = torch.get_num_threads()  # the worker limits its process; this one is pytest's
    worker = InferWorker(
        labels=QUERY, model=str(tiny_model), device="cpu", stride=1, max_frames=None, threads=1
    )
    try:
        row = worker.run(BatchItem(src=fleet / "c.db3", dst=damaged), resume=True, force=False)
    finally:
        torch.set_num_threads(threads)
    assert row.status is Status.OK and row.frames == 2, row
    assert "ran it again" in (row.note or "") and "c-afford.mcap" in (row.note or "")
    assert check_infer_output(damaged, labels=QUERY).frames == 2
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []


def test_a_free_worker_helps_the_recording_still_running(
    ray_cluster: Any, tiny_model: Path, tmp_path: Path
) -> None:
    """One recording, 2 workers: the second, with nothing to start, is lent to the first and
    cuts and predicts some of its frames; the output is the same as infer's."""
    from afford_logs.data.scenes import synth_recording
    from afford_logs.infer import infer_recording
    from afford_logs.model.runtime import load_inference_predictor

    src = tmp_path / "src"
    src.mkdir()
    synth_recording(src / "long.bag", layout="realsense-ros1", frames=12, **SCENE)
    summary = run_batch(
        sources=[src], out_dir=tmp_path / "out", labels=LABELS, model=tiny_model, workers=2,
        progress=False,
    )  # fmt: skip
    assert summary.workers == 2  # more workers than recordings: the other one helps
    (row,) = summary.rows
    assert row.status.value == "ok" and row.frames == 12, row
    assert 1 <= row.helped_frames < 12, row  # some there, some here
    assert row.note is None and row.failed_helpers == []
    assert read_manifest(summary.manifest)[0]["helped_frames"] == row.helped_frames
    want = tmp_path / "infer.mcap"
    predictor = load_inference_predictor(tiny_model)
    infer_recording(
        src=src / "long.bag", dst=want, labels=LABELS, predictor=predictor, progress=False
    )
    _assert_same_output(Path(row.output), want, frames_in=12)


def test_frames_of_a_helper_that_died_are_predicted_by_the_run(
    ray_cluster: Any, tiny_model: Path, tmp_path: Path
) -> None:
    """RayHelpers over a worker whose process is gone: each frame sent to it comes back as a
    failure, the run predicts it itself and sends it no more; infer's output."""
    import ray

    from afford_logs.batch import _WorkerPool
    from afford_logs.batch_worker import RayHelpers
    from afford_logs.data.scenes import synth_recording
    from afford_logs.infer import infer_recording

    src = tmp_path / "rec.bag"
    synth_recording(src, layout="realsense-ros1", frames=3, **SCENE)
    options = {"labels": QUERY, "model": str(tiny_model), "device": "cpu", "stride": 1,
               "max_frames": None, "threads": 1}  # fmt: skip
    pool = _WorkerPool(ray, 1, 1, options, count_frames=False)
    (helper,) = pool.idle
    ray.get(helper.describe.remote())  # started, then killed
    ray.kill(helper)
    helpers = RayHelpers([helper])
    got, want = tmp_path / "helped.mcap", tmp_path / "alone.mcap"
    kw: dict[str, Any] = {"labels": LABELS, "model": tiny_model, "progress": False}
    infer_recording(src=src, dst=got, pipelined=False, helpers=helpers, **kw)
    infer_recording(src=src, dst=want, pipelined=False, **kw)
    assert helpers.helped == 0 and helpers.failed == {id(helper)}
    assert helpers.failed_keys == {helper._actor_id.hex()} and len(helpers.errors) == 1
    _assert_same_output(got, want, frames_in=3)


def _pool(ray: Any, n: int, model: Path, **more: Any) -> Any:
    from afford_logs.batch import _WorkerPool

    options = {"labels": QUERY, "model": str(model), "device": "cpu", "stride": 1}
    options |= {"max_frames": None, "threads": 1, **more}
    return _WorkerPool(ray, n, 1, options, count_frames=False)


def test_the_driver_lends_no_more_a_helper_that_failed(
    ray_cluster: Any, tiny_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A running recording takes as many helpers as HELPERS_PER_RECORDING lets it; one that
    failed it (here: its process gone) is not back among the idle workers when the recording
    ends, the others are; the row says why its frames were done by its own worker."""
    import ray

    import afford_logs.batch as batch
    from afford_logs.batch_worker import BatchItem
    from afford_logs.data.scenes import synth_recording

    src = tmp_path / "rec.bag"
    synth_recording(src, layout="realsense-ros1", frames=12, **SCENE)
    pool = _pool(ray, 2, tiny_model, warm=True)
    try:
        runner, helper = pool.idle
        ray.get([runner.describe.remote(), helper.describe.remote()])  # both started
        pool.idle = [helper, runner]  # submit takes the last
        pool.submit(
            0, BatchItem(src=src, dst=tmp_path / "rec-afford.mcap"), resume=False, force=False
        )
        monkeypatch.setattr(batch, "HELPERS_PER_RECORDING", 0)
        pool.lend_idle()
        assert pool.idle == [helper] and pool.lent == {}  # none to lend with a cap of 0
        monkeypatch.setattr(batch, "HELPERS_PER_RECORDING", 3)
        ray.kill(helper)
        pool.lend_idle()
        assert pool.idle == [] and list(pool.lent.values()) == [[helper]]
        done = []
        while not done:
            done = pool.wait(timeout_s=10)
        ((index, row, crash),) = done
        assert (index, crash, row.status.value, row.frames) == (0, None, "ok", 12)
        assert row.helped_frames == 0 and row.failed_helpers == [helper._actor_id.hex()]
        assert row.note and row.note.startswith("a helper failed (")
        assert "failed_helpers" not in row.as_dict()
        assert pool.idle == [runner] and pool.lent == {}  # the failed one is gone
    finally:
        pool.kill()


def test_a_worker_whose_model_fails_to_load_says_why_in_its_rows(
    ray_cluster: Any, tmp_path: Path
) -> None:
    """Loading the model when the worker starts (no --resume) does not kill the actor when it
    fails: the recording's row has the checkpoint's error, as a cold worker's would."""
    import ray

    from afford_logs.batch_worker import BatchItem

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    pool = _pool(ray, 1, bad, warm=True)
    try:
        (worker,) = pool.idle
        item = BatchItem(src=tmp_path / "missing.bag", dst=tmp_path / "out.mcap")
        row = ray.get(worker.run.remote(item, resume=False, force=False))
        assert row.status.value == "failed" and "bad.pt" in row.error, row
        assert ray.get(worker.describe.remote())["warm"] is False
    finally:
        pool.kill()


def test_a_helper_that_does_not_answer_in_time_is_dropped(
    ray_cluster: Any, tiny_model: Path, tmp_path: Path
) -> None:
    """A helper busy with a recording of its own (as a stalled one would be) does not answer
    within the timeout: the run predicts the frame itself, sends it no more, and writes
    infer's output."""
    import ray

    from afford_logs.batch import _WorkerPool
    from afford_logs.batch_worker import BatchItem, RayHelpers
    from afford_logs.data.scenes import synth_recording
    from afford_logs.infer import infer_recording

    src, busy = tmp_path / "rec.bag", tmp_path / "busy.bag"
    synth_recording(src, layout="realsense-ros1", frames=3, **SCENE)
    synth_recording(busy, layout="realsense-ros1", frames=6, **SCENE)
    options = {"labels": QUERY, "model": str(tiny_model), "device": "cpu", "stride": 1,
               "max_frames": None, "threads": 1}  # fmt: skip
    pool = _WorkerPool(ray, 1, 1, options, count_frames=False)
    (helper,) = pool.idle
    try:
        running = helper.run.remote(
            BatchItem(src=busy, dst=tmp_path / "busy.mcap"), resume=False, force=False
        )
        helpers = RayHelpers([helper], timeout_s=0.05)
        got, want = tmp_path / "helped.mcap", tmp_path / "alone.mcap"
        kw: dict[str, Any] = {"labels": LABELS, "model": tiny_model, "progress": False}
        infer_recording(src=src, dst=got, pipelined=False, helpers=helpers, **kw)
        assert helpers.helped == 0 and helpers.failed == {id(helper)}
        assert len(helpers.errors) == 1  # one wait: its other frame was taken only if in
        assert ray.get(running).status.value == "ok"  # its own recording went on
    finally:
        pool.kill()
    infer_recording(src=src, dst=want, pipelined=False, **kw)
    _assert_same_output(got, want, frames_in=3)


def test_no_more_workers_than_the_recordings_can_use() -> None:
    """On a cluster of 64 CPUs: one per CPU for a large batch, as asked up to what fits, and
    for a few recordings each with its helpers, no more (workers of 2 CPUs take none)."""
    from afford_logs.batch import HELPERS_PER_RECORDING, _worker_count

    class Cluster:  # the one thing _worker_count asks of Ray, of a cluster bigger than this
        def cluster_resources(self) -> dict[str, float]:
            return {"CPU": 64.0}

    per = 1 + HELPERS_PER_RECORDING
    assert _worker_count(Cluster(), None, 1, 100) == 64
    assert _worker_count(Cluster(), 8, 1, 100) == 8
    assert _worker_count(Cluster(), 200, 1, 100) == 64
    assert _worker_count(Cluster(), None, 1, 3) == 3 * per
    assert _worker_count(Cluster(), 40, 1, 3) == 3 * per
    assert _worker_count(Cluster(), None, 2, 100) == 32
    assert _worker_count(Cluster(), None, 2, 3) == 3
    with pytest.raises(ConfigError, match="no room for a worker of 128 CPUs"):
        _worker_count(Cluster(), None, 128, 3)


def test_workers_of_several_cpus_are_never_more_than_recordings(
    ray_cluster: Any, tiny_model: Path, tmp_path: Path
) -> None:
    """A worker of 2 CPUs runs infer's own pipeline and takes no helpers: 1 recording, 1."""
    from afford_logs.data.scenes import synth_recording

    src = tmp_path / "src"
    src.mkdir()
    synth_recording(src / "one.bag", layout="realsense-ros1", frames=1, **SCENE)
    summary = run_batch(
        sources=[src], out_dir=tmp_path / "out", labels=LABELS, model=tiny_model,
        cpus_per_worker=2, progress=False,
    )  # fmt: skip
    assert summary.workers == 1 and summary.rows[0].helped_frames == 0


@pytest.fixture(scope="module")
def cached_model(tiny_model: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``tiny_model`` with embeddings of QUERY's labels cached in it (no text encoder to run)."""
    import torch

    obj = torch.load(tiny_model, weights_only=True)
    vectors = torch.randn(len(QUERY), 384, generator=torch.Generator().manual_seed(1))
    obj["label_embeddings"] = {"labels": list(QUERY), "embeddings": vectors}
    path = tmp_path_factory.mktemp("cached") / "cached.pt"
    torch.save(obj, path)
    return path


def _described(
    model: Path,
    workers: int,
    cpus: int,
    run: Any | None = None,
    runtime: str = "auto",
    **more: Any,
) -> tuple[list[dict[str, Any]], list[Any]]:
    """``describe()`` of each worker of a fresh pool (after it ran ``run``, a BatchItem, if
    given), and the rows of those runs; the pool is killed after."""
    import ray

    from afford_logs.batch import _WorkerPool

    options = {"labels": QUERY, "model": str(model), "device": "cpu", "stride": 1}
    options |= {"max_frames": None, "threads": cpus, "runtime": runtime, **more}
    pool = _WorkerPool(ray, workers, cpus, options)
    try:
        rows = (
            [ray.get(w.run.remote(run, resume=False, force=False)) for w in pool.idle]
            if run
            else []
        )
        return ray.get([w.describe.remote() for w in pool.idle]), rows
    finally:
        pool.kill()


def test_each_worker_holds_one_thread(
    ray_cluster: Any, cached_model: Path, fleet: Path, tmp_path: Path
) -> None:
    """N workers on N cores: torch, OpenMP and BLAS keep to the CPUs each one holds; with the
    numpy model and the labels cached in the checkpoint, a worker never imports torch."""
    from afford_logs.batch_worker import BatchItem

    seen, _ = _described(cached_model, 2, 1)
    assert [s["torch_threads"] for s in seen] == [None, None]  # nothing imported torch
    assert [s["warm"] for s in seen] == [False, False]  # --resume's: the model when needed
    (warm,), _ = _described(cached_model, 1, 1, warm=True)  # batch's, without --resume
    assert warm["warm"] and warm["runtime"] == "numpy" and warm["torch_threads"] is None
    assert [s["blas_threads"] for s in seen] == [[1], [1]]
    assert [s["omp_num_threads"] for s in seen] == ["1", "1"]
    assert len({s["worker"] for s in seen}) == 2
    # and still once a recording has run in the worker, on the numpy model
    item = BatchItem(src=fleet / "a.bag", dst=tmp_path / "a-afford.mcap")
    (after,), (row,) = _described(cached_model, 1, 1, run=item)
    assert row.status.value == "ok"
    assert (after["runtime"], after["torch_threads"], after["blas_threads"]) == ("numpy", None, [1])
    # a label the checkpoint does not cache: the driver encodes it once, the workers take it
    from afford_logs.batch import _label_embeddings
    from afford_logs.model.text import get_text_encoder

    labels = [*QUERY, "hold it by the rim"]
    texts = _label_embeddings(cached_model, labels, runtime="auto", device="cpu")
    assert texts is not None and list(texts) == ["hold it by the rim"]
    want = get_text_encoder("minilm").encode(["hold it by the rim"])[0].numpy()
    np.testing.assert_allclose(texts["hold it by the rim"], want, atol=1e-6)
    assert _label_embeddings(cached_model, QUERY, runtime="auto", device="cpu") is None
    assert _label_embeddings(cached_model, labels, runtime="torch", device="cpu") is None
    item = BatchItem(src=fleet / "a.bag", dst=tmp_path / "a-new-label.mcap")
    (after,), (row,) = _described(cached_model, 1, 1, run=item, labels=labels, embeddings=texts)
    assert row.status.value == "ok", row.error
    assert (after["runtime"], after["torch_threads"]) == ("numpy", None)
    # on the torch model, torch keeps to the worker's CPUs too
    item = BatchItem(src=fleet / "a.bag", dst=tmp_path / "a-torch.mcap")
    (after,), (row,) = _described(cached_model, 1, 1, run=item, runtime="torch")
    assert row.status.value == "ok"
    assert (after["runtime"], after["torch_threads"], after["blas_threads"]) == ("torch", 1, [1])
    # and a worker of 2 CPUs gets 2 of each
    item = BatchItem(src=fleet / "a.bag", dst=tmp_path / "a-wide.mcap")
    (wide,), _ = _described(cached_model, 1, 2, run=item, runtime="torch")
    assert (wide["torch_threads"], wide["blas_threads"], wide["omp_num_threads"]) == (2, [2], "2")


def test_a_worker_sets_the_blas_its_process_loaded_before_it() -> None:
    """A Ray worker process has numpy (and its BLAS) loaded before the actor starts, with the
    driver's environment: OMP_NUM_THREADS=1 there left a worker of 2 CPUs 1 BLAS thread."""
    code = (
        "import numpy\n"
        "from afford_logs.batch_worker import InferWorker\n"
        "w = InferWorker(labels=('grasp',), model=None, device='cpu', stride=1, max_frames=None,"
        " threads=2)\n"
        "print(w.describe()['blas_threads'])\n"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[2]"


def test_joins_a_running_cluster_and_leaves_it_running(
    ray_cluster: Any, fleet: Path, tiny_model: Path, tmp_path: Path
) -> None:
    """--address: another process joins this module's cluster (as `ray start --head` would
    serve it), runs there and does not stop it."""
    import ray

    address = ray.get_runtime_context().gcs_address
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "afford_logs.cli.main", "batch", str(fleet / "a.bag")]
    cmd += ["-o", str(out), "--labels", LABELS, "--model", str(tiny_model), "--quiet"]
    res = subprocess.run(
        [*cmd, "--address", address], capture_output=True, text=True, timeout=300,
        env=dict(os.environ, RAY_USAGE_STATS_ENABLED="0"),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    # a worker per CPU of the cluster: the one with no recording of its own helps the other
    assert f"1 recording on 2 workers (Ray cluster at {address}, 2 CPUs)" in res.stdout
    (row,) = read_manifest(out / MANIFEST_NAME)
    assert row["status"] == "ok" and row["frames"] == 2
    assert ray.cluster_resources().get("CPU") == 2  # the cluster it joined is still up


# ---------------------------------------------------------------- Ctrl-C


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (Ray's gcs_server, raylet and workers of a local cluster)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        kids = children.get(todo.pop(), [])
        out += kids
        todo += kids
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def test_an_output_renamed_just_before_ctrl_c_is_ok_in_the_manifest(
    fleet: Path, tiny_model: Path, tmp_path: Path
) -> None:
    """A worker that renamed its output as Ctrl-C came: its row never reached the driver, but
    the output is complete and was written by this run, so the manifest says ok, not failed.
    One written before the run (an old output --force was to replace) does not count."""
    import shutil

    from afford_logs.batch import _mark_unfinished
    from afford_logs.batch_worker import BatchItem
    from afford_logs.infer import infer_recording

    began = time.time()
    done = BatchItem(src=fleet / "a.bag", dst=tmp_path / "a-afford.mcap")
    infer_recording(src=done.src, dst=done.dst, labels=LABELS, model=tiny_model, progress=False)
    old = BatchItem(src=fleet / "b", dst=tmp_path / "b-afford.mcap")
    shutil.copy(done.dst, old.dst)
    os.utime(old.dst, (began - 60, began - 60))
    missing = BatchItem(src=fleet / "c.db3", dst=tmp_path / "c-afford.mcap")
    rows: dict[int, Any] = {}
    _mark_unfinished(
        [done, old, missing], rows, began=began, labels=QUERY, stride=1, max_frames=None
    )
    assert rows[0].status.value == "ok" and rows[0].frames == 2 and rows[0].error is None
    assert "interrupted" in rows[0].note and len(rows[0].objects_per_frame) == 2
    for row in (rows[1], rows[2]):
        assert row.status.value == "failed" and "interrupted (Ctrl-C)" in row.error


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find Ray's processes")
def test_ctrl_c_stops_the_cluster_and_leaves_no_partial_output(
    tiny_model: Path, tmp_path: Path
) -> None:
    from afford_logs.data.scenes import synth_recording
    from afford_logs.io.infer_output import check_infer_output

    src = tmp_path / "src"
    src.mkdir()
    for name in ("p", "q", "r"):
        synth_recording(src / f"{name}.bag", layout="realsense-ros1", frames=8, **SCENE)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "afford_logs.cli.main", "batch", str(src), "-o", str(out)]
    cmd += ["--labels", LABELS, "--model", str(tiny_model), "--workers", "2", "--quiet"]
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    # A terminal's Ctrl-C sends SIGINT to the whole foreground process group, Ray's included.
    proc = subprocess.Popen(
        cmd, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 150
        while not list(out.glob(".*.partial")) and proc.poll() is None:
            assert time.monotonic() < deadline, "no worker started writing"
            time.sleep(0.1)
        ray_pids = _descendants(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err.decode()
    assert b"interrupted" in err and b"Traceback" not in err
    assert len(ray_pids) >= 3  # gcs_server, raylet, workers
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in ray_pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [p for p in ray_pids if _alive(p)], "the local Ray cluster was left running"
    assert not list(out.glob(".*")), "temporary outputs left behind"
    rows = read_manifest(out / MANIFEST_NAME)
    assert len(rows) == 3 and any(r["status"] == "failed" for r in rows)
    for row in rows:
        if row["status"] == "failed":
            assert "interrupted (Ctrl-C)" in row["error"] and "--resume" in row["error"]
            assert not Path(row["output"]).exists()
        else:  # finished before the interrupt: complete under its final name
            check_infer_output(row["output"], labels=QUERY)
    json.dumps(rows)


def test_progress_bar_counts_the_frames_workers_report(
    ray_cluster: Any,
    fleet: Path,
    tiny_model: Path,
    tmp_path: Path,
    capsys: Any,
) -> None:
    """With the bar on, workers report frames to a counter actor; with it off, no counter."""
    import ray

    from afford_logs.batch import _WorkerPool

    summary = run_batch(
        sources=[fleet / "a.bag"], out_dir=tmp_path / "on", labels=LABELS, model=tiny_model,
        progress=True,
    )  # fmt: skip
    assert summary.frames == 2
    bar = capsys.readouterr().err
    assert "1/1" in bar and "frames=2" in bar, bar
    options = {"labels": QUERY, "model": str(tiny_model), "device": "cpu", "stride": 1}
    pool = _WorkerPool(ray, 1, 1, {**options, "max_frames": None, "threads": 1}, count_frames=False)
    try:
        assert pool.counter is None and pool.frames() == 0
    finally:
        pool.kill()
    # a worker's reports reach the counter actor before its row reaches the driver, those
    # sent without waiting included
    from afford_logs.batch_worker import FRAME_REPORT_S, FrameCounter, _FrameReporter

    @ray.remote(num_cpus=0)
    def report_frames(counter: Any, interval_s: float) -> None:  # another process: a worker
        report = _FrameReporter(counter, interval_s=interval_s)
        for _ in range(3):
            report(None)
        report.flush(wait=True)

    for interval_s in (FRAME_REPORT_S, 0.0):  # 0: every frame sent at once, none left pending
        for _ in range(3):
            counter = ray.remote(num_cpus=0)(FrameCounter).remote()  # fresh, still starting
            try:
                ray.get(report_frames.remote(counter, interval_s))
                assert ray.get(counter.total.remote()) == 3, interval_s
            finally:
                ray.kill(counter)


def test_a_local_cluster_of_every_cpu_says_how_many() -> None:
    """connect_ray() without num_cpus: Ray takes the machine's CPUs, and the description (and
    the object store sized from them) has the number, not None."""
    code = (
        "from afford_logs.batch import connect_ray\n"
        "s = connect_ray()\n"
        "print(s.description)\n"
        "s.close()\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
        env=dict(os.environ, RAY_USAGE_STATS_ENABLED="0"),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == f"local Ray cluster, {os.cpu_count()} CPUs"
