"""One fuzz run against the simulated autopilot server (``sitl``) or an agent's link (``agent``).

``sitl``: a ``swarmsearch sitl`` process flies two vehicles; the fuzzer floods vehicle 1's
port; a normal client (:mod:`.probe`, its own process) receives both vehicles' telemetry.
The server is one thread for all vehicles, so vehicle 2's HEARTBEAT and GLOBAL_POSITION_INT
rates, before and during the flood, measure whether the flood starves it (the criterion:
within 10 %). Vehicle 1's rates are reported too, but its streams may change for good reason:
valid commands among the mutants (SET_MESSAGE_INTERVAL, mode changes, reboot) do that.
Afterwards vehicle 2 must still take off and fly OFFBOARD, vehicle 1 must still answer.

``agent``: a ``swarmsearch sitl`` process flies one vehicle; an agent's
:class:`~sitl_bridge.links.pymavlink_link.PymavlinkLink` (:mod:`.agent_target`, its own
process) listens where the vehicle sends; the fuzzer floods that port. The link's received
GLOBAL_POSITION_INT rate before and during is the criterion (no mutant has that type, so all
of them are the vehicle's); afterwards the link must still fly the vehicle.

Rejects are counted by the target itself: the server's statistics at exit, the link's
``rejects``. The datagrams are generated (seeded) before the clock starts, then sent paced.
"""

from __future__ import annotations

import errno
import logging
import socket
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sitl_bridge.tools.fuzz.children import (
    JsonChild,
    SitlProcess,
    count_rate_hz,
    free_udp_ports,
    heartbeat_rate_hz,
)
from sitl_bridge.tools.fuzz.datagrams import TARGETS, campaign, describe

log = logging.getLogger(__name__)

RATE_TOLERANCE = 0.10


@dataclass(frozen=True)
class FuzzOptions:
    """What to fuzz, how much, how fast."""

    target: str = "sitl"
    datagrams: int = 100_000
    seed: int = 0
    rate_hz: float = 10_000.0
    baseline_s: float = 5.0
    fly_after: bool = True

    def __post_init__(self) -> None:
        if self.target not in TARGETS:
            raise ValueError(f"--target must be one of {', '.join(TARGETS)}, got {self.target!r}")
        if self.datagrams < 1:
            raise ValueError(f"--datagrams must be >= 1, got {self.datagrams}")
        if not 10.0 <= self.rate_hz <= 1_000_000.0:
            raise ValueError(f"--rate must be in [10, 1e6] datagrams/s, got {self.rate_hz}")
        if not 1.0 <= self.baseline_s <= 600.0:
            raise ValueError(f"--baseline must be in [1, 600] s, got {self.baseline_s}")


@dataclass
class FuzzReport:
    """The figures of one run (see :meth:`to_dict`)."""

    target: str
    seed: int
    classes: dict[str, Any]
    datagrams_sent: int = 0
    send_errors: int = 0
    send_seconds: float = 0.0
    target_alive_after: bool = False
    target_exit_code: int | None = None
    target_received_datagrams: int | None = None
    rejects: dict[str, int] = field(default_factory=dict)
    decoded_frames: int | None = None
    ignored: dict[str, int] = field(default_factory=dict)
    accepted_by_type: dict[str, int] = field(default_factory=dict)
    telemetry: dict[str, dict[str, float | None]] = field(default_factory=dict)
    rate_ok: bool = False
    flight_after: dict[str, Any] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)

    @property
    def crashed(self) -> bool:
        return not self.target_alive_after or self.target_exit_code not in (0, None)

    @property
    def ok(self) -> bool:
        flew = self.flight_after.get("ok", True)
        return not self.crashed and self.rate_ok and bool(self.rejects) and flew and not self.errors

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "crashed": self.crashed, "ok": self.ok,
                "send_rate_hz": self.datagrams_sent / self.send_seconds if self.send_seconds else None}


def _send_paced(items: list[tuple[str, bytes]], address: tuple[str, int], rate_hz: float) -> tuple[int, int, float]:
    """Send every datagram to ``address`` at ``rate_hz``; (sent, errors, seconds)."""
    sent = errors = 0
    batch = max(1, int(rate_hz / 1000))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        start = next_t = time.monotonic()
        for i in range(0, len(items), batch):
            for _, data in items[i:i + batch]:
                try:
                    sock.sendto(data, address)
                    sent += 1
                except OSError as exc:
                    errors += 1
                    if exc.errno not in (errno.ECONNREFUSED, errno.ENOBUFS, errno.EAGAIN):
                        raise
            next_t += batch / rate_hz
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return sent, errors, time.monotonic() - start


