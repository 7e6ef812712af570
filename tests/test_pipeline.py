"""The stage pipeline of infer: order, errors, early stops, bounded queues, ordered_map."""

from __future__ import annotations

import threading
import time

import pytest

from afford_logs.pipeline import ordered_map, staged


def pipeline_threads() -> list[str]:
    """The names of the threads of afford_logs.pipeline still alive (afford-*)."""
    return [t.name for t in threading.enumerate() if t.name.startswith("afford-")]


def test_items_come_out_in_order_through_every_stage() -> None:
    def slow_when_even(x: int) -> int:
        time.sleep(0.002 * (x % 2 == 0))
        return x * 10

    out = list(staged(iter(range(50)), [slow_when_even, lambda x: x + 1], depth=2))
    assert out == [x * 10 + 1 for x in range(50)]
    assert pipeline_threads() == []


def test_stages_run_side_by_side() -> None:
    """Three stages of 20 ms on 10 items take about 12 steps, not 30, when they overlap."""

    def work(x: int) -> int:
        time.sleep(0.02)  # releases the GIL, as the numpy / torch work of a stage does
        return x

    t0 = time.perf_counter()
    assert list(staged(iter(range(10)), [work, work, work])) == list(range(10))
    assert time.perf_counter() - t0 < 0.02 * 30 * 0.8


@pytest.mark.parametrize("where", ["source", "stage"])
def test_an_error_reaches_the_consumer_after_the_items_before_it(where: str) -> None:
    def source():
        yield from range(3)
        if where == "source":
            raise ValueError("bad frame 3")
        yield from range(3, 6)

    def stage(x: int) -> int:
        if x == 3:
            raise ValueError("bad frame 3")
        return x

    got = []
    with pytest.raises(ValueError, match="bad frame 3"):
        for x in staged(source(), [stage]):
            got.append(x)
    assert got == [0, 1, 2]
    assert pipeline_threads() == []


def test_an_early_stop_ends_every_thread_and_reads_ahead_at_most_depth() -> None:
    read = []

    def source():
        for i in range(1000):
            read.append(i)
            yield i

    gen = staged(source(), [lambda x: x], depth=2)
    assert [next(gen) for _ in range(3)] == [0, 1, 2]
    time.sleep(0.2)  # let the stages fill their queues
    # 3 taken, then at most: one per queue (depth each) and one in the hands of each thread
    assert len(read) <= 3 + 2 * 2 + 3
    gen.close()
    assert pipeline_threads() == []


def test_an_interrupt_in_the_consumer_stops_the_stages() -> None:
    gen = staged(iter(range(1000)), [lambda x: x])
    with pytest.raises(KeyboardInterrupt):
        for x in gen:
            if x == 5:
                raise KeyboardInterrupt
    gen.close()
    assert pipeline_threads() == []


@pytest.mark.parametrize("workers", [0, 1, 3])
def test_ordered_map_keeps_the_order(workers: int) -> None:
    out = list(ordered_map(lambda x: x * x, iter(range(20)), workers=workers))
    assert out == [(x, x * x) for x in range(20)]
