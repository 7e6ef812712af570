"""Fuzz the commands with damaged recordings: no traceback, no hang, nothing half-written.

Builds the six small input kinds of ``tests/fuzzing.py`` (SDK bag, realsense-ros1 bag, ros2
db3, ros2 mcap, convert output, infer output), then runs N seeded cases: each damages one
input (cut short, bytes flipped, a length overwritten, a block zeroed, header or tail hit) and
runs one of the five commands on it (info, convert, infer, export, view --save). A worker
process runs the cases one after another; a case that takes longer than ``--timeout`` seconds
is a hang (the worker is killed and a new one started). Prints the counts: cases, successes,
clean one-line errors, tracebacks, hangs, partial outputs (an output or ``*.partial`` under
the output's name after a failure) and changed inputs, then every failure, with the load of
the machine before and after. Exits 1 when anything failed.

    python benchmarks/fuzz.py --cases 2000 [--seed 0] [--start 0] [--timeout 60]

Case i depends on (seed, i) only, so a long run can be split: ``--start 1000 --cases 1000``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

import fuzzing  # noqa: E402  (tests/fuzzing.py, shared with the test suite)

REAL_BAG = REPO.parent / "shared" / "data" / "realsense" / "sdk_v3_d435_depth_color_640x480.bag"


def case_spec(seed: int, index: int) -> dict[str, object]:
    """What case ``index`` does: input kind, mutation, command (from seed and index only)."""
    rng = random.Random(f"{seed}:{index}")
    return {
        "index": index,
        "kind": rng.choice(fuzzing.KINDS),
        "how": rng.choice(fuzzing.MUTATIONS),
        "command": rng.choice(fuzzing.COMMANDS),
        "seed": f"{seed}:{index}:bytes",
    }


def worker(inputs_dir: Path, work: Path) -> None:
    """Read case specs (JSON lines) on stdin, run each, answer one JSON line per case."""
    inputs = json.loads((inputs_dir / "inputs.json").read_text())
    inputs = {k: Path(v) for k, v in inputs.items()}
    for line in sys.stdin:
        spec = json.loads(line)
        case_dir = work / f"case{spec['index']}"
        shutil.rmtree(case_dir, ignore_errors=True)
        rng = random.Random(spec["seed"])
        src, what = fuzzing.write_case(
            inputs, case_dir / "in", rng, kind=spec["kind"], how=spec["how"]
        )
        t0 = time.perf_counter()
        outcome = fuzzing.run_command(spec["command"], src, case_dir / "out")
        answer = {
            "index": spec["index"],
            "what": what,
            "command": spec["command"],
            "status": outcome.status,
            "detail": outcome.detail,
            "seconds": round(time.perf_counter() - t0, 2),
        }
        shutil.rmtree(case_dir, ignore_errors=True)
        print(json.dumps(answer), flush=True)


class Worker:
    """A worker process and the pipe to it; restarted after a hang."""

    def __init__(self, inputs_dir: Path, work: Path) -> None:
        self.args = [
            sys.executable,
            str(Path(__file__).resolve()),
            "--worker",
            str(inputs_dir),
            "--work",
            str(work),
        ]
        self.proc: subprocess.Popen[str] | None = None

    def start(self) -> subprocess.Popen[str]:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = subprocess.Popen(
                self.args,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
                start_new_session=True,  # a hang is killed with everything it started
                env={**os.environ, "HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"},
            )
        return self.proc

    def run(self, spec: dict[str, object], timeout: float) -> dict[str, object] | None:
        """Send one case; return its answer, or None after ``timeout`` seconds (a hang)."""
        proc = self.start()
        assert proc.stdin is not None and proc.stdout is not None
        proc.stdin.write(json.dumps(spec) + "\n")
        proc.stdin.flush()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ready, _, _ = select.select([proc.stdout], [], [], 1.0)
            if ready:
                line = proc.stdout.readline()
                if not line:  # the worker died (a crash in C code counts as a traceback)
                    return {"status": "traceback", "detail": f"worker died ({proc.wait()})"}
                return json.loads(line)  # type: ignore[no-any-return]
        self.kill()
        return None

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self.proc = None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=200)
    parser.add_argument("--start", type=int, default=0, help="first case index")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds before a hang")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--work", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        worker(args.worker, args.work)
        return

    load_before = os.getloadavg()
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="afford-fuzz-") as tmp:
        root = Path(tmp)
        inputs = fuzzing.build_inputs(root / "inputs", real_bag=REAL_BAG)
        (root / "inputs" / "inputs.json").write_text(
            json.dumps({k: str(v) for k, v in inputs.items()})
        )
        digests = {k: fuzzing.digest(v) for k, v in inputs.items()}
        print(
            f"inputs: {', '.join(f'{k} {v.stat().st_size // 1024} KiB' for k, v in inputs.items())}"
            f" (sdk-bag: {'the real D435 recording' if REAL_BAG.is_file() else 'synthetic'})",
            flush=True,
        )
        pool = Worker(root / "inputs", root / "work")
        counts: Counter[str] = Counter()
        failures: list[str] = []
        slowest = 0.0
        try:
            for index in range(args.start, args.start + args.cases):
                spec = case_spec(args.seed, index)
                answer = pool.run(spec, args.timeout)
                if answer is None:
                    answer = {"status": "hang", "detail": f"no answer in {args.timeout:.0f} s"}
                status = str(answer["status"])
                counts[status] += 1
                slowest = max(slowest, float(answer.get("seconds", args.timeout)))
                if status not in ("ok", "clean"):
                    failures.append(
                        f"case {index} {spec['command']} {answer.get('what', spec['kind'])}: "
                        f"{status}: {answer.get('detail', '')}"
                    )
                done = index - args.start + 1
                if done % 100 == 0:
                    print(f"  {done} cases, {dict(counts)}", flush=True)
        finally:
            pool.kill()
        changed = [k for k, v in inputs.items() if fuzzing.digest(v) != digests[k]]
    wall = time.perf_counter() - t_start
    print(f"cases            {args.cases} (seed {args.seed}, from {args.start})")
    print(f"ok               {counts['ok']}")
    print(f"clean errors     {counts['clean']}")
    print(f"tracebacks       {counts['traceback']}")
    print(
        f"hangs            {counts['hang']} (timeout {args.timeout:.0f} s; slowest case {slowest:.1f} s)"
    )
    print(f"partial outputs  {counts['partial']}")
    print(f"changed inputs   {counts['changed'] + len(changed)}")
    print(f"wall             {wall:.0f} s")
    print(f"load average     {load_before[0]:.2f} before, {os.getloadavg()[0]:.2f} after")
    for line in failures:
        print("  " + line)
    sys.exit(1 if failures or changed else 0)


if __name__ == "__main__":
    main()
