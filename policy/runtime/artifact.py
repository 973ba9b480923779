"""The policy artifact: one self-contained ``.npz`` file per trained policy.

Contents (no pickles; ``numpy.load(allow_pickle=False)`` reads it):

* ``weights.<name>`` float32 parameter arrays (see :func:`policy.train.network.export_arrays`),
* ``norm.mean`` and ``norm.std`` (obs_dim,) float64 observation normalisation statistics,
* ``__header__``: UTF-8 JSON as a uint8 array, holding the format version, the observation
  layout version and dimension, the action set (name, n, directions), the network spec, the
  clip applied after normalisation, the scenario it was trained on (name and sha256), the
  training command, algorithm, seed and counters, its evaluation figures, ``state_dim`` (the
  recurrent state per UAV, 0 for memoryless networks), ``recommended_mode`` (``greedy`` or
  ``sampled``, the mode its evaluation found best; files from before it read as ``greedy``),
  ``advisor`` (the scripted baseline whose action ends its observation, :mod:`policy.advice`;
  absent or null: none), ``peer_pool`` (true: the team pooled over every received peer follows
  the observation, before any advice, :mod:`sim.peer_pool`; absent: false), and
  ``arrays_sha256``, a digest over every array (name, dtype, shape, bytes),
* ``__header_sha256__``: the digest of the header bytes.

:func:`load_artifact` verifies both digests and refuses, with an :class:`ArtifactError` that
names what is wrong, a corrupt file, a format it does not know, an observation layout or
action set other than the one expected, or (when asked to be strict) another scenario.
This module does not import torch.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from policy.advice import ADVISORS, advice_size
from policy.atomic import atomic_write
from policy.runtime.spec import NetworkSpec
from sim.peer_pool import PEER_POOL_SIZE

FORMAT = "swarmsearch-policy"
FORMAT_VERSION = 1
HEADER_KEY = "__header__"
HEADER_DIGEST_KEY = "__header_sha256__"
WEIGHT_PREFIX = "weights."

log = logging.getLogger(__name__)


class ArtifactError(ValueError):
    """A policy file cannot be used; the message names the file and what is wrong."""


@dataclass(frozen=True)
class PolicyArtifact:
    """A loaded, verified policy file."""

    path: str
    header: dict
    spec: NetworkSpec
    weights: dict[str, np.ndarray]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    obs_clip: float
    action_directions: np.ndarray | None = field(default=None)

    @property
    def layout_version(self) -> int:
        return int(self.header["observation"]["layout_version"])

    @property
    def action_set_name(self) -> str:
        return str(self.header["action_set"]["name"])

    @property
    def scenario_name(self) -> str:
        return str(self.header["scenario"]["name"])

    @property
    def evaluation(self) -> dict:
        return dict(self.header.get("evaluation", {}))

    @property
    def recommended_mode(self) -> str:
        """The deployment mode its evaluation found best (``greedy`` for files that do not say)."""
        return str(self.header.get("recommended_mode", "greedy"))

    @property
    def state_dim(self) -> int:
        return self.spec.state_dim

    @property
    def advisor(self) -> str | None:
        """The baseline whose action its observation ends with (:mod:`policy.advice`), or None."""
        value = self.header.get("advisor")
        return None if value is None else str(value)

    @property
    def peer_pool(self) -> bool:
        """Whether the team pooled over every received peer follows its observation (:mod:`sim.peer_pool`)."""
        return self.header.get("peer_pool") is True


def action_set_to_dict(action_set: Any) -> dict:
    """An ``ActionSet`` (name, n, directions) or a dict of those as JSON-ready data."""
    if isinstance(action_set, dict):
        name, n, directions = action_set["name"], action_set["n"], action_set.get("directions")
    else:
        name, n, directions = action_set.name, action_set.n, getattr(action_set, "directions", None)
    dirs = None if directions is None else np.asarray(directions, dtype=np.float64).round(12).tolist()
    return {"name": str(name), "n": None if n is None else int(n), "directions": dirs}


def arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    """sha256 over every array in name order: name, dtype, shape and C-order bytes."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        value = np.ascontiguousarray(arrays[name])
        digest.update(name.encode())
        digest.update(value.dtype.str.encode())
        digest.update(repr(value.shape).encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def save_artifact(path: str | Path, *, spec: NetworkSpec, weights: dict[str, np.ndarray],
                  obs_mean: np.ndarray, obs_std: np.ndarray, obs_clip: float,
                  layout_version: int, obs_names: list[str] | None, action_set: Any,
                  scenario_name: str, scenario_sha256: str, training: dict,
                  evaluation: dict | None = None, recommended_mode: str = "greedy",
                  advisor: str | None = None, peer_pool: bool = False) -> Path:
    """Write a policy artifact atomically; returns the path.

    training: JSON-ready facts about the run (algo, command, seed, episodes, uav_steps, ...).
    evaluation: JSON-ready evaluation figures (success rate, collisions, ...).
    recommended_mode: ``greedy`` or ``sampled``, the deployment mode the evaluation found best.
    advisor: the baseline whose action ends the observation (:mod:`policy.advice`), or None.
    peer_pool: whether the pooled peers (:mod:`sim.peer_pool`) follow the observation.
    """
    if recommended_mode not in ("greedy", "sampled"):
        raise ArtifactError(f"recommended_mode must be 'greedy' or 'sampled', got {recommended_mode!r}")
    if advisor is not None and advisor not in ADVISORS:
        raise ArtifactError(f"unknown advisor {advisor!r}: choose one of {', '.join(ADVISORS)}")
    expected = spec.array_shapes()
    if set(weights) != set(expected):
        raise ArtifactError(f"weights {sorted(weights)} do not match the network spec {sorted(expected)}")
    arrays: dict[str, np.ndarray] = {WEIGHT_PREFIX + k: np.asarray(v, dtype=np.float32) for k, v in weights.items()}
    arrays["norm.mean"] = np.asarray(obs_mean, dtype=np.float64).reshape(spec.obs_dim)
    arrays["norm.std"] = np.asarray(obs_std, dtype=np.float64).reshape(spec.obs_dim)
    header = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "observation": {"layout_version": int(layout_version), "dim": spec.obs_dim,
                        "names": list(obs_names) if obs_names is not None else None,
                        "clip": float(obs_clip)},
        "action_set": action_set_to_dict(action_set),
        "network": spec.to_dict(),
        "scenario": {"name": scenario_name, "sha256": scenario_sha256},
        "training": training,
        "evaluation": evaluation or {},
        "state_dim": spec.state_dim,
        "recommended_mode": recommended_mode,
        **({"advisor": advisor} if advisor is not None else {}),
        **({"peer_pool": True} if peer_pool else {}),
        "arrays_sha256": arrays_digest(arrays),
    }
    header_bytes = json.dumps(header, sort_keys=True).encode()
    arrays[HEADER_KEY] = np.frombuffer(header_bytes, dtype=np.uint8)
    arrays[HEADER_DIGEST_KEY] = np.frombuffer(hashlib.sha256(header_bytes).hexdigest().encode(), np.uint8)
    # numpy's stub lets any **kwargs fill savez_compressed's allow_pickle: bool, so a dict of arrays fails the check
    return atomic_write(path, lambda handle: np.savez_compressed(handle, **arrays))  # type: ignore[arg-type]


