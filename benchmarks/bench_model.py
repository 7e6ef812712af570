"""CPU cost of the backbones side by side: ms per 2048-point cloud and s per training step.

One run measures, on this machine's CPU with torch's default threads, for ``openad_pn2``,
``openkd_student`` and ``student`` (all at the MiniLM width D = 384, cosine head over 16
labels): inference at batch 1 and batch 8 (ms per cloud, clouds already in FPS order as the
data pipeline delivers them), and one training step at batch 16 (forward, weighted NLL,
backward, Adam). The C++ FPS ordering that the pipeline does per cloud, a distillation step of
the student (teacher forward + geo/att losses) and a teacher step are timed too. Ratios are
to ``openad_pn2``. Each number is the fastest of repeated runs (the least disturbed by other
processes on a shared machine; the load average is printed); the faithful nets get fewer
repeats (slow). ``--threads N`` sets torch's CPU threads (default: torch's choice).

``--runtime`` measures only the inference runtimes of ``infer``'s model step instead: one
frame's batch of 3 FPS-ordered clouds through the shipped checkpoint (its aggregation is
named) and a student with the edge aggregation (the checkpoints before 2026-12), each in
eager torch with torch's default threads and with 1 thread (what infer's pipeline gives the
model), eager with the output layer folded into the cosine head (``AffordanceNet.log_probs``,
what infer ran on torch), the numpy student (:mod:`afford_logs.model.numpy_student`, what
infer runs now on the CPU: no torch), torch.compile and ONNX Runtime (an exported graph), 1
thread each. Every runtime's
probabilities are compared with eager torch's (max abs difference, must be <= 1e-4 to
count); the fastest that matches is the one to keep. A runtime that fails to build says why.

    python benchmarks/bench_model.py [--quick] [--runtime]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from afford_logs.model.backbones import TeacherConfig, TeacherNet, count_parameters
from afford_logs.model.distill import (
    DistillConfig,
    Distiller,
    TeacherTargets,
    anchor_neighbours,
    point_loss,
    teacher_targets,
)
from afford_logs.model.network import AffordanceNet, ModelConfig
from afford_logs.model.sampling import fps_order_batch

N = 2048
D = 384
L = 16


def clouds(b: int, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(b, N, 3)).astype(np.float32)
    pts /= np.linalg.norm(pts, axis=-1).max(axis=1)[:, None, None]
    order = fps_order_batch(pts)
    return torch.from_numpy(np.take_along_axis(pts, order[..., None], axis=1).copy())


CPU: list[tuple[str, float]] = []


def timed(fn, repeats: int, name: str = "") -> float:
    """Return the fastest wall time of ``repeats`` runs; record that run's process CPU time."""
    fn()  # warm-up
    runs = []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        runs.append((time.perf_counter() - t, time.process_time() - c))
    wall, cpu = min(runs)
    if name:
        CPU.append((name, cpu))
    return wall


