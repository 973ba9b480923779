import numpy as np
import pytest

from policy.rollout import record_episode, run_episodes
from policy.train.episode_stats import BlockAverager
from policy.train.metrics_log import BLOCK_FIELDS, CsvLog, column, read_csv


def test_block_averager_cuts_blocks_and_survives_a_round_trip():
    avg = BlockAverager(block_episodes=3)
    eps = {"return": np.arange(5.0), "targets_found": np.ones(5), "success": np.array([1, 0, 1, 1, 1.0]),
           "collisions": np.zeros(5), "steps": np.full(5, 10.0)}
    rows = avg.add(eps)
    assert len(rows) == 1 and rows[0]["mean_return"] == pytest.approx(1.0)
    assert rows[0]["success_rate"] == pytest.approx(2 / 3) and rows[0]["episodes"] == 3
    other = BlockAverager(3)
    other.load_state_dict(avg.state_dict())
    more = other.add({k: v[:1] for k, v in eps.items()})
    assert more[0]["block"] == 2 and more[0]["mean_return"] == pytest.approx((3 + 4 + 0) / 3)


def test_csv_log_appends_and_truncates_on_resume(tmp_path):
    log = CsvLog(tmp_path / "blocks.csv", BLOCK_FIELDS)
    for i in range(1, 6):
        log.append({"block": i, "episodes": 100 * i, "mean_return": float(i)})
    log.truncate_after(3)
    rows = read_csv(tmp_path / "blocks.csv")
    np.testing.assert_array_equal(column(rows, "block"), [1, 2, 3])
    assert np.isnan(column(rows, "success_rate")).all()
    with pytest.raises(ValueError, match="unknown columns"):
        log.append({"nope": 1})


def _north(obs):
    return np.zeros(obs.shape[:2], np.int64)   # paper5 action 0 = +Y


def test_recorded_trajectory_matches_the_episode(tiny_scenario):
    traj = record_episode(tiny_scenario, _north, seed=0)
    np.testing.assert_allclose(traj.uav_pos[0], np.asarray(tiny_scenario.uav.starts))
    assert traj.uav_pos.shape[0] == traj.episode["steps"] + 1
    assert traj.target_found[-1].all() and traj.episode["success"]
    # flying north at 0.3 a step: y grows by 0.3 each step until the search ends
    np.testing.assert_allclose(np.diff(traj.uav_pos[:, :, 1], axis=0), 0.3, atol=1e-9)
    assert int(traj.collided.sum()) == traj.episode["collisions"]


def test_run_episodes_counts_exactly_and_repeats(tiny_scenario):
    a = run_episodes(tiny_scenario, _north, episodes=7, seed=3, n_envs=3)
    b = run_episodes(tiny_scenario, _north, episodes=7, seed=3, n_envs=3)
    assert len(a["success"]) == 7 and a["success"].all()
    np.testing.assert_array_equal(a["steps"], b["steps"])


def test_plots_write_png_files(tmp_path, tiny_scenario):
    from policy.plots import default_steps, plot_learning_curves, plot_trajectories

    blocks = [{"block": str(i), "episodes": str(100 * i), "mean_return": str(i * 2.0),
               "targets_found": str(i / 5)} for i in range(1, 6)]
    metrics = [{"iteration": str(i), "episodes": str(30 * i), "loss": str(1.0 / i)} for i in range(1, 9)]
    paths = plot_learning_curves(blocks, metrics, tmp_path, "tiny")
    traj = record_episode(tiny_scenario, _north, seed=0)
    paths.append(plot_trajectories(traj, default_steps(traj), tiny_scenario.space.size, tmp_path / "t.png", "t"))
    assert [p.name for p in paths] == ["fig5a_reward.png", "fig5b_targets.png", "fig6_loss.png", "t.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    steps = default_steps(traj)
    assert steps[0] == 0 and steps[-1] == traj.uav_pos.shape[0] - 1 and len(steps) == 5


def test_success_per_uav_step_weights_each_iteration_by_the_episodes_it_finished(tmp_path):
    from policy.plots import episode_mean_by_uav_steps, plot_success_comparison, success_by_uav_steps

    # iterations finish 10, 30 and 0 episodes with success 1.0, 0.0 and (none): 10 / 40 over the last two
    metrics = [{"uav_steps": "100", "episodes": "10", "success_rate": "1.0", "targets_found": "3.0"},
               {"uav_steps": "200", "episodes": "40", "success_rate": "0.0", "targets_found": "1.0"},
               {"uav_steps": "300", "episodes": "40", "success_rate": "nan", "targets_found": "nan"}]
    steps, success = success_by_uav_steps(metrics, window=2, min_episodes=20)
    assert steps.tolist() == [100, 200, 300]
    assert np.isnan(success[0])  # 10 episodes: fewer than 20
    assert success[1] == pytest.approx(10 / 40) and success[2] == pytest.approx(0.0)
    _, found = episode_mean_by_uav_steps(metrics, "targets_found", window=2, min_episodes=20)
    assert found[1] == pytest.approx((10 * 3.0 + 30 * 1.0) / 40)
    path = plot_success_comparison([("a", metrics), ("b", metrics[:2])], tmp_path / "c.png", "compare", window=2)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_compare_names_a_folder_that_is_not_a_run(tmp_path, capsys):
    from sitl_bridge.cli import main

    assert main(["plot", str(tmp_path / "missing"), "--compare", str(tmp_path)]) == 2
    assert f"--compare {tmp_path}: not a training run folder" in capsys.readouterr().err
