"""``swarmsearch fuzz``: the seeded malformed datagrams, and short real runs against the
simulated autopilot server and an agent's pymavlink link (processes on loopback UDP)."""

from __future__ import annotations

import pytest

from sitl_bridge.cli import main
from sitl_bridge.mavlink.framing import FrameDecoder
from sitl_bridge.tools.fuzz.campaign import FuzzOptions, run_fuzz
from sitl_bridge.tools.fuzz.datagrams import CLASSES, campaign, describe


def test_campaign_is_a_function_of_the_seed_with_every_class() -> None:
    first = campaign("sitl", 1400, seed=11)
    assert first == campaign("sitl", 1400, seed=11)
    assert first != campaign("sitl", 1400, seed=12)
    shares = describe(first)
    assert {kind: shares[kind]["datagrams"] for kind in CLASSES} == dict.fromkeys(CLASSES, 200)
    assert any(data == b"" for kind, data in first if kind == "wrong_length")
    assert any(len(data) > 1 and data[0] == 0xFD and data[1] == 0 for kind, data in first if kind == "wrong_length")


@pytest.mark.parametrize("target", ["sitl", "agent"])
def test_each_class_meets_the_parser_as_intended(target: str) -> None:
    decoder = FrameDecoder()
    by_kind: dict[str, int] = {}
    for kind, data in campaign(target, 2100, seed=5):
        by_kind[kind] = by_kind.get(kind, 0) + len(decoder.decode(data))
    assert by_kind["valid_crc_mutation"] == 300  # every mutant passes the parser to the handlers
    for kind in ("random_bytes", "truncated", "bad_crc", "unknown_msgid"):
        assert by_kind[kind] == 0, kind
    assert 0 < by_kind["wrong_length"] < 300  # only the valid-CRC short payloads decode
    for reason in ("truncated", "bad_crc", "unknown_msgid", "bad_length", "garbage_bytes"):
        assert decoder.rejects[reason] > 0, reason


def test_fuzz_options_are_checked() -> None:
    with pytest.raises(ValueError, match="--target"):
        FuzzOptions(target="router")
    with pytest.raises(ValueError, match="--datagrams"):
        FuzzOptions(datagrams=0)


@pytest.mark.network
def test_short_fuzz_of_the_server_no_crash_rejects_counted_and_it_still_flies() -> None:
    report = run_fuzz(FuzzOptions(target="sitl", datagrams=5000, seed=3, rate_hz=2500.0, baseline_s=2.0))
    assert report.datagrams_sent == 5000
    assert not report.crashed and report.target_exit_code == 0
    for reason in ("garbage_bytes", "truncated", "bad_crc", "unknown_msgid", "bad_length", "invalid_value"):
        assert report.rejects.get(reason, 0) > 0, (reason, report.rejects)
    assert report.ignored.get("other_system", 0) > 0  # mutated target ids reached the handler
    assert report.flight_after["ok"], report.flight_after
    assert report.flight_after["vehicle2"]["moved_north_m"] >= 5.0
    rates = report.telemetry["vehicle2_GLOBAL_POSITION_INT"]
    assert rates["before_hz"] and rates["during_hz"], rates  # measured (the 10 % check is the command's)


@pytest.mark.network
@pytest.mark.slow
def test_short_fuzz_of_an_agent_link_no_crash_rejects_counted_and_it_still_flies() -> None:
    report = run_fuzz(FuzzOptions(target="agent", datagrams=5000, seed=4, rate_hz=2500.0, baseline_s=2.0))
    assert report.datagrams_sent == 5000
    assert not report.crashed and report.target_alive_after and report.target_exit_code == 0
    for reason in ("bad_data", "truncated", "unknown_msgid"):
        assert report.rejects.get(reason, 0) > 0, (reason, report.rejects)
    assert report.rejects.get("handler_error", 0) == 0, report.rejects
    assert report.accepted_by_type.get("STATUSTEXT", 0) > 0  # mutants reached the link's handlers
    assert report.flight_after["ok"], report.flight_after
    assert report.telemetry["link_GLOBAL_POSITION_INT"]["during_hz"]


@pytest.mark.network
def test_fuzz_command_reports_json(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    code = main(["fuzz", "--target", "sitl", "--datagrams", "700", "--rate", "1000", "--baseline", "1",
                 "--no-flight", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert report["datagrams_sent"] == 700 and report["crashed"] is False
    assert sum(c["datagrams"] for c in report["classes"].values()) == 700
    assert code == (0 if report["ok"] else 1)