def _rates(before: float | None, during: float | None) -> dict[str, float | None]:
    ratio = during / before if before and during is not None else None
    return {"before_hz": before, "during_hz": during, "ratio": ratio}


def _within(entry: dict[str, float | None]) -> bool:
    ratio = entry["ratio"]
    return ratio is not None and abs(ratio - 1.0) <= RATE_TOLERANCE


def run_fuzz(options: FuzzOptions, workdir: Path | None = None) -> FuzzReport:
    """Run one campaign (see the module docstring); all processes are stopped before return."""
    items = campaign(options.target, options.datagrams, options.seed, target_sysid=1)
    report = FuzzReport(options.target, options.seed, describe(items))
    with tempfile.TemporaryDirectory(prefix="swarmsearch-fuzz-") as tmp:
        work = Path(workdir or tmp)
        work.mkdir(parents=True, exist_ok=True)
        if options.target == "sitl":
            _fuzz_sitl(options, items, report, work)
        else:
            _fuzz_agent(options, items, report, work)
    return report


def _telemetry_seen(sysid: int) -> Callable[[dict[str, Any]], bool]:
    """A predicate on a probe report: vehicle ``sysid``'s GLOBAL_POSITION_INT has been counted."""
    return lambda report: report.get("counts", {}).get(f"{sysid}:GLOBAL_POSITION_INT", 0) > 0


def _fuzz_sitl(options: FuzzOptions, items: list[tuple[str, bytes]], report: FuzzReport, work: Path) -> None:
    client_base, bind_base = free_udp_ports(2), free_udp_ports(2)
    probe = JsonChild("probe", ["-m", "sitl_bridge.tools.fuzz.probe", "--port", str(client_base),
                                "--port", str(client_base + 1)], work / "probe.log")
    server = SitlProcess(2, bind_base, client_base, work)
    try:
        for sysid in (1, 2):
            probe.wait_for(_telemetry_seen(sysid), 30.0, f"vehicle {sysid}'s telemetry")
        t0 = time.monotonic()
        time.sleep(options.baseline_s)
        t1 = time.monotonic()
        report.datagrams_sent, report.send_errors, report.send_seconds = _send_paced(
            items, ("127.0.0.1", bind_base), options.rate_hz)
        t2 = time.monotonic()
        time.sleep(0.3)  # the last probe line after the flood
        records = probe.snapshot()
        for sysid in (1, 2):
            report.telemetry[f"vehicle{sysid}_GLOBAL_POSITION_INT"] = _rates(
                count_rate_hz(records, "counts", f"{sysid}:GLOBAL_POSITION_INT", t0, t1),
                count_rate_hz(records, "counts", f"{sysid}:GLOBAL_POSITION_INT", t1, t2))
            report.telemetry[f"vehicle{sysid}_HEARTBEAT"] = _rates(heartbeat_rate_hz(records, sysid, t0, t1),
                                                                   heartbeat_rate_hz(records, sysid, t1, t2))
        report.rate_ok = all(_within(report.telemetry[f"vehicle2_{n}"]) for n in ("GLOBAL_POSITION_INT", "HEARTBEAT"))
        report.target_alive_after = server.alive()
        probe.stop()
        if options.fly_after and server.alive():
            report.flight_after = _fly_sitl(client_base)
    finally:
        probe.stop()
        code, stats = server.stop()
    report.target_exit_code = code
    report.rejects = {k: int(v) for k, v in stats.get("rejected_input", {}).items() if v}
    report.target_received_datagrams = stats.get("datagrams_received")
    report.decoded_frames = stats.get("frames_decoded")
    report.ignored = stats.get("ignored_input", {})


def _fly_sitl(client_base: int) -> dict[str, Any]:
    """Vehicle 2 takes off and flies; vehicle 1 (the fuzzed one) still talks to a client."""
    from sitl_bridge.links.pymavlink_link import PymavlinkLink
    from sitl_bridge.mavlink.urls import parse_link_url
    from sitl_bridge.tools.fuzz.agent_target import fly_check

    result: dict[str, Any] = {}
    fuzzed = PymavlinkLink(parse_link_url(f"udpin://127.0.0.1:{client_base}"), system_id=1)
    try:
        fuzzed.connect(10.0)
        result["vehicle1_answers"] = fuzzed.telemetry().system_id == 1
    except Exception as exc:  # reported, not raised: the report says what failed
        result["vehicle1_answers"] = False
        result["vehicle1_error"] = str(exc)
    finally:
        fuzzed.close()
    link = PymavlinkLink(parse_link_url(f"udpin://127.0.0.1:{client_base + 1}"), system_id=2)
    try:
        link.connect(10.0)
        result["vehicle2"] = fly_check(link)
    except Exception as exc:
        result["vehicle2"] = {"ok": False, "error": str(exc)}
    finally:
        link.close()
    result["ok"] = bool(result["vehicle1_answers"] and result["vehicle2"].get("ok"))
    return result


