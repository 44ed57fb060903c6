"""Thread control, the GIL released around long calls, and fork safety."""

from __future__ import annotations

import multiprocessing as mp
import threading
import time

import dexwm_py
import numpy as np


def test_set_num_threads() -> None:
    dexwm_py.set_num_threads(1)
    assert dexwm_py.get_num_threads() == 1
    dexwm_py.set_num_threads(2)
    assert dexwm_py.get_num_threads() == 2
    dexwm_py.set_num_threads(0)
    assert dexwm_py.get_num_threads() >= 1


def _batch(hand: dexwm_py.Hand, ps: dexwm_py.ParticleSet, qs: np.ndarray, spans: list[tuple[float, float]]) -> None:
    t0 = time.perf_counter()
    for _ in range(30):
        hand.particles(ps, qs)
    spans.append((t0, time.perf_counter()))


def test_long_calls_release_the_gil() -> None:
    hand = dexwm_py.Hand.builtin("shadow")
    ps = hand.sample_particles(200)
    qs = np.tile(hand.rest_q(), (2000, 1))
    dexwm_py.set_num_threads(1)
    spans: list[tuple[float, float]] = []
    threads = [threading.Thread(target=_batch, args=(hand, ps, qs, spans)) for _ in range(2)]
    for t in threads:
        t.start()
    # While both run, the main thread keeps the interpreter: it is not blocked by them.
    ticks = 0
    while any(t.is_alive() for t in threads):
        ticks += 1
        time.sleep(0.001)
    for t in threads:
        t.join()
    (a0, a1), (b0, b1) = spans
    assert min(a1, b1) > max(a0, b0), "the two calls ran at the same time"
    assert ticks > 5
    dexwm_py.set_num_threads(0)


def _child(queue: mp.Queue[float]) -> None:
    hand = dexwm_py.Hand.builtin("leap")
    ps = hand.sample_particles(50)
    queue.put(float(hand.particles(ps, np.tile(hand.rest_q(), (64, 1))).sum()))


def test_forked_workers_do_not_hang() -> None:
    hand = dexwm_py.Hand.builtin("leap")
    ps = hand.sample_particles(50)
    expected = float(hand.particles(ps, np.tile(hand.rest_q(), (64, 1))).sum())  # the parent's pool exists now
    ctx = mp.get_context("fork")
    queue: mp.Queue[float] = ctx.Queue()
    p = ctx.Process(target=_child, args=(queue,))
    p.start()
    p.join(timeout=60)
    assert p.exitcode == 0, "the forked worker hung or failed"
    assert queue.get(timeout=5) == expected