def read_artifact(path: str | Path) -> PolicyArtifact:
    """Read and verify a policy file's integrity (no compatibility checks)."""
    source = str(path)
    if not Path(path).is_file():
        raise ArtifactError(f"{source}: no such policy file")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as exc:  # zipfile, zlib, ValueError: all mean the bytes are damaged
        raise ArtifactError(f"{source}: corrupt policy file (not a readable .npz: {exc})") from exc
    if HEADER_KEY not in arrays or HEADER_DIGEST_KEY not in arrays:
        raise ArtifactError(f"{source}: not a swarmsearch policy file (no {HEADER_KEY} entry)")
    header_bytes = arrays.pop(HEADER_KEY).tobytes()
    stored_digest = arrays.pop(HEADER_DIGEST_KEY).tobytes().decode(errors="replace")
    if hashlib.sha256(header_bytes).hexdigest() != stored_digest:
        raise ArtifactError(f"{source}: corrupt policy file (header sha256 mismatch)")
    try:
        header = json.loads(header_bytes)
    except ValueError as exc:
        raise ArtifactError(f"{source}: corrupt policy file (header is not JSON: {exc})") from exc
    if header.get("format") != FORMAT:
        raise ArtifactError(f"{source}: not a swarmsearch policy file (format {header.get('format')!r})")
    if header.get("format_version") != FORMAT_VERSION:
        raise ArtifactError(f"{source}: policy format version {header.get('format_version')!r} is not "
                            f"supported (this swarmsearch reads version {FORMAT_VERSION})")
    if arrays_digest(arrays) != header.get("arrays_sha256"):
        raise ArtifactError(f"{source}: corrupt policy file (weights sha256 mismatch)")
    return _build(source, header, arrays)