def _fuzz_agent(options: FuzzOptions, items: list[tuple[str, bytes]], report: FuzzReport, work: Path) -> None:
    link_port, bind_base = free_udp_ports(1), free_udp_ports(1)
    server = SitlProcess(1, bind_base, link_port, work)
    agent = JsonChild("agent", ["-m", "sitl_bridge.tools.fuzz.agent_target", "--url", f"udpin://127.0.0.1:{link_port}"],
                      work / "agent.log")
    try:
        agent.wait_for(lambda r: r.get("received", {}).get("GLOBAL_POSITION_INT", 0) > 0, 40.0, "the link's telemetry")
        t0 = time.monotonic()
        time.sleep(options.baseline_s)
        t1 = time.monotonic()
        report.datagrams_sent, report.send_errors, report.send_seconds = _send_paced(
            items, ("127.0.0.1", link_port), options.rate_hz)
        t2 = time.monotonic()
        time.sleep(0.3)
        records = agent.snapshot()
        gpi = _rates(count_rate_hz(records, "received", "GLOBAL_POSITION_INT", t0, t1),
                     count_rate_hz(records, "received", "GLOBAL_POSITION_INT", t1, t2))
        report.telemetry["link_GLOBAL_POSITION_INT"] = gpi
        report.telemetry["link_HEARTBEAT_incl_forged"] = _rates(count_rate_hz(records, "received", "HEARTBEAT", t0, t1),
                                                                count_rate_hz(records, "received", "HEARTBEAT", t1, t2))
        report.rate_ok = _within(gpi)
        last = records[-1] if records else {}
        report.target_alive_after = agent.alive() and bool(last.get("reader_alive")) and bool(last.get("link_alive"))
        report.rejects = {k: int(v) for k, v in last.get("rejects", {}).items() if v}
        report.accepted_by_type = dict(last.get("received", {}))
        report.decoded_frames = sum(report.accepted_by_type.values())
        if options.fly_after and agent.alive():
            agent.send_line("fly")
            report.flight_after = agent.wait_for(lambda r: "flight" in r, 90.0, "the flight after fuzzing")["flight"]
    finally:
        report.target_exit_code = agent.stop()
        code, _ = server.stop()
        if code != 0:
            report.errors.append(f"the sitl server (not the target) exited with {code}")
    if not report.target_alive_after:
        report.errors.append("the agent link died or stopped reading")
    log.info("fuzz agent done: %s", report.rejects)


def print_report(report: FuzzReport, out: Any = sys.stdout) -> None:
    """A human-readable summary."""
    d = report.to_dict()
    print(f"fuzz --target {report.target} --seed {report.seed}: {d['datagrams_sent']} datagrams in "
          f"{report.send_seconds:.1f} s ({(d['send_rate_hz'] or 0):.0f}/s), send errors {report.send_errors}",
          file=out)
    for kind, figures in report.classes.items():
        print(f"  {kind:20s} {figures['datagrams']:8d} datagrams {figures['bytes']:10d} bytes", file=out)
    print(f"  target crashed: {report.crashed} (exit code {report.target_exit_code}); "
          f"datagrams it read (with the post-fuzz clients'): {report.target_received_datagrams}; "
          f"frames decoded: {report.decoded_frames}", file=out)
    print(f"  rejects counted by the target: {report.rejects}", file=out)
    for name, rates in report.telemetry.items():
        before, during, ratio = rates["before_hz"], rates["during_hz"], rates["ratio"]
        text = "n/a" if ratio is None else f"{before:.2f} Hz -> {during:.2f} Hz (x{ratio:.3f})"
        print(f"  {name:32s} {text}", file=out)
    print(f"  telemetry within {RATE_TOLERANCE:.0%}: {report.rate_ok}; flight after: {report.flight_after}", file=out)
    for error in report.errors:
        print(f"  error: {error}", file=out)
    print(f"  result: {'OK' if report.ok else 'FAILED'}", file=out)
