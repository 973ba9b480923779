"""``--policy-meta``: the contract of an .onnx model exported without swarmsearch metadata, given on
the command line (agent, swarm, eval). A model written here with onnx.helper carries no metadata
at all; with the contract on the command line it flies (and evaluates) exactly as the same model
carrying the contract does; every bad field is one line naming it, exit 2."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from policy.runtime.contract import PolicyContractError, parse_contract_fields
from policy.runtime.loading import contract_hint, load_deployable_policy
from sim.scenario import load_scenario
from sitl_bridge.cli import main
from sitl_bridge.swarm.argv import policy_meta_args
from tests.policy.runtime.onnx_models import PAPER, linear_model

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")
SCENARIO = load_scenario("paper")
PAPER_META = "layout_version=3,obs_dim=105,action_set=paper5,n_actions=5"


def test_fields_parse_into_metadata_and_back_into_agent_arguments() -> None:
    fields = parse_contract_fields([PAPER_META, "state_dim=0, n_agents=any", "recommended_mode=sampled"])
    assert fields == {"swarmsearch.layout_version": "3", "swarmsearch.obs_dim": "105",
                      "swarmsearch.action_set": "paper5", "swarmsearch.n_actions": "5", "swarmsearch.state_dim": "0",
                      "swarmsearch.n_agents": "", "swarmsearch.recommended_mode": "sampled"}
    assert parse_contract_fields(["n_actions=none"]) == {"swarmsearch.n_actions": ""}
    argv = policy_meta_args(fields)
    assert argv[0] == "--policy-meta" and parse_contract_fields(argv[1:]) == fields


@pytest.mark.parametrize(("text", "message"), [
    ("obs_dim=lots", "--policy-meta: obs_dim must be an integer, got 'lots'"),
    ("n_actions=two", "--policy-meta: n_actions must be an integer or none, got 'two'"),
    ("n_agents=0", "--policy-meta: n_agents must be >= 1, got '0'"),
    ("state_dim=-1", "--policy-meta: state_dim must be >= 0, got '-1'"),
    ("recommended_mode=best", "--policy-meta: recommended_mode must be greedy or sampled, got 'best'"),
    ("action_set=", "--policy-meta: action_set must be a name, got ''"),
    ("obs_size=105", "--policy-meta: unknown field 'obs_size' (fields: layout_version, obs_dim,"),
    ("obs_dim", "--policy-meta 'obs_dim': expected KEY=VALUE"),
    ("obs_dim=105,obs_dim=104", "--policy-meta: field 'obs_dim' given twice"),
])
def test_each_bad_field_is_one_line_naming_it(text: str, message: str) -> None:
    with pytest.raises(PolicyContractError) as err:
        parse_contract_fields([text])
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_a_model_without_metadata_loads_with_the_contract_given_and_acts_as_with_its_own(tmp_path) -> None:
    bare = linear_model(tmp_path / "bare.onnx", metadata={})
    own = linear_model(tmp_path / "own.onnx")
    policy = load_deployable_policy(str(bare), SCENARIO, parse_contract_fields([PAPER_META]))
    reference = load_deployable_policy(str(own), SCENARIO)
    assert policy.contract == reference.contract == PAPER
    rng = __import__("numpy").random.default_rng(1)
    for _ in range(20):
        obs = rng.normal(0, 1, 105).astype("float32")
        assert int(policy.act(obs, policy.initial_state(), agent_index=0)[0]) == \
            int(reference.act(obs, reference.initial_state(), agent_index=0)[0])


def test_a_model_without_metadata_and_without_fields_is_refused_with_what_the_scenario_needs(tmp_path) -> None:
    bare = linear_model(tmp_path / "bare.onnx", metadata={})
    with pytest.raises(PolicyContractError) as err:
        load_deployable_policy(str(bare), SCENARIO)
    text = str(err.value)
    assert "metadata key 'swarmsearch.layout_version' is missing" in text and "\n" not in text
    assert f"--policy-meta (scenario 'paper' needs {PAPER_META})" in text and contract_hint(SCENARIO) == PAPER_META
    partial = parse_contract_fields(["layout_version=3,obs_dim=105,action_set=paper5"])
    with pytest.raises(PolicyContractError, match=re.escape("metadata key 'swarmsearch.n_actions' is missing")):
        load_deployable_policy(str(bare), SCENARIO, partial)


def test_given_fields_are_still_checked_against_the_scenario_and_the_model(tmp_path) -> None:
    bare = linear_model(tmp_path / "bare.onnx", metadata={})
    wrong_obs = parse_contract_fields(["layout_version=3,obs_dim=104,action_set=paper5,n_actions=5"])
    with pytest.raises(PolicyContractError, match="input 'obs' has 105 values per row, the contract says 104"):
        load_deployable_policy(str(bare), SCENARIO, wrong_obs)
    narrow_obs = linear_model(tmp_path / "narrow_obs.onnx", metadata={}, width=104)  # fits its fields, not paper
    with pytest.raises(PolicyContractError, match="expects observations of 104 values, the scenario gives 105"):
        load_deployable_policy(str(narrow_obs), SCENARIO, wrong_obs)
    narrow = linear_model(tmp_path / "narrow.onnx", metadata={}, n_out=4)  # the graph disagrees with the fields
    with pytest.raises(PolicyContractError, match="output 'logits' has 4 values per row, the contract says 5"):
        load_deployable_policy(str(narrow), SCENARIO, parse_contract_fields([PAPER_META]))
    with pytest.raises(PolicyContractError, match=re.escape("--policy-meta applies to .onnx models only")):
        load_deployable_policy("paper", SCENARIO, parse_contract_fields([PAPER_META]))


def test_eval_of_a_bare_model_with_policy_meta_equals_eval_of_the_model_carrying_it(tmp_path, capsys) -> None:
    bare = linear_model(tmp_path / "bare.onnx", metadata={})
    own = linear_model(tmp_path / "own.onnx")
    args = ["eval", "--scenario", "paper", "--episodes", "4", "--n-envs", "2", "--seed", "5", "--json"]
    assert main([*args, "--policy", str(bare), "--policy-meta", PAPER_META]) == 0
    with_meta = json.loads(capsys.readouterr().out)
    assert main([*args, "--policy", str(own)]) == 0
    carried = json.loads(capsys.readouterr().out)
    keys = ("success_rate", "mean_steps_to_find_all", "collisions_per_episode", "coverage", "episodes")
    assert {k: with_meta[k] for k in keys} == {k: carried[k] for k in keys}
    assert main([*args, "--policy", "lawnmower", "--policy-meta", PAPER_META]) == 2
    assert "--policy-meta applies to .onnx models only" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["agent", "eval"])
def test_bad_policy_meta_on_the_command_line_exits_2_with_one_line(tmp_path, command: str) -> None:
    bare = linear_model(tmp_path / "bare.onnx", metadata={})
    where = ["--uav", "0"] if command == "agent" else ["--episodes", "1"]
    argv = [sys.executable, "-m", "sitl_bridge", command, "--scenario", "paper", *where, "--policy", str(bare),
            "--policy-meta", "layout_version=3,obs_dim=105,action_set=paper5,n_actions=many"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert lines == [f"swarmsearch {command}: error: --policy-meta: n_actions must be an integer or none, "
                     "got 'many'"]


def test_the_agent_refuses_a_bare_model_before_connecting_and_names_what_to_give(tmp_path) -> None:
    bare = linear_model(tmp_path / "bare.onnx", metadata={})
    argv = [sys.executable, "-m", "sitl_bridge", "agent", "--uav", "0", "--scenario", "paper", "--policy", str(bare),
            "--connect", "udpin://127.0.0.1:9"]  # nothing there: the refusal comes first
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("swarmsearch agent: error: ") and f"needs {PAPER_META}" in last
