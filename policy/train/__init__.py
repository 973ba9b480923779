"""Torch trainers: PPO (:mod:`.ppo`) and the paper's Algorithm 1 (:mod:`.paper_algorithm`), the
loop that drives them (:mod:`.loop`), and their pieces (returns, losses, schedules, checkpoints).

Call them through :func:`policy.train.api.train` with a :class:`policy.train.config.TrainConfig`
(torch-free, every option of ``swarmsearch train``). Importing this package imports no torch."""
