"""The one builder of ``swarmsearch sitl`` / ``agent`` argument lists (sitl_bridge/swarm/argv.py)
says what the commands' own parser reads back."""

from __future__ import annotations

from pathlib import Path

from sitl_bridge.cli import build_parser
from sitl_bridge.swarm.argv import ZenohArgs, agent_argv, sitl_argv

HUB = "tcp/127.0.0.1:40123"


def test_sitl_argv_parses_back_to_what_was_asked() -> None:
    argv = sitl_argv(scenario="large", vehicles=8, speed=4.0, base_port=15000, bind_host="127.0.0.1",
                     bind_base_port=0, gcs_bind_base_port=0, swarm_id="s1", clock_epoch=1700000000.123456,
                     seed=3, world_hz=10.0, tlog_dir=Path("out/tlogs"), stats_json=Path("out/stats.json"),
                     no_obstacles=True, zenoh=ZenohArgs.via_hub(HUB))
    args = build_parser().parse_args(argv)
    assert args.command == "sitl"
    assert (args.scenario, args.vehicles, args.speed, args.base_port, args.bind_host) == (
        "large", 8, 4.0, 15000, "127.0.0.1")
    assert (args.bind_base_port, args.gcs_bind_base_port, args.swarm_id, args.seed, args.world_hz) == (
        0, 0, "s1", 3, 10.0)
    assert args.clock_epoch == 1700000000.123456  # the epoch survives to the last digit (repr)
    assert args.tlog_dir == Path("out/tlogs") and args.stats_json == Path("out/stats.json") and args.no_obstacles
    assert (args.zenoh_connect, args.zenoh_listen, args.zenoh_multicast_scouting) == (
        [HUB], ["tcp/127.0.0.1:0"], False)


def test_unset_values_leave_the_commands_defaults() -> None:
    assert sitl_argv(scenario="paper") == ["sitl", "--scenario", "paper"]
    defaults = build_parser().parse_args(["agent", "--uav", "1"])
    args = build_parser().parse_args(agent_argv(uav=1, scenario="paper"))
    assert vars(args) == vars(defaults)


def test_agent_argv_parses_back_to_what_was_asked() -> None:
    argv = agent_argv(uav=2, scenario="paper", policy="p.npz", connect="udpin://127.0.0.1:15002", backend="pymavlink",
                      swarm_id="s1", speed=4.0, clock_epoch=1700000000.5, on_complete="land", max_mission_s=400.0,
                      sample_seed=7, log=Path("out/agent2.jsonl"), dry_run=True, zenoh=ZenohArgs.via_hub(HUB),
                      extra=("--max-speed", "3"))
    args = build_parser().parse_args(argv)
    assert args.command == "agent"
    assert (args.uav, args.scenario, args.policy, args.connect, args.backend) == (
        2, "paper", "p.npz", "udpin://127.0.0.1:15002", "pymavlink")
    assert (args.swarm_id, args.speed, args.clock_epoch, args.on_complete, args.max_mission_s) == (
        "s1", 4.0, 1700000000.5, "land", 400.0)
    assert args.sampled and args.sample_seed == 7 and args.dry_run and args.log == "out/agent2.jsonl"
    assert args.max_speed == 3.0  # extra arguments go last, as given
    assert (args.zenoh_connect, args.zenoh_multicast_scouting) == ([HUB], False)


def test_the_comm_model_and_its_seed_reach_the_agent_from_the_swarm(tmp_path: Path) -> None:
    from sitl_bridge.commands.agent import agent_config_from_args
    from sitl_bridge.swarm.launcher import SwarmConfig, _agent_argv

    argv = agent_argv(uav=1, scenario="attrition", comm_model="off", comm_seed=4)
    flight = agent_config_from_args(build_parser().parse_args(argv)).flight
    assert (flight.comm_model, flight.comm_seed) == ("off", 4)
    defaults = agent_config_from_args(build_parser().parse_args(["agent", "--uav", "1"])).flight
    assert (defaults.comm_model, defaults.comm_seed) == ("scenario", 0)
    launched = _agent_argv(SwarmConfig(scenario="attrition", seed=9, policy="bayes-search"), 3, "bayes-search", 14543,
                           "s", 0.0, ZenohArgs.via_hub(HUB), tmp_path)
    args = build_parser().parse_args(launched[launched.index("agent"):])
    assert (args.comm_model, args.comm_seed, args.policy) == ("scenario", 9, "bayes-search")
