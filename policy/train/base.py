"""What every trainer hands the training loop, and small torch helpers they share.

A trainer owns its batched environment and exposes:

* ``iterate() -> IterationResult``: collect experience, update the networks once;
* ``state_dict()`` / ``load_state_dict(state)``: everything needed to resume exactly;
* ``identity() -> dict``: hyper-parameters that must not change on resume;
* ``export() -> ExportedPolicy``: the acting network for the artifact.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from typing import Any, TypeVar

import numpy as np
import torch

from policy.advice import AdvisedEnv
from policy.runtime.spec import NetworkSpec
from policy.train.phases import PhaseTimes
from sim.env import SearchEnv
from sim.peer_pool import PeerPooledEnv


@dataclass
class IterationResult:
    """One iteration: the episodes it finished (1-D arrays, see episode_stats.EPISODE_KEYS),
    UAV-steps simulated (envs x UAVs x steps), and scalar losses for the log."""

    episodes: dict[str, np.ndarray]
    uav_steps: int
    losses: dict[str, float] = field(default_factory=dict)
    stop: bool = False


@dataclass
class ExportedPolicy:
    """The acting network as arrays plus the observation transform it expects."""

    spec: NetworkSpec
    weights: dict[str, np.ndarray]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    obs_clip: float


def resolve_device(name: str) -> torch.device:
    """'auto' picks CUDA when present, else the CPU; 'cpu', 'cuda', 'cuda:1' are taken as given."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device {name}: torch sees no CUDA device here; use --device cpu (or auto)")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ValueError(f"--device {name}: torch sees {torch.cuda.device_count()} CUDA device(s), "
                         f"cuda:0 to cuda:{torch.cuda.device_count() - 1}")
    return device


@contextmanager
def torch_threads(count: int) -> Iterator[None]:
    """Run the block with ``count`` torch CPU threads, then restore the process's count: acting
    on one batched step is too small to share out, the update's large products are not
    (the count ``swarmsearch train --threads`` sets applies to the update)."""
    before = torch.get_num_threads()
    if before == count:
        yield
        return
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


ModuleT = TypeVar("ModuleT", bound=torch.nn.Module)


def seeded_build(seed: int, build: Callable[[], ModuleT]) -> ModuleT:
    """Build a module with torch's initialisers seeded by ``seed``, leaving the global RNG as it was;
    on one torch thread, so the initial weights do not depend on ``--threads``."""
    with torch.random.fork_rng(devices=[]), torch_threads(1):
        torch.manual_seed(seed)
        return build()


def numpy_state(rng: np.random.Generator) -> dict:
    return dict(rng.bit_generator.state)  # numpy builds a new dict on each read; its stub says Mapping


def restore_numpy_state(rng: np.random.Generator, state: dict) -> None:
    rng.bit_generator.state = state


def to_tensor(array: np.ndarray, device: torch.device) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(array)).to(device)


def sample_discrete(probs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Inverse-CDF sampling of one index per row of probs (..., n) with a numpy Generator."""
    u = rng.random(probs.shape[:-1] + (1,))
    idx = (np.cumsum(probs, axis=-1) < u).sum(axis=-1)
    return np.minimum(idx, probs.shape[-1] - 1).astype(np.int64)


class BatchedTrainer:
    """The set-up both trainers share: the scenario, config, seed, device, the discount
    (``config.gamma`` or the scenario's), the batched env, and the network spec.

    Subclasses set ``algo`` and call ``super().__init__`` with how their networks are laid out
    (``per_agent`` networks or one shared network with an ``agent_index`` input). ``env``, when
    given, is trained in instead of the scenario's :class:`SearchEnv` (anything with its batched
    interface: ``n_envs``, ``n_uav``, ``obs_dim``, ``action_set``, ``layout``, ``reset``, ``step``,
    ``state.uav_active``; the tests' synthetic tasks); the scenario still gives the discount and
    the run's identity. A config with ``peer_pool`` wraps the env in a
    :class:`sim.peer_pool.PeerPooledEnv` (its observations carry the pooled peers), then one with
    an ``advisor`` in a :class:`policy.advice.AdvisedEnv` (the advisor's actions after them).
    """

    algo = "abstract"

    def __init__(self, scenario: Any, config: Any, seed: int, device: torch.device | str, *,
                 per_agent: bool, agent_index: bool, env: Any = None) -> None:
        self.scenario = scenario
        self.config = config
        self.seed = seed
        self.device = torch.device(device)
        self.gamma = scenario.training.gamma if config.gamma is None else config.gamma
        self.env = env if env is not None else SearchEnv(scenario, n_envs=config.n_envs, seed=seed,
                                                         ablate_avoidance=config.ablate_avoidance)
        if getattr(config, "peer_pool", False):  # the team pooled over every received peer joins it
            self.env = PeerPooledEnv(self.env)
        if getattr(config, "advisor", None) is not None:  # the advisor's actions join the observation
            self.env = AdvisedEnv(self.env, config.advisor, seed)
        self.spec = NetworkSpec(obs_dim=self.env.obs_dim, n_agents=self.env.n_uav, n_actions=self.env.action_set.n,
                                hidden=tuple(config.hidden), per_agent=per_agent, agent_index=agent_index)
        #: seconds per phase, when the caller injects a clock (policy.train.phases)
        self.phases = PhaseTimes()


def config_to_dict(config: Any) -> dict:
    """A trainer config as JSON-ready data (tuples as lists)."""
    out = asdict(config)
    out["hidden"] = list(config.hidden)
    return out
