import itertools

from policy.runtime.artifact import load_artifact
from policy.train.loop import Budget, RunSetup, run_training
from policy.train.ppo import PPOConfig, PPOTrainer


def _clock():
    ticks = itertools.count()
    return lambda: float(next(ticks))


def _train(tmp_path, scenario, name, iterations):
    trainer = PPOTrainer(scenario, PPOConfig(n_envs=32, n_steps=32, lr=1e-3), seed=0)
    setup = RunSetup(run_dir=tmp_path / name, scenario=scenario, command=f"test {name}", seed=0,
                     eval_episodes=200, eval_seed=5)
    return run_training(trainer, setup, Budget(max_iterations=iterations), clock=_clock())


def test_short_ppo_run_improves_success_over_the_untrained_policy(tmp_path, tiny_scenario):
    untrained = _train(tmp_path, tiny_scenario, "untrained", 0)
    trained = _train(tmp_path, tiny_scenario, "trained", 15)
    assert untrained["evaluation"]["success_rate"] <= 0.1
    assert trained["evaluation"]["success_rate"] >= 0.9
    assert trained["evaluation"]["collisions_per_episode"] == 0.0
    # the artifact carries the same figures, the scenario and the command
    art = load_artifact(trained["policy"], scenario=tiny_scenario, strict_scenario=True)
    assert art.evaluation["success_rate"] == trained["evaluation"]["success_rate"]
    assert art.header["training"]["command"] == "test trained"
    assert art.header["scenario"]["sha256"] == tiny_scenario.sha256
    assert (tmp_path / "trained" / "blocks.csv").read_text().count("\n") >= 2
