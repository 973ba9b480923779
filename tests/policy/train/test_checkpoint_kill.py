"""A training process SIGKILLed while it saves checkpoints leaves the last good one
(issue 6, "Nothing lost").

A forked child saves real checkpoints (:func:`policy.train.checkpoint.save_checkpoint`: torch.save,
then :func:`policy.atomic.atomic_write`) in a tight loop, each holding a few MB of tensors
filled with its iteration number; the parent SIGKILLs it after a seeded random delay, many
times over. After every kill the checkpoint on disk loads, is whole (every tensor holds one
iteration's value) and never goes back in time. A second test kills the child at a known
point: with half of the new file written. Leftover temporary files show how many kills
landed inside a file write.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from pathlib import Path

import numpy as np
import pytest
import torch

from policy.atomic import atomic_write
from policy.train.checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint

pytestmark = pytest.mark.timeout(120)
IDENTITY = {"seed": 0, "scenario_sha256": "ab" * 32}
KILLS = 16


def _save(path: Path, iteration: int) -> None:
    weights = torch.full((512, 1024), float(iteration))  # 2 MiB
    save_checkpoint(path, algo="ppo", identity=IDENTITY,
                    trainer={"policy": {"w": weights, "b": torch.full((1024,), float(iteration))}},
                    env={"obs": np.full((64, 64), iteration, np.int64)}, loop={"iteration": iteration})


def _save_forever(path: str, first: int) -> None:
    iteration = first
    while True:
        iteration += 1
        _save(Path(path), iteration)


def _check(path: Path) -> int:
    payload = load_checkpoint(path, algo="ppo", identity=IDENTITY)
    iteration = payload["loop"]["iteration"]
    policy = payload["trainer"]["policy"]
    assert torch.all(policy["w"] == iteration) and torch.all(policy["b"] == iteration)
    assert np.all(payload["env"]["obs"] == iteration)
    return iteration


def _fork() -> multiprocessing.context.BaseContext:
    return multiprocessing.get_context("fork")


def test_sigkill_at_random_moments_always_leaves_a_whole_checkpoint(tmp_path: Path) -> None:
    path = tmp_path / CHECKPOINT_NAME
    _save(path, 0)
    rng = np.random.default_rng(2024)
    last = 0
    for _ in range(KILLS):
        child = _fork().Process(target=_save_forever, args=(str(path), last + 1000), daemon=True)
        child.start()
        try:
            child.join(float(rng.uniform(0.05, 0.6)))
            assert child.is_alive(), f"the writer died on its own (exit {child.exitcode})"
            os.kill(child.pid, signal.SIGKILL)
            child.join(10)
        finally:
            if child.is_alive():
                child.kill()
                child.join(10)
        assert child.exitcode == -signal.SIGKILL
        iteration = _check(path)
        assert iteration >= last  # never an older one than we had
        last = iteration
    torn = list(tmp_path.glob(f".{CHECKPOINT_NAME}.*.tmp"))
    print(f"{KILLS} kills: last iteration {last}; {len(torn)} landed inside a file write")  # noqa: T201
    assert last > 0  # the writer did replace the checkpoint, many times
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith(".")] == [CHECKPOINT_NAME]


def _write_half_then_wait(path: str, ready: multiprocessing.synchronize.Event) -> None:
    def half_then_stall(handle) -> None:  # type: ignore[no-untyped-def]
        handle.write(b"x" * 1_000_000)
        handle.flush()
        ready.set()
        signal.pause()  # killed here

    atomic_write(path, half_then_stall)


def test_sigkill_half_way_through_a_write_keeps_the_previous_checkpoint(tmp_path: Path) -> None:
    path = tmp_path / CHECKPOINT_NAME
    _save(path, 7)
    ctx = _fork()
    ready = ctx.Event()
    child = ctx.Process(target=_write_half_then_wait, args=(str(path), ready), daemon=True)
    child.start()
    try:
        assert ready.wait(30), "the writer never got half way"
        os.kill(child.pid, signal.SIGKILL)
        child.join(10)
    finally:
        if child.is_alive():
            child.kill()
            child.join(10)
    assert _check(path) == 7
    (torn,) = tmp_path.glob(f".{CHECKPOINT_NAME}.*.tmp")
    assert torn.stat().st_size == 1_000_000  # the half-written new file, never renamed over the old
