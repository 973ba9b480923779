"""The scenario's limited radio applied to the team messages an agent receives over zenoh.

In the simulator a scenario's ``[comm]`` table (:mod:`sim.comm`) decides which team messages a
UAV hears: within ``comm.range`` world units of the sender, lost with probability
``comm.drop_prob``, delivered ``comm.delay_steps`` steps late. Zenoh on one machine delivers
every message at once, so a deployed swarm would see more than the policy was trained with.
:class:`TeamIntake` puts the same rules between the bus and the agent's team knowledge
(``--comm-model scenario``, the default), with the simulator's own functions
(:func:`sim.comm.within_range`, :func:`sim.comm.survives_loss`):

- range: the sender's position in the message against the agent's own position when the
  message is taken off the bus (local NED metres in the scenario frame, converted to world
  units: :func:`sim.geo.ned_m_to_world`);
- loss: one uniform draw per message from a generator seeded by (``seed``, own UAV, sender,
  the message's ``seq``), so whether a message is lost depends on the message, not on the
  order zenoh happened to deliver it in: runs with the same seed repeat;
- delay: a message taken off the bus in decision step k is handed on in step
  k + ``delay_steps`` (heard then, for the staleness of the peer).

A team message that carries the sender's whole team map (``explored_map``, the
resynchronisation of :class:`sitl_bridge.agent.team.TeamKnowledge`) is just another team
message here: heard within range, lost by the same draw, as late as any other; a lost one is
repaired by a later map, never re-sent past these rules.

Perfect comms (no ``[comm]`` table) and ``--comm-model off`` (a real radio, which has its
own range and losses) hand every message on in the step it arrived, as before this model.
Not modelled here: zenoh liveliness (a peer's token going away is heard at any range, as the
loss of a link is on a real radio) and a peer's presence, which keeps the agent's staleness
rule (:class:`sitl_bridge.agent.team.TeamKnowledge`) instead of the simulator's "a message
arrived this step".
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from sim.comm import survives_loss, within_range
from sim.geo import ned_m_to_world
from sim.scenario import Comm, Scenario
from sitl_bridge.agent.config import COMM_MODELS
from sitl_bridge.bus.messages import TeamMessage

__all__ = ["COMM_MODELS", "DROPPED", "OUT_OF_RANGE", "Pending", "TeamIntake"]

#: Why :meth:`TeamIntake.offer` refused a message.
OUT_OF_RANGE, DROPPED = "out_of_range", "dropped"


@dataclass(frozen=True)
class Pending:
    """A message accepted at step ``arrived_step`` and heard at ``heard_s`` (receiver's clock)."""

    msg: TeamMessage
    heard_s: float
    arrived_step: int


class TeamIntake:
    """Peers' team messages through ``comm`` (None: perfect comms) for UAV ``own_uav``.

    meters_per_unit: the scenario's (positions arrive in NED metres); seed: the agent's comm
    seed (``--comm-seed``). ``counts`` holds accepted / out_of_range / dropped / delivered.
    """

    def __init__(self, comm: Comm | None, meters_per_unit: float, own_uav: int, seed: int = 0,
                 source: str = "") -> None:
        self.comm = comm
        self.own_uav = int(own_uav)
        self.seed = int(seed)
        self.source = source
        self._mpu = float(meters_per_unit)
        self._queue: deque[Pending] = deque()
        self.counts: Counter[str] = Counter()

    @classmethod
    def for_scenario(cls, scenario: Scenario, mode: str, own_uav: int, seed: int = 0) -> TeamIntake:
        """The intake ``--comm-model mode`` asks for: the scenario's ``[comm]`` or none."""
        if mode not in COMM_MODELS:
            raise ValueError(f"--comm-model must be one of {', '.join(COMM_MODELS)}, got {mode!r}")
        comm = scenario.comm if mode == "scenario" else None
        return cls(comm, scenario.space.meters_per_unit, own_uav, seed, source=f"{scenario.source} [comm]")

    @property
    def delay_steps(self) -> int:
        return 0 if self.comm is None else self.comm.delay_steps

    def describe(self) -> str:
        """The model in force, in words (the agent logs it at start)."""
        if self.comm is None:
            return "off: every team message is taken as zenoh delivers it"
        c = self.comm
        reach = f"range {c.range:g} world units ({c.range * self._mpu:g} m)" if c.range is not None else "any range"
        return (f"scenario ({self.source}): {reach}, drop_prob {c.drop_prob:g}, "
                f"delay {c.delay_steps} step(s), seed {self.seed}")

    def as_dict(self) -> dict[str, object]:
        """JSON-ready: the model and what it did (for the agent's log and summary)."""
        c = self.comm
        return {"model": "off" if c is None else "scenario",
                "range": None if c is None else c.range, "drop_prob": 0.0 if c is None else c.drop_prob,
                "delay_steps": self.delay_steps, "seed": self.seed,
                "counts": {k: int(self.counts[k]) for k in ("accepted", OUT_OF_RANGE, DROPPED, "delivered")}}

    def loss_draw(self, sender: int, seq: int) -> float:
        """The uniform in [0, 1) that decides whether message ``seq`` of ``sender`` is lost here."""
        seq_word = int(seq) % (1 << 63)
        return float(np.random.default_rng(np.random.SeedSequence(
            [self.seed % (1 << 63), self.own_uav, int(sender), seq_word])).random())

    def offer(self, msg: TeamMessage, heard_s: float, own_pos_ned_m: np.ndarray | tuple[float, float, float],
              step: int) -> str | None:
        """Take ``msg`` off the bus in decision step ``step``: None when accepted (queued until
        :meth:`deliver` of step ``step + delay_steps``), else why it was refused."""
        if self.comm is not None:
            own = ned_m_to_world(np.asarray(own_pos_ned_m, float), self._mpu)
            sender = ned_m_to_world(np.asarray(msg.pos_ned_m, float), self._mpu)
            reason = None
            if not within_range(self.comm, own, sender):
                reason = OUT_OF_RANGE
            elif self.comm.drop_prob > 0.0 and not survives_loss(self.comm, self.loss_draw(msg.uav, msg.seq)):
                reason = DROPPED
            if reason is not None:
                self.counts[reason] += 1
                return reason
        self.counts["accepted"] += 1
        self._queue.append(Pending(msg, float(heard_s), int(step)))
        return None

    def deliver(self, step: int, now_s: float) -> list[tuple[TeamMessage, float]]:
        """The accepted messages due in decision step ``step``, in arrival order, each with the
        time it is heard: when it came off the bus, or ``now_s`` for a delayed one."""
        out: list[tuple[TeamMessage, float]] = []
        delay = self.delay_steps
        while self._queue and self._queue[0].arrived_step + delay <= step:
            item = self._queue.popleft()
            out.append((item.msg, item.heard_s if delay == 0 else float(now_s)))
        self.counts["delivered"] += len(out)
        return out

    def in_flight(self) -> int:
        """Accepted messages not handed on yet."""
        return len(self._queue)
