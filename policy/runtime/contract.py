"""The policy contract: what any policy must offer and declare to fly in a swarmsearch agent.

Written once, here, for every way a policy comes in (this project's ``.npz`` artifacts, ONNX
models exported from any trainer, a Python callable). A policy is checked against the scenario
*before anything is armed*; a mismatch is a :class:`PolicyContractError` whose message names the
one thing that differs.

One decision of one UAV::

    state = policy.initial_state()                      # (state_dim,) float32 zeros; (0,) if memoryless
    action, state = policy.act(obs, state, agent_index=i, greedy=True, rng=None)

- ``obs`` (obs_dim,) float32: the observation that :func:`sim.observation.build_observation`
  builds (layout ``layout_version``), in world units; never pre-normalised by the caller. A
  policy with an ``advisor`` (:mod:`policy.advice`) reads that observation followed by the
  advisor's action for the same UAV (one-hot, or a velocity / speed): its ``obs_dim`` counts both,
  and whoever flies it runs the advisor beside it (the agent, ``swarmsearch eval``). A policy with
  ``peer_pool`` reads, between the two, the team pooled over every received peer
  (:mod:`sim.peer_pool`), which whoever flies it appends.
- ``state`` (state_dim,) float32: the recurrent state the policy returned last time (or
  :meth:`DeployablePolicy.initial_state` at episode start / after a restart). Memoryless
  policies take and return an empty array.
- ``action``: an int64 scalar index into the scenario's action set (discrete policies), or a
  (3,) float32 velocity in world units per step (``continuous`` action set).
- ``greedy``: the most probable action (or the mean); ``False`` samples with ``rng``.

The metadata (:class:`PolicyContract`) is what a foreign policy must carry (ONNX
``metadata_props``, a Python policy's ``contract`` attribute) or be given on the command line
(``--policy-meta obs_dim=105,...``: :func:`parse_contract_fields`, fields :data:`CONTRACT_FIELDS`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from policy.advice import ADVISORS, advice_size
from sim.peer_pool import PEER_POOL_SIZE

#: The modes a policy may recommend for deployment (the agent's default unless overridden).
DEPLOY_MODES = ("greedy", "sampled")


#: The contract's fields as ``--policy-meta`` takes them, with what each value may be.
CONTRACT_FIELDS: dict[str, str] = {
    "layout_version": "integer: the observation layout it reads (sim.observation.OBS_LAYOUT_VERSION)",
    "obs_dim": "integer: values per observation",
    "action_set": "name: the action set it acts in (sim.actions, the scenario's uav.action_set)",
    "n_actions": "integer, or none for continuous velocities",
    "n_agents": "integer, or any (the default): the team size it was built for",
    "state_dim": "integer (default 0): length of its recurrent state",
    "recommended_mode": "greedy (the default) or sampled",
    "advisor": "name (default none): the scripted baseline whose action follows the observation "
               "(policy.advice: lawnmower, greedy-frontier or bayes-search)",
    "peer_pool": f"true or false (the default): the observation is followed by the {PEER_POOL_SIZE} values "
                 "of the team pooled over every received peer (sim.peer_pool), before any advice",
}
#: The fields without a default: a model must carry them or be given them.
REQUIRED_FIELDS = ("layout_version", "obs_dim", "action_set", "n_actions")
#: How a boolean field may be written (``--policy-meta``, ONNX metadata), lower-cased.
_BOOL_TEXT = {"true": True, "false": False, "1": True, "0": False}
METADATA_PREFIX = "swarmsearch."


class PolicyContractError(ValueError):
    """A policy does not fit the scenario or breaks the contract; the message names what differs."""


class MissingContractKeyError(PolicyContractError):
    """A required contract key is in neither the model's metadata nor the command line (``key``:
    the field name, without the ``swarmsearch.`` prefix)."""

    def __init__(self, message: str, key: str) -> None:
        super().__init__(message)
        self.key = key


def parse_contract_fields(texts: Iterable[str], flag: str = "--policy-meta") -> dict[str, str]:
    """``--policy-meta`` values (``KEY=VALUE[,KEY=VALUE...]``, the option repeatable) as contract
    metadata (``{"swarmsearch.obs_dim": "105", ...}``, the form :meth:`PolicyContract.from_metadata`
    reads). Each key must be one of :data:`CONTRACT_FIELDS` and given once; each value is checked
    here, so a bad one is a :class:`PolicyContractError` naming ``flag`` and the field.
    ``n_actions=none`` (continuous) and ``n_agents=any`` are written as empty values."""
    out: dict[str, str] = {}
    for text in texts:
        for item in (part.strip() for part in text.split(",")):
            if not item:
                continue
            key, sep, value = (part.strip() for part in item.partition("="))
            if not sep:
                raise PolicyContractError(f"{flag} {item!r}: expected KEY=VALUE (keys: {', '.join(CONTRACT_FIELDS)})")
            if key not in CONTRACT_FIELDS:
                raise PolicyContractError(f"{flag}: unknown field {key!r} (fields: {', '.join(CONTRACT_FIELDS)})")
            if METADATA_PREFIX + key in out:
                raise PolicyContractError(f"{flag}: field {key!r} given twice")
            out[METADATA_PREFIX + key] = _checked_field_value(flag, key, value)
    return out


def _checked_field_value(flag: str, key: str, value: str) -> str:
    """One ``--policy-meta`` value in metadata form; PolicyContractError naming the field."""
    def bad(expected: str) -> PolicyContractError:
        return PolicyContractError(f"{flag}: {key} must be {expected}, got {value!r}")

    if key in ("n_actions", "n_agents") and value.lower() in ({"none", "continuous"} if key == "n_actions"
                                                             else {"any"}):
        return ""
    if key in ("layout_version", "obs_dim", "n_actions", "n_agents", "state_dim"):
        try:
            number = int(value)
        except ValueError:
            raise bad("an integer" + {"n_actions": " or none", "n_agents": " or any"}.get(key, "")) from None
        if number < (0 if key == "state_dim" else 1):
            raise bad(">= 0" if key == "state_dim" else ">= 1")
        return str(number)
    if key == "peer_pool":
        if value.lower() not in _BOOL_TEXT:
            raise bad("true or false")
        return str(_BOOL_TEXT[value.lower()])
    if key == "recommended_mode" and value not in DEPLOY_MODES:
        raise bad(" or ".join(DEPLOY_MODES))
    if key == "advisor":
        if value.lower() == "none":
            return ""
        if value not in ADVISORS:
            raise bad("none or one of " + ", ".join(ADVISORS))
    if not value:
        raise bad("a name")
    return value


@dataclass(frozen=True)
class PolicyContract:
    """What a policy declares about itself.

    layout_version / obs_dim: the observation layout it reads (:mod:`sim.observation`).
    action_set / n_actions: the action-set name it acts in (``sim.actions``) and its size
    (``None`` for continuous velocities).
    n_agents: the team size it was built for, or ``None`` for a policy that flies any team size.
    state_dim: the length of its recurrent state (0: memoryless).
    recommended_mode: ``greedy`` or ``sampled``, the mode its evaluation found best.
    advisor: the scripted baseline whose action its observation ends with (:mod:`policy.advice`),
    or None: ``obs_dim`` is then the layout's size plus the advice's.
    peer_pool: whether the observation is followed (before any advice) by the team pooled over
    every received peer (:mod:`sim.peer_pool`, :data:`~sim.peer_pool.PEER_POOL_SIZE` values).
    source: where it came from, for messages (``npz``, ``onnx``, ``python``).
    """

    layout_version: int
    obs_dim: int
    action_set: str
    n_actions: int | None
    n_agents: int | None = None
    state_dim: int = 0
    recommended_mode: str = "greedy"
    advisor: str | None = None
    peer_pool: bool = False
    source: str = "npz"

    def __post_init__(self) -> None:
        if self.obs_dim <= 0:
            raise PolicyContractError(f"obs_dim must be > 0, got {self.obs_dim}")
        if self.n_actions is not None and self.n_actions <= 0:
            raise PolicyContractError(f"n_actions must be > 0 or None (continuous), got {self.n_actions}")
        if self.n_agents is not None and self.n_agents <= 0:
            raise PolicyContractError(f"n_agents must be > 0 or None (any team size), got {self.n_agents}")
        if self.state_dim < 0:
            raise PolicyContractError(f"state_dim must be >= 0, got {self.state_dim}")
        if self.recommended_mode not in DEPLOY_MODES:
            raise PolicyContractError(f"recommended_mode must be one of {DEPLOY_MODES}, got {self.recommended_mode!r}")
        if self.advisor is not None and self.advisor not in ADVISORS:
            raise PolicyContractError(f"advisor must be one of {ADVISORS} or none, got {self.advisor!r}")

    def check_against(self, *, layout_version: int, obs_dim: int, action_set: str, n_actions: int | None,
                      n_uav: int, what: str = "policy") -> None:
        """Raise :class:`PolicyContractError` naming the first difference from what the scenario
        needs; ``obs_dim`` is the observation layout's size (the advice, if any, is added here)."""
        if self.layout_version != layout_version:
            raise PolicyContractError(f"{what} reads observation layout {self.layout_version}, "
                                      f"this version builds layout {layout_version}")
        advice = advice_size(n_actions) if self.advisor is not None else 0
        pool = PEER_POOL_SIZE if self.peer_pool else 0
        if self.obs_dim != obs_dim + pool + advice:
            given = " + ".join([f"{obs_dim}", *([f"{pool} of the peer pool"] if pool else []),
                                *([f"{advice} of {self.advisor}'s advice"] if advice else [])])
            raise PolicyContractError(f"{what} expects observations of {self.obs_dim} values, "
                                      f"the scenario gives {given}")
        if self.action_set != action_set:
            raise PolicyContractError(f"{what} acts in action set {self.action_set!r}, "
                                      f"the scenario uses {action_set!r}")
        if self.n_actions != n_actions:
            raise PolicyContractError(f"{what} has {self.n_actions} actions, action set {action_set!r} has {n_actions}")
        if self.n_agents is not None and self.n_agents != n_uav:
            raise PolicyContractError(f"{what} was built for {self.n_agents} UAVs, the scenario flies {n_uav}")

    def as_metadata(self) -> dict[str, str]:
        """The contract as string key/value pairs (ONNX ``metadata_props``), prefixed ``swarmsearch.``."""
        return {f"swarmsearch.{key}": "" if value is None else str(value) for key, value in vars(self).items()}

    @classmethod
    def from_metadata(cls, props: dict[str, str], *, what: str = "policy") -> PolicyContract:
        """Inverse of :meth:`as_metadata`; a missing or malformed key is a :class:`PolicyContractError`."""
        def get(key: str, *, required: bool = True, default: str = "") -> str:
            full = f"{METADATA_PREFIX}{key}"
            if full not in props:
                if required:
                    raise MissingContractKeyError(f"{what}: metadata key {full!r} is missing", key)
                return default
            return props[full]

        def opt_int(key: str, text: str) -> int | None:
            return None if text == "" else req_int(key, text)

        def req_bool(key: str, text: str) -> bool:
            if text.lower() not in _BOOL_TEXT:
                raise PolicyContractError(f"{what}: metadata key 'swarmsearch.{key}' must be true or false, "
                                          f"got {text!r}")
            return _BOOL_TEXT[text.lower()]

        def req_int(key: str, text: str) -> int:
            try:
                return int(text)
            except ValueError:
                raise PolicyContractError(f"{what}: metadata key 'swarmsearch.{key}' must be an integer, "
                                          f"got {text!r}") from None

        return cls(layout_version=req_int("layout_version", get("layout_version")),
                   obs_dim=req_int("obs_dim", get("obs_dim")),
                   action_set=get("action_set"),
                   n_actions=opt_int("n_actions", get("n_actions")),
                   n_agents=opt_int("n_agents", get("n_agents", required=False)),
                   state_dim=req_int("state_dim", get("state_dim", required=False, default="0")),
                   recommended_mode=get("recommended_mode", required=False, default="greedy"),
                   advisor=get("advisor", required=False) or None,
                   peer_pool=req_bool("peer_pool", get("peer_pool", required=False, default="False")),
                   source=get("source", required=False, default="onnx"))


@runtime_checkable
class DeployablePolicy(Protocol):
    """What the agent flies: a contract and one UAV's decision (see the module docstring)."""

    contract: PolicyContract

    def initial_state(self) -> np.ndarray:
        """(state_dim,) float32 zeros: the state at episode start and after a restart."""
        ...

    def act(self, obs: np.ndarray, state: np.ndarray, *, agent_index: int, greedy: bool = True,
            rng: np.random.Generator | None = None) -> tuple[Any, np.ndarray]:
        """One decision: obs (obs_dim,), state (state_dim,) -> (action, next state (state_dim,))."""
        ...
