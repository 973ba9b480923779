"""``swarmsearch agent``'s options become one typed :class:`AgentConfig`: the URL is parsed
once into a :class:`LinkUrl`, each layer's part is its own frozen dataclass, and a bad value
is refused with the flag's name."""

from __future__ import annotations

import dataclasses
import json

import pytest

from sitl_bridge.agent.config import AgentConfig, AgentOptions, ClockSettings, HilSettings, LinkSettings
from sitl_bridge.cli import build_parser
from sitl_bridge.commands.agent import agent_config_from_args
from sitl_bridge.mavlink.urls import LinkUrl, LinkUrlError


def _config(*argv: str) -> AgentConfig:
    return agent_config_from_args(build_parser().parse_args(["agent", *argv]))


def test_the_options_flow_into_typed_parts() -> None:
    config = _config("--uav", "2", "--connect", "serial:///dev/ttyUSB0:57600", "--backend", "pymavlink",
                     "--speed", "4", "--clock-epoch", "1700000000.5", "--sampled", "--sample-seed", "7",
                     "--tracker", "cv", "--geofence-m", "30", "--arm", "--zenoh-connect", "tcp/127.0.0.1:7447",
                     "--no-multicast-scouting", "--log", "a.jsonl", "--map-digest-steps", "40")
    assert config.link.url == LinkUrl(scheme="serial", device="/dev/ttyUSB0", baud=57600)
    assert config.link.backend == "pymavlink" and config.system_id == 3
    assert config.flight == AgentOptions(uav=2, greedy=False, sample_seed=7, map_digest_steps=40)
    assert config.hil == HilSettings(arm=True, geofence_m=30.0)
    assert config.clock == ClockSettings(speed=4.0, epoch_unix_s=1700000000.5)
    assert config.clock.tolerance_scale == 4.0
    assert config.tracker == "cv" and str(config.log_path) == "a.jsonl"
    assert json.loads(config.zenoh_config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(config.zenoh_config.get_json("scouting/multicast/enabled")) is False
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.tracker = "imm"  # type: ignore[misc]


def test_the_default_url_is_the_px4_sitl_port_of_the_uav() -> None:
    config = _config("--uav", "3")
    assert config.link.url == LinkUrl(scheme="udpin", host="0.0.0.0", port=14543)
    assert config.tracker == "imm" and config.flight.greedy and config.hil.max_home_offset_m == 15.0
    assert config.flight.map_digest_steps == 20


@pytest.mark.parametrize(("argv", "flag"), [
    (["--uav", "0", "--connect", "udpin://0.0.0.0:99999"], "--connect"),
    (["--uav", "0", "--connect", "bogus://x:1"], "--connect"),
    (["--uav", "-1"], "--uav"),
    (["--uav", "0", "--speed", "0"], "--speed"),
    (["--uav", "0", "--max-speed", "-2"], "--max-speed"),
    (["--uav", "0", "--max-mission-s", "nan"], "--max-mission-s"),
    (["--uav", "0", "--geofence-m", "0"], "--geofence-m"),
    (["--uav", "0", "--max-home-offset-m", "inf"], "--max-home-offset-m"),
    (["--uav", "0", "--swarm-id", ""], "--swarm-id"),
    (["--uav", "0", "--map-digest-steps", "-1"], "--map-digest-steps"),
])
def test_bad_values_are_refused_naming_the_flag(argv: list[str], flag: str) -> None:
    with pytest.raises(ValueError, match=f"^{flag}"):
        _config(*argv)


def test_the_parts_check_themselves_when_built_in_code_too() -> None:
    url = LinkUrl(scheme="udpin", host="127.0.0.1", port=14540)
    with pytest.raises(ValueError, match="--backend"):
        LinkSettings(url=url, backend="dronekit")
    with pytest.raises(ValueError, match="--on-complete"):
        AgentOptions(uav=0, on_complete="crash")
    with pytest.raises(ValueError, match="--tracker"):
        AgentConfig(scenario="paper", flight=AgentOptions(uav=0), link=LinkSettings(url=url), tracker="nope")
    assert issubclass(LinkUrlError, ValueError)  # a bad --connect ends the command with one line (exit 2)