def _build(source: str, header: dict, arrays: dict[str, np.ndarray]) -> PolicyArtifact:
    try:
        spec = NetworkSpec.from_dict(header["network"])
        weights = {k[len(WEIGHT_PREFIX):]: v for k, v in arrays.items() if k.startswith(WEIGHT_PREFIX)}
        obs_clip = float(header["observation"]["clip"])
        mean, std = arrays["norm.mean"], arrays["norm.std"]
        dirs = header["action_set"].get("directions")
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(f"{source}: malformed policy header ({exc!r})") from exc
    shapes = {k: tuple(v.shape) for k, v in weights.items()}
    if shapes != spec.array_shapes():
        raise ArtifactError(f"{source}: weight shapes {shapes} do not match the network spec "
                            f"{spec.array_shapes()}")
    if mean.shape != (spec.obs_dim,) or std.shape != (spec.obs_dim,) or not np.all(std > 0):
        raise ArtifactError(f"{source}: normalisation statistics do not fit obs_dim {spec.obs_dim}")
    advisor = header.get("advisor")
    if advisor is not None and advisor not in ADVISORS:
        raise ArtifactError(f"{source}: policy header names advisor {advisor!r}; this swarmsearch knows "
                            f"{', '.join(ADVISORS)}")
    pool = header.get("peer_pool", False)
    if pool not in (True, False):
        raise ArtifactError(f"{source}: policy header's peer_pool must be true or false, got {pool!r}")
    appended = (advice_size(spec.n_actions) if advisor is not None else 0) + (PEER_POOL_SIZE if pool else 0)
    if appended and spec.obs_dim <= appended:
        parts = [*(["the peer pool"] if pool else []), *([f"{advisor}'s advice"] if advisor is not None else [])]
        raise ArtifactError(f"{source}: an observation of {spec.obs_dim} values cannot end with "
                            f"{appended} values of {' and '.join(parts)}")
    directions = None if dirs is None else np.asarray(dirs, dtype=np.float64)
    return PolicyArtifact(path=source, header=header, spec=spec, weights=weights, obs_mean=mean,
                          obs_std=std, obs_clip=obs_clip, action_directions=directions)


_CURRENT = object()


def current_layout_version() -> int:
    """The observation layout version this installation of ``sim`` builds."""
    from sim.observation import OBS_LAYOUT_VERSION

    return int(OBS_LAYOUT_VERSION)


