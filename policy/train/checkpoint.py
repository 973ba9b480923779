"""Training checkpoints: one file per run, replaced atomically, restoring everything.

A checkpoint is a ``torch.save`` dict (read back with ``weights_only=True``, so loading runs
no arbitrary code from the dict itself) holding:

* ``format``: :data:`CHECKPOINT_VERSION`; ``algo``; ``identity`` (scenario sha256, seed and
  the hyper-parameters that must not change on resume);
* ``trainer``: the trainer's state (network and optimiser state dicts, normaliser, the
  torch generator state, schedules);
* ``env``: the pickled batched environment, its numpy generator included, so a resumed run
  continues the very same episodes;
* ``loop``: counters (iteration, episodes, uav_steps, elapsed seconds), the stopping rule and
  the episode-statistics accumulator.

The file is written to a temporary name in the same folder, fsynced and moved over the old
one with ``os.replace``: a kill at any moment leaves the previous checkpoint intact.
The environment blob is a pickle: load checkpoints only from runs you made.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import torch

from policy.atomic import atomic_write

CHECKPOINT_VERSION = 1
CHECKPOINT_NAME = "checkpoint.pt"


class CheckpointError(ValueError):
    """A checkpoint is missing, damaged, or belongs to another run."""


def save_checkpoint(path: str | Path, *, algo: str, identity: dict, trainer: dict, env: Any,
                    loop: dict) -> Path:
    """Write a checkpoint atomically (see the module docstring for the content)."""
    payload = {
        "format": CHECKPOINT_VERSION,
        "algo": algo,
        "identity": identity,
        "trainer": trainer,
        "env": pickle.dumps(env, protocol=pickle.HIGHEST_PROTOCOL),
        "loop": loop,
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return atomic_write(path, lambda handle: handle.write(buffer.getvalue()))


def load_checkpoint(path: str | Path, *, algo: str, identity: dict) -> dict:
    """Read a checkpoint and check it belongs to this run; returns the payload with ``env``
    unpickled. Raises CheckpointError naming what differs."""
    source = Path(path)
    if not source.is_file():
        raise CheckpointError(f"{source}: no checkpoint to resume from")
    try:
        payload = torch.load(source, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"{source}: damaged checkpoint ({exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{source}: not a swarmsearch checkpoint of version {CHECKPOINT_VERSION}")
    if payload["algo"] != algo:
        raise CheckpointError(f"{source}: checkpoint is from --algo {payload['algo']}, not {algo}")
    stored = payload["identity"]
    for key in sorted(set(stored) | set(identity)):
        if stored.get(key) != identity.get(key):
            raise CheckpointError(f"{source}: cannot resume, '{key}' was {stored.get(key)!r} "
                                  f"and is now {identity.get(key)!r}")
    payload["env"] = pickle.loads(payload["env"])  # our own run's file (see the docstring)
    return payload
