"""Torch trainers: PPO (:mod:`.ppo`) and the paper's Algorithm 1 (:mod:`.paper_algorithm`), the
loop that drives them (:mod:`.loop`), and their pieces (returns, losses, schedules, checkpoints)."""
