"""The ONNX Runtime policy: the contract read from metadata_props, the model's inputs and
outputs checked, every bad model refused with one line naming what differs, NaN at run time
a PolicyRuntimeError; and the python:module:factory way in, with its bad factories."""

from __future__ import annotations

import re

import numpy as np
import pytest

from policy.runtime.contract import PolicyContractError
from policy.runtime.errors import PolicyRuntimeError
from policy.runtime.loading import load_deployable_policy, policy_kind
from sim.scenario import load_scenario
from tests.policy.runtime.onnx_models import PAPER, linear_model

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")
SCENARIO = load_scenario("paper")


def test_a_fitting_model_loads_with_one_thread_and_acts_as_its_logits_say(tmp_path) -> None:
    weight = np.zeros((105, 5), np.float32)
    weight[0, 3] = 1.0  # logits = (0, 0, 0, obs[0], 0)
    policy = load_deployable_policy(str(linear_model(tmp_path / "m.onnx", weight=weight)), SCENARIO)
    assert policy.contract == PAPER
    options = policy.session.get_session_options()
    assert (options.intra_op_num_threads, options.inter_op_num_threads) == (1, 1)
    obs = np.zeros(105, np.float32)
    obs[0] = 2.0
    action, state = policy.act(obs, policy.initial_state(), agent_index=0)
    assert int(action) == 3 and state.shape == (0,)
    obs[0] = -2.0
    assert int(policy.act(obs, state, agent_index=0)[0]) != 3
    draws = {int(policy.act(obs, state, agent_index=0, greedy=False, rng=np.random.default_rng(s))[0])
             for s in range(40)}
    assert len(draws) > 1, "sampled actions draw from the softmax"


def _message(tmp_path, **model) -> str:
    path = linear_model(tmp_path / "bad.onnx", **model)
    with pytest.raises(PolicyContractError) as err:
        load_deployable_policy(str(path), SCENARIO)
    text = str(err.value)
    assert "\n" not in text and str(path) in text
    return text


def test_wrong_input_size_is_refused_naming_both_sizes(tmp_path) -> None:
    meta = {**PAPER.as_metadata(), "swarmsearch.obs_dim": "104"}
    assert "expects observations of 104 values, the scenario gives 105" in _message(tmp_path, width=104, metadata=meta)
    # metadata right, graph wrong: the input itself is named
    assert "input 'obs' has 104 values per row, the contract says 105" in _message(tmp_path, width=104)


def test_wrong_number_of_actions_is_refused(tmp_path) -> None:
    meta = {**PAPER.as_metadata(), "swarmsearch.n_actions": "7"}
    assert "has 7 actions, action set 'paper5' has 5" in _message(tmp_path, n_out=7, metadata=meta)
    assert "output 'logits' has 7 values per row, the contract says 5" in _message(tmp_path, n_out=7)


def test_missing_metadata_key_and_missing_output_are_refused(tmp_path) -> None:
    meta = PAPER.as_metadata()
    del meta["swarmsearch.obs_dim"]
    assert "metadata key 'swarmsearch.obs_dim' is missing" in _message(tmp_path, metadata=meta)
    assert "the model has no output 'logits'" in _message(tmp_path, output_name="action")


def test_a_file_that_is_not_onnx_is_refused(tmp_path) -> None:
    path = tmp_path / "policy.onnx"
    path.write_bytes(b"PK\x03\x04 this is a zip, not a protobuf" * 10)
    with pytest.raises(PolicyContractError, match="not a loadable ONNX model"):
        load_deployable_policy(str(path), SCENARIO)
    with pytest.raises(PolicyContractError, match="no such ONNX model file"):
        load_deployable_policy(str(tmp_path / "absent.onnx"), SCENARIO)


def test_nan_outputs_raise_a_policy_runtime_error(tmp_path) -> None:
    weight = np.full((105, 5), np.nan, np.float32)
    policy = load_deployable_policy(str(linear_model(tmp_path / "nan.onnx", weight=weight)), SCENARIO)
    with pytest.raises(PolicyRuntimeError, match="NaN"):
        policy.act(np.zeros(105, np.float32), policy.initial_state(), agent_index=0)


def test_policy_kind_reads_the_spec() -> None:
    assert [policy_kind(s) for s in ("paper", "a/b.npz", "m.ONNX", "python:a.b:c")] == ["npz", "npz", "onnx", "python"]


# ----------------------------------------------------------------------------- python:module:factory
HARNESS = "python:tests.harness.python_policies"


def test_python_policy_loads_checks_and_carries_its_state() -> None:
    policy = load_deployable_policy(f"{HARNESS}:make_counting", SCENARIO)
    assert policy.contract.state_dim == 1 and policy.contract.recommended_mode == "sampled"
    state = policy.initial_state()
    for _ in range(3):
        action, state = policy.act(np.zeros(105, np.float32), state, agent_index=2)
    assert int(action) == 0 and state.tolist() == [3.0]


@pytest.mark.parametrize(("factory", "message"), [
    ("make_wrong_obs_dim", "expects observations of 104 values, the scenario gives 105"),
    ("factory_that_raises", "the factory raised RuntimeError: no weights here"),
    ("factory_of_wrong_type", "returned int, which has no 'contract'"),
    ("not_callable", "has no callable 'not_callable'"),
    ("absent", "has no callable 'absent'"),
])
def test_bad_python_factories_are_refused_before_arming(factory, message) -> None:
    with pytest.raises(PolicyContractError, match=message):
        load_deployable_policy(f"{HARNESS}:{factory}", SCENARIO)


def test_python_import_errors_and_bad_specs_are_refused() -> None:
    with pytest.raises(PolicyContractError, match=re.escape("cannot import 'no_such_pkg_w3.mod': ModuleNotFoundError")):
        load_deployable_policy("python:no_such_pkg_w3.mod:make", SCENARIO)
    with pytest.raises(PolicyContractError, match=re.escape("expected python:package.module:factory")):
        load_deployable_policy("python:just_a_module", SCENARIO)


@pytest.mark.parametrize(("factory", "message"), [
    ("make_raising_act", "act raised RuntimeError: policy exploded"),
    ("make_bad_action", "expected an integer in \\[0, 5\\)"),
    ("make_nan_state", "NaN"),
])
def test_python_policy_failures_at_run_time_are_policy_runtime_errors(factory, message) -> None:
    policy = load_deployable_policy(f"{HARNESS}:{factory}", SCENARIO)
    with pytest.raises(PolicyRuntimeError, match=message):
        policy.act(np.zeros(105, np.float32), policy.initial_state(), agent_index=0)
