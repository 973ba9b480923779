"""The typed configuration of one agent process, built once (``swarmsearch agent`` parses its
options into an :class:`AgentConfig`) and handed down: each layer takes only its part.

==========================  ====================================================================
part                        taken by
==========================  ====================================================================
:class:`AgentOptions`       the runner (:class:`~sitl_bridge.agent.runner.AgentRunner`)
:class:`LinkSettings`       the link factory (:func:`~sitl_bridge.links.factory.make_link`): the
                            parsed :class:`~sitl_bridge.mavlink.urls.LinkUrl`, backend, key file
:class:`HilSettings`        the hardware-in-the-loop guards (:mod:`sitl_bridge.agent.hil`)
:class:`ClockSettings`      the swarm clock (:class:`~sitl_bridge.agent.swarm_clock.SwarmClock`)
``zenoh_config``            the swarm bus (:class:`~sitl_bridge.bus.session.SwarmBus`): a ready
                            ``zenoh.Config``
``tracker``                 :func:`sitl_bridge.tracking.make_tracker` (a name of its registry)
==========================  ====================================================================

Every value is checked when its part is made; the error names the command-line flag the
value comes from. Times are swarm seconds unless named ``wall``; distances metres; speeds m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sitl_bridge.links.factory import BACKENDS, DEFAULT_BACKEND
from sitl_bridge.mavlink.urls import LinkUrl
from sitl_bridge.tracking.registry import DEFAULT_TRACKER, TRACKERS

#: What the agent may do once the team has found every target (``--on-complete``).
ON_COMPLETE = ("hold", "land", "rtl")
#: How the agent treats peers' team messages (``--comm-model``, :mod:`sitl_bridge.agent.radio`):
#: through the scenario's ``[comm]`` radio, or as zenoh delivers them (a real radio's own limits).
COMM_MODELS = ("scenario", "off")
#: The scripted baselines the agent flies by name (``--policy NAME``) through the decision path
#: of a trained policy: :mod:`sitl_bridge.agent.sweep_policy` and :mod:`sitl_bridge.agent.baseline_policy`.
AGENT_BASELINES = ("lawnmower", "herding-sweep", "drift-sweep", "pooled-sweep", "bayes-search", "greedy-frontier")
#: A full team map in every this many own team messages by default (``--map-digest-steps``,
#: :class:`sitl_bridge.agent.team.TeamKnowledge`): 20 decision steps, 10 s of swarm time at the
#: shipped scenarios' ``step_s`` of 0.5 s.
DEFAULT_MAP_DIGEST_STEPS = 20
#: The vehicle's acceleration, m/s^2, the safety layer's braking model assumes by default
#: (``--brake-accel``, :func:`sitl_bridge.agent.safety.reach_path`): the lower of the firmware
#: defaults, ArduCopter's WPNAV_ACCEL (250 cm/s^2) and PX4's MPC_ACC_HOR (3 m/s^2).
DEFAULT_BRAKE_ACCEL_M_S2 = 2.5
#: Default largest distance, metres, between the vehicle and where the scenario expects it.
DEFAULT_MAX_HOME_OFFSET_M = 15.0


def _require_positive(value: float | None, flag: str, *, optional: bool = True) -> None:
    if value is None and optional:
        return
    if value is None or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{flag} must be a positive number, got {value!r}")


def _require_choice(value: str, flag: str, choices: tuple[str, ...] | list[str]) -> None:
    if value not in choices:
        raise ValueError(f"{flag} must be one of {', '.join(choices)}, got {value!r}")


@dataclass(frozen=True)
class AgentOptions:
    """How one agent flies (the runner's part). Times are swarm seconds unless named ``wall``.

    uav: this UAV's index (``--uav``); on_complete: hold, land or rtl (``--on-complete``);
    dry_run: never arm or send setpoints (``--dry-run``); greedy: the policy's most probable
    action, else sampled with ``sample_seed`` (``--sampled``, ``--sample-seed``);
    max_speed_m_s: the speed limit (``--max-speed``; None: the scenario's); brake_accel_m_s2:
    the acceleration of the safety layer's braking model (``--brake-accel``); max_mission_s:
    give up after this long (``--max-mission-s``; None: the scenario's episode); comm_model:
    ``scenario`` (apply the scenario's ``[comm]`` radio to peers' team messages) or ``off``
    (``--comm-model``, :mod:`sitl_bridge.agent.radio`); comm_seed: the seed of its losses,
    combined with the UAV index (``--comm-seed``); map_digest_steps: a full team map in every
    this many own team messages, 0 for only when a peer is heard anew (``--map-digest-steps``,
    :class:`sitl_bridge.agent.team.TeamKnowledge`).
    """

    uav: int
    swarm_id: str = "default"
    on_complete: str = "hold"
    dry_run: bool = False
    greedy: bool = True
    sample_seed: int = 0
    max_speed_m_s: float | None = None
    brake_accel_m_s2: float = DEFAULT_BRAKE_ACCEL_M_S2
    max_mission_s: float | None = None
    connect_timeout_s: float = 30.0
    linger_s: float = 1.0
    stall_wall_s: float = 1.5
    relink_settle_wall_s: float = 1.0
    comm_model: str = "scenario"
    comm_seed: int = 0
    map_digest_steps: int = DEFAULT_MAP_DIGEST_STEPS

    def __post_init__(self) -> None:
        if isinstance(self.uav, bool) or not isinstance(self.uav, int) or self.uav < 0:
            raise ValueError(f"--uav must be a UAV index >= 0, got {self.uav!r}")
        if not self.swarm_id:
            raise ValueError("--swarm-id must not be empty")
        _require_choice(self.on_complete, "--on-complete", ON_COMPLETE)
        _require_choice(self.comm_model, "--comm-model", COMM_MODELS)
        _require_positive(self.max_speed_m_s, "--max-speed")
        _require_positive(self.brake_accel_m_s2, "--brake-accel", optional=False)
        _require_positive(self.max_mission_s, "--max-mission-s")
        if (isinstance(self.map_digest_steps, bool) or not isinstance(self.map_digest_steps, int)
                or self.map_digest_steps < 0):
            raise ValueError(f"--map-digest-steps must be an integer >= 0, got {self.map_digest_steps!r}")


@dataclass(frozen=True)
class LinkSettings:
    """The autopilot link: the parsed ``--connect`` URL, ``--backend`` and ``--signing-key``."""

    url: LinkUrl
    backend: str = DEFAULT_BACKEND
    signing_key_file: Path | None = None

    def __post_init__(self) -> None:
        _require_choice(self.backend, "--backend", BACKENDS)


@dataclass(frozen=True)
class HilSettings:
    """The hardware-in-the-loop guards: ``--arm``, ``--real-vehicle``, ``--geofence-m`` (None:
    the scenario box only) and ``--max-home-offset-m`` (metres)."""

    arm: bool = False
    real_vehicle: bool = False
    geofence_m: float | None = None
    max_home_offset_m: float = DEFAULT_MAX_HOME_OFFSET_M

    def __post_init__(self) -> None:
        _require_positive(self.geofence_m, "--geofence-m")
        _require_positive(self.max_home_offset_m, "--max-home-offset-m", optional=False)


@dataclass(frozen=True)
class ClockSettings:
    """The swarm clock: ``--speed`` (simulated seconds per wall second) and ``--clock-epoch``
    (Unix seconds the simulator's clock started at; None: now)."""

    speed: float = 1.0
    epoch_unix_s: float | None = None

    def __post_init__(self) -> None:
        _require_positive(self.speed, "--speed", optional=False)

    @property
    def tolerance_scale(self) -> float:
        """How much wall-clock tolerances (freshness, clock resync) grow in swarm seconds."""
        return max(self.speed, 1.0)


@dataclass(frozen=True)
class AgentConfig:
    """Everything one agent process needs (see the module docstring for who takes what).

    scenario: a shipped scenario name or a .toml path (``--scenario``); policy: a shipped
    policy name or .npz path (``--policy``; None: the scenario's name); policy_meta: contract
    metadata for an .onnx model (``--policy-meta``, as (key, value) pairs of
    :func:`policy.runtime.contract.parse_contract_fields`); zenoh_config: a ready
    ``zenoh.Config``, described for error messages by ``zenoh_origin``; log_path: the
    JSON-lines event log (``--log``; None: none).
    """

    scenario: str
    flight: AgentOptions
    link: LinkSettings
    policy: str | None = None
    policy_meta: tuple[tuple[str, str], ...] = ()
    hil: HilSettings = field(default_factory=HilSettings)
    clock: ClockSettings = field(default_factory=ClockSettings)
    zenoh_config: Any = None
    zenoh_origin: str = "zenoh defaults"
    tracker: str = DEFAULT_TRACKER
    log_path: Path | None = None

    def __post_init__(self) -> None:
        _require_choice(self.tracker, "--tracker", list(TRACKERS))

    @property
    def uav(self) -> int:
        return self.flight.uav

    @property
    def system_id(self) -> int:
        """The MAVLink system id of this UAV's vehicle: uav + 1, as PX4 SITL numbers its
        instances (PX4-Autopilot ROMFS/px4fmu_common/init.d-posix/rcS, "multi-instance setup":
        ``param set MAV_SYS_ID $((px4_instance+1))``)."""
        return self.flight.uav + 1
