"""The mode a trained artifact recommends (``policy.train.loop.recommended_mode``): sampled only
where its evaluation beats the greedy one by more than the noise of the episodes counted."""

from __future__ import annotations

from policy.train.loop import recommended_mode


def _figures(success: float, collisions: float = 0.0, episodes: int = 200, steps: float = 100.0) -> dict:
    return {"episodes": episodes, "success_rate": success, "collisions_per_episode": collisions,
            "mean_steps_to_find_all": steps}


def test_a_lead_within_the_noise_of_200_episodes_keeps_greedy() -> None:
    # 3 episodes in 200 apart (the kind of lead that once recommended sampled for a GRU policy)
    assert recommended_mode(_figures(0.875), _figures(0.89)) == "greedy"
    assert recommended_mode(_figures(0.875), _figures(0.89, steps=50.0)) == "greedy"  # steps do not decide


def test_a_clear_lead_decides_either_way() -> None:
    assert recommended_mode(_figures(0.78, episodes=1000), _figures(0.902, episodes=1000)) == "sampled"
    assert recommended_mode(_figures(0.95), _figures(0.80)) == "greedy"
    assert recommended_mode(_figures(0.0), _figures(0.1)) == "sampled"  # 20 of 200 against none


def test_collisions_decide_between_equal_successes_only_beyond_their_noise() -> None:
    # paper-random's figures: greedy 99.7 % with 8 collisions in 1000 episodes, sampled 99.9 % with none
    assert recommended_mode(_figures(0.997, 0.008, 1000), _figures(0.999, 0.0, 1000)) == "sampled"
    assert recommended_mode(_figures(0.997, 0.002, 1000), _figures(0.999, 0.0, 1000)) == "greedy"  # 2 against 0
    assert recommended_mode(_figures(1.0, 0.0, 1000), _figures(1.0, 0.05, 1000)) == "greedy"