def load_artifact(path: str | Path, *, layout_version: Any = _CURRENT, obs_dim: int | None = None,
                  action_set: Any = None, n_agents: int | None = None, scenario: Any = None,
                  strict_scenario: bool = False) -> PolicyArtifact:
    """Read, verify and check a policy file against what the caller will feed it.

    layout_version: the observation layout version expected (default: the one ``sim``
    builds now; None skips the check). obs_dim, n_agents: expected sizes (None skips).
    action_set: the ``ActionSet`` (or dict) the caller acts with (None skips).
    scenario: a ``Scenario``; a different name or sha256 logs a warning, or raises when
    ``strict_scenario``. Its UAV count must match the policy's, unless the policy flies any
    team size (``spec.team_size_independent``: shared weights, no agent index).
    """
    art = read_artifact(path)
    src, obs = art.path, art.header["observation"]
    expected_version = current_layout_version() if layout_version is _CURRENT else layout_version
    if expected_version is not None and int(obs["layout_version"]) != int(expected_version):
        raise ArtifactError(f"{src}: policy was trained on observation layout version "
                            f"{obs['layout_version']}, but this swarmsearch builds version {expected_version}; "
                            "retrain it")
    if obs_dim is not None and art.spec.obs_dim != int(obs_dim):
        raise ArtifactError(f"{src}: policy expects {art.spec.obs_dim} observation values, got {obs_dim}")
    if action_set is not None:
        _check_action_set(src, art.header["action_set"], action_set_to_dict(action_set))
    if scenario is not None:
        n_agents = scenario.n_uav if n_agents is None else n_agents
        _check_scenario(src, art.header["scenario"], scenario, strict_scenario)
    if n_agents is not None and not art.spec.team_size_independent and art.spec.n_agents != int(n_agents):
        raise ArtifactError(f"{src}: policy was trained for {art.spec.n_agents} UAVs, got {n_agents}")
    return art


def _check_action_set(src: str, stored: dict, wanted: dict) -> None:
    if stored["name"] != wanted["name"] or stored["n"] != wanted["n"]:
        raise ArtifactError(f"{src}: policy acts with action set {stored['name']!r} (n={stored['n']}), "
                            f"but the scenario uses {wanted['name']!r} (n={wanted['n']})")
    if stored.get("directions") is not None and wanted.get("directions") is not None and not np.allclose(
            np.asarray(stored["directions"]), np.asarray(wanted["directions"]), atol=1e-9):
        raise ArtifactError(f"{src}: policy's action set {stored['name']!r} has other directions than "
                            "the scenario's")


def _check_scenario(src: str, stored: dict, scenario: Any, strict: bool) -> None:
    if stored["name"] == scenario.name and stored["sha256"] == scenario.sha256:
        return
    what = (f"scenario '{scenario.name}' differs from the one it was trained on"
            if stored["name"] == scenario.name else
            f"policy was trained on scenario '{stored['name']}', not '{scenario.name}'")
    if strict:
        raise ArtifactError(f"{src}: {what} (sha256 {stored['sha256'][:12]} vs {scenario.sha256[:12]})")
    log.warning("%s: %s", src, what)


# ----------------------------------------------------------------------------- shipped policies


def shipped_policy_names() -> list[str]:
    """Names of the policies shipped in ``policy/artifacts`` (``paper``, ``paper-random``, ...)."""
    folder = resources.files("policy") / "artifacts"
    if not folder.is_dir():
        return []
    return sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".npz"))


def resolve_policy_path(name_or_path: str | Path) -> Path:
    """A path to a policy file, or the shipped policy of that name. Raises ArtifactError."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".npz" or candidate.exists():
        if not candidate.is_file():
            raise ArtifactError(f"{candidate}: no such policy file")
        return candidate
    resource = resources.files("policy") / "artifacts" / f"{name_or_path}.npz"
    if not resource.is_file():
        raise ArtifactError(f"unknown policy '{name_or_path}': shipped policies are {shipped_policy_names()}, "
                            "or give a path to a .npz file")
    return Path(str(resource))