class _Probs(torch.nn.Module):
    """(B, N, 3) FPS-ordered clouds, (L, D) text -> (B, N, L) probabilities, as infer asks."""

    def __init__(self, net: AffordanceNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, xyz: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        return self.net(xyz, text, fps_sorted=True)[0].exp()

    def folded(self, xyz: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """What infer runs: the output layer folded into the cosine head (``log_probs``)."""
        return self.net.log_probs(xyz, text, fps_sorted=True).exp()


def _onnx_session(model: torch.nn.Module, x: torch.Tensor, text: torch.Tensor, path: str):
    import warnings

    import onnxruntime as ort

    with warnings.catch_warnings():  # the tracer's notes on Python ints in shapes
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model, (x, text), path, input_names=["xyz", "text"], output_names=["probs"],
            dynamo=False,
        )  # fmt: skip
    opts = ort.SessionOptions()
    opts.log_severity_level = 3  # errors only
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
    return lambda: sess.run(None, {"xyz": x.numpy(), "text": text.numpy()})[0]


def _runtime_rows(
    name: str, model: torch.nn.Module, x3: torch.Tensor, text: torch.Tensor, repeats: int
) -> None:
    """Print one model's rows of the ``--runtime`` table."""
    import tempfile

    default_threads = torch.get_num_threads()
    with torch.inference_mode():
        ref = model(x3, text).numpy()
    rows: list[tuple[str, float, float]] = []
    notes: list[str] = []

    def add(label: str, build, threads: int) -> None:
        torch.set_num_threads(threads)
        try:
            fn = build()
            with torch.inference_mode():
                out = np.asarray(fn())
                ms = 1e3 * timed(fn, repeats)
            rows.append((label, ms, float(np.abs(out - ref).max())))
        except Exception as err:  # a runtime that cannot take this graph: say why
            print(f"{name:<24}{label:<26}failed: {type(err).__name__}: {str(err)[:90]}")
        finally:
            torch.set_num_threads(default_threads)

    def compiled():
        # the KD-trees are numpy and C: run as they are (dynamo's guards trip on them)
        backbone = model.net.backbone
        if hasattr(backbone, "structure_kdtree"):
            backbone.structure_kdtree = torch.compiler.disable(backbone.structure_kdtree)
        fn = torch.compile(model, dynamic=False)
        t = time.perf_counter()
        with torch.inference_mode():
            fn(x3, text)  # compile outside the timing
        notes.append(f"torch.compile took {time.perf_counter() - t:.1f} s (once per batch size)")
        return lambda: fn(x3, text)

    add(f"eager, {default_threads} threads", lambda: lambda: model(x3, text), default_threads)
    add("eager, 1 thread", lambda: lambda: model(x3, text), 1)
    add("eager, folded head, 1 thr", lambda: lambda: model.folded(x3, text), 1)

    def numpy_student():
        from threadpoolctl import threadpool_limits

        from afford_logs.geometry.neighbours import cloud_structure, stack_structures
        from afford_logs.model.numpy_student import NumpyStudent

        net = model.net
        state = {k: v.detach().numpy() for k, v in net.state_dict().items()}
        fast = NumpyStudent(dict(net.cfg.backbone_config), state)
        pts, t = x3.numpy(), text.numpy()
        levels = fast.neighbourhood_levels()

        def run() -> np.ndarray:
            with threadpool_limits(1, user_api="blas"):  # the neighbourhoods included, as eager
                st = stack_structures([cloud_structure(c, levels) for c in pts])
                return fast.probabilities(pts, t, st)

        return run

    add("numpy student, 1 thread", numpy_student, 1)
    add("torch.compile, 1 thread", compiled, 1)
    with tempfile.TemporaryDirectory() as tmp:
        add("onnxruntime, 1 thread", lambda: _onnx_session(model, x3, text, f"{tmp}/m.onnx"), 1)
    base = rows[1][1] if len(rows) > 1 else rows[0][1]
    for label, ms, diff in rows:
        ok = "" if diff <= 1e-4 else "  (does not match)"
        print(f"{name:<24}{label:<26}{ms:>9.1f}{ms / base:>9.3f}{diff:>10.1e}{ok}")
    for note in notes:
        print(f"{name:<24}{note}")


def runtimes(repeats: int) -> None:
    """The ``--runtime`` table (see the module docstring)."""
    from afford_logs.model.predictor import load_predictor

    torch.manual_seed(0)
    x3 = clouds(3, 5)
    shipped = load_predictor().net
    text = torch.nn.functional.normalize(torch.randn(4, shipped.cfg.dim), dim=-1)
    edge = ModelConfig.default(backbone="student", dim=shipped.cfg.dim)
    edge.backbone_config["aggregation"] = "edge"
    student = AffordanceNet(edge).eval()
    aggregation = shipped.cfg.backbone_config.get("aggregation", "edge")
    default_threads = torch.get_num_threads()
    print(
        f"torch {torch.__version__}, default {default_threads} threads, {os.cpu_count()} CPUs; "
        f"3 clouds x {N} points, 4 labels; load average {os.getloadavg()[0]:.1f}"
    )
    print(f"{'model':<24}{'runtime':<26}{'ms/frame':>9}{'x eager':>9}{'max |dp|':>10}")
    for name, net in ((f"shipped ({aggregation})", shipped), ("student (edge)", student)):
        _runtime_rows(name, _Probs(net).eval(), x3, text, repeats)
    print("x eager: ratio to eager torch with 1 thread, measured in this run")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


def backbone_table(
    x1: torch.Tensor,
    x8: torch.Tensor,
    x16: torch.Tensor,
    text: torch.Tensor,
    target: torch.Tensor,
    weight: torch.Tensor,
    *,
    quick: bool,
) -> None:
    """Print inference and training speed per backbone, relative to openad_pn2."""
    pts = x16.numpy()
    t_fps = timed(lambda: fps_order_batch(pts), 3) / 16
    print(f"FPS ordering (fpsample, C++), per cloud: {1e3 * t_fps:.2f} ms")
    rows = []
    for name in ("openad_pn2", "openkd_student", "student"):
        fast = name == "student"
        rep_inf = (5 if quick else 20) if fast else (2 if quick else 3)
        rep_train = (3 if quick else 5) if fast else 1
        net = AffordanceNet(ModelConfig.default(backbone=name, dim=D))
        net.eval()
        with torch.inference_mode():
            b1 = timed(lambda net=net: net(x1, text, fps_sorted=True), rep_inf, f"{name} b1 ms")
            b8 = timed(lambda net=net: net(x8, text, fps_sorted=True), max(1, rep_inf // 2)) / 8
        net.train()
        opt = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-4)

        def step(net=net, opt=opt) -> None:
            log_probs, _ = net(x16, text, fps_sorted=True)
            loss = point_loss(log_probs, target, weight)
            opt.zero_grad()
            loss.backward()
            opt.step()

        tr = timed(step, rep_train, f"{name} step s")
        rows.append((name, count_parameters(net), b1, b8, tr))
    base = rows[0]
    print()
    print(
        f"{'backbone':<16}{'params':>11}{'ms/cloud b1':>13}{'x':>7}{'ms/cloud b8':>13}{'x':>7}"
        f"{'s/step b16':>12}{'x':>7}"
    )
    for name, params, b1, b8, tr in rows:
        print(
            f"{name:<16}{params:>11,}{1e3 * b1:>13.1f}{b1 / base[2]:>7.3f}{1e3 * b8:>13.1f}"
            f"{b8 / base[3]:>7.3f}{tr:>12.2f}{tr / base[4]:>7.3f}"
        )


def training_path(
    x16: torch.Tensor,
    text: torch.Tensor,
    target: torch.Tensor,
    weight: torch.Tensor,
    *,
    quick: bool,
) -> tuple[float, float, float, int, str]:
    """Time the student step uncached, with cached structure, and with KD from cached targets.

    Returns (uncached s, cached s, kd s, attention anchors, the student's aggregation).
    """
    # The training loop's path: structure (FPS order, kNN / ball queries, interpolation) and
    # the frozen teacher's targets computed once per cloud and read from the cache.
    student = AffordanceNet(ModelConfig.default(backbone="student", dim=D)).train()
    opt = torch.optim.Adam(student.parameters(), lr=1e-3, weight_decay=1e-4)
    with torch.no_grad():
        structure = student.backbone.structure(x16)

    def student_step(st: dict | None) -> None:
        log_probs, _ = student(x16, text, fps_sorted=True, structure=st)
        loss = point_loss(log_probs, target, weight)
        opt.zero_grad()
        loss.backward()
        opt.step()

    reps = 3 if quick else 5
    uncached = timed(lambda: student_step(None), reps, "student uncached step s")
    cached = timed(lambda: student_step(structure), reps, "student cached step s")

    teacher = TeacherNet(TeacherConfig(num_classes=32, arch="wide")).eval()
    dcfg = DistillConfig()
    distiller = Distiller(teacher.feat_dim, D, dcfg)
    anchor_idx = anchor_neighbours(x16)
    with torch.no_grad():
        live = teacher_targets(teacher.features(x16, fps_sorted=True), anchor_idx, dcfg)
    # as read back from the float16 cache
    targets = TeacherTargets(
        features=live.features.half().float(), relations=live.relations.half().float()
    )
    opt_kd = torch.optim.Adam(list(student.parameters()) + list(distiller.parameters()), lr=1e-3)

    def kd_step() -> None:
        log_probs, feats = student(x16, text, fps_sorted=True, structure=structure)
        kd_loss = distiller(feats, targets, anchor_idx)["kd"]
        loss = point_loss(log_probs, target, weight) + kd_loss
        opt_kd.zero_grad()
        loss.backward()
        opt_kd.step()

    kd = timed(kd_step, reps, "student kd step s")
    return uncached, cached, kd, dcfg.att_points, student.cfg.backbone_config["aggregation"]


def teacher_table(x16: torch.Tensor, *, quick: bool) -> list[tuple[str, int, float]]:
    """Time a cached training step of each teacher architecture: (arch, weights, s/step)."""
    teacher_rows = []
    parts = torch.randint(0, 32, (16, N))
    for arch in ("wide", "pn2_ssg"):
        teacher_t = TeacherNet(TeacherConfig(num_classes=32, arch=arch)).train()
        opt_t = torch.optim.Adam(teacher_t.parameters(), lr=1e-3)
        with torch.no_grad():
            st_t = teacher_t.structure(x16)

        def teacher_step(net=teacher_t, opt=opt_t, st=st_t) -> None:
            log_probs, _ = net(x16, fps_sorted=True, structure=st)
            loss = point_loss(log_probs, parts)
            opt.zero_grad()
            loss.backward()
            opt.step()

        teacher_rows.append(
            (arch, count_parameters(teacher_t), timed(teacher_step, 1 if quick else 2))
        )
    return teacher_rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    ap.add_argument("--runtime", action="store_true", help="only the inference runtimes")
    args = ap.parse_args()
    if args.runtime:
        runtimes(5 if args.quick else 20)
        return
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    text = torch.nn.functional.normalize(torch.randn(L, D), dim=-1)
    x1, x8, x16 = clouds(1), clouds(8, 1), clouds(16, 2)
    target = torch.randint(0, L, (16, N))
    weight = torch.ones(L)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} CPUs, "
        f"N = {N}, D = {D}, L = {L}; load average {os.getloadavg()[0]:.1f}"
    )
    backbone_table(x1, x8, x16, text, target, weight, quick=args.quick)
    uncached, cached, kd, att_points, aggregation = training_path(
        x16, text, target, weight, quick=args.quick
    )
    teachers = teacher_table(x16, quick=args.quick)
    print()
    print(
        f"student ({aggregation} aggregation) s/step b16: "
        f"uncached {uncached:.3f}, cached structure {cached:.3f}, "
        f"+ KD from cached teacher targets (att over {att_points} anchors) {kd:.3f}"
    )
    print(f"train step b16 cached/uncached: {cached / uncached:.3f}")
    print(f"train step b16 kd/plain: {kd / cached:.3f}")
    for arch, params, ts in teachers:
        print(f"teacher {arch} ({params:,} weights), cached s/step b16: {ts:.2f}")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    print("process CPU time of the fastest run (all threads; less disturbed by other load):")
    print("  " + ", ".join(f"{n} {v * (1e3 if 'ms' in n else 1):.1f}" for n, v in CPU))


if __name__ == "__main__":
    main()
