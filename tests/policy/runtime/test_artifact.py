import zipfile

import numpy as np
import pytest
import torch

from policy.runtime.artifact import (
    ArtifactError,
    load_artifact,
    read_artifact,
    resolve_policy_path,
    save_artifact,
)
from policy.train.network import NetworkSpec, PolicyNet, export_arrays
from sim.actions import action_set_for

SPEC = NetworkSpec(obs_dim=8, n_agents=4, n_actions=5, hidden=(16, 16))


def _save(path, **over):
    torch.manual_seed(0)
    kwargs = dict(spec=SPEC, weights=export_arrays(PolicyNet(SPEC)), obs_mean=np.zeros(8), obs_std=np.ones(8),
                  obs_clip=5.0, layout_version=1, obs_names=[f"f{i}" for i in range(8)],
                  action_set=action_set_for("paper5"), scenario_name="paper", scenario_sha256="ab" * 32,
                  training={"algo": "ppo", "command": "swarmsearch train ...", "seed": 7},
                  evaluation={"success_rate": 0.5})
    kwargs.update(over)
    return save_artifact(path, **kwargs)


def test_round_trip_keeps_everything(tmp_path):
    path = _save(tmp_path / "a.npz")
    art = load_artifact(path, layout_version=1, obs_dim=8, action_set=action_set_for("paper5"), n_agents=4)
    assert art.spec == SPEC
    assert art.header["training"]["seed"] == 7 and art.evaluation["success_rate"] == 0.5
    assert art.scenario_name == "paper" and art.action_set_name == "paper5"
    np.testing.assert_array_equal(art.action_directions, action_set_for("paper5").directions)
    assert not list(tmp_path.glob(".*tmp"))           # the atomic write left no temporary file


def test_refuses_wrong_layout_version(tmp_path):
    path = _save(tmp_path / "a.npz", layout_version=0)
    with pytest.raises(ArtifactError, match=r"layout version 0.*builds version 1"):
        load_artifact(path, layout_version=1)


def test_refuses_wrong_action_set_and_sizes(tmp_path):
    path = _save(tmp_path / "a.npz")
    with pytest.raises(ArtifactError, match=r"action set 'paper5'.*'axis6\+hover'"):
        load_artifact(path, layout_version=1, action_set=action_set_for("axis6+hover"))
    with pytest.raises(ArtifactError, match="8 observation values, got 77"):
        load_artifact(path, layout_version=1, obs_dim=77)
    with pytest.raises(ArtifactError, match="4 UAVs, got 8"):
        load_artifact(path, layout_version=1, n_agents=8)
    moved = dict(name="paper5", n=5, directions=(-action_set_for("paper5").directions).tolist())
    with pytest.raises(ArtifactError, match="other directions"):
        load_artifact(path, layout_version=1, action_set=moved)


def test_scenario_mismatch_warns_or_refuses_when_strict(tmp_path, caplog):
    from sim.scenario import load_scenario

    path = _save(tmp_path / "a.npz")
    scenario = load_scenario("paper")   # same name, another sha256 than "abab..."
    load_artifact(path, layout_version=1, scenario=scenario)
    assert "differs from the one it was trained on" in caplog.text
    with pytest.raises(ArtifactError, match="differs"):
        load_artifact(path, layout_version=1, scenario=scenario, strict_scenario=True)


def test_refuses_corrupt_files(tmp_path):
    good = _save(tmp_path / "a.npz").read_bytes()
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0xFF
    (tmp_path / "flip.npz").write_bytes(bytes(flipped))
    (tmp_path / "cut.npz").write_bytes(good[: len(good) // 3])
    (tmp_path / "text.npz").write_bytes(b"not a policy at all")
    for name in ("flip.npz", "cut.npz", "text.npz"):
        with pytest.raises(ArtifactError, match="corrupt"):
            read_artifact(tmp_path / name)
    with pytest.raises(ArtifactError, match="no such policy file"):
        read_artifact(tmp_path / "missing.npz")


def test_refuses_weights_changed_behind_the_header(tmp_path):
    path = _save(tmp_path / "a.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["weights.layer0.weight"] = arrays["weights.layer0.weight"] + 1e-3
    np.savez(tmp_path / "tampered.npz", **arrays)
    with pytest.raises(ArtifactError, match="weights sha256 mismatch"):
        read_artifact(tmp_path / "tampered.npz")
    header = bytearray(arrays["__header__"].tobytes().replace(b'"seed": 7', b'"seed": 8'))
    arrays["weights.layer0.weight"] -= 1e-3
    arrays["__header__"] = np.frombuffer(bytes(header), np.uint8)
    np.savez(tmp_path / "header.npz", **arrays)
    with pytest.raises(ArtifactError, match="header sha256 mismatch"):
        read_artifact(tmp_path / "header.npz")


def test_refuses_a_plain_npz_and_names_unknown_policies(tmp_path):
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(ArtifactError, match="not a swarmsearch policy"):
        read_artifact(tmp_path / "plain.npz")
    assert zipfile.is_zipfile(tmp_path / "plain.npz")
    with pytest.raises(ArtifactError, match="unknown policy 'nope'"):
        resolve_policy_path("nope")
