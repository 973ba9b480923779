"""Per-run CSV files people can open: ``metrics.csv`` (one row per training iteration) and
``blocks.csv`` (one row per block of 100 episodes, the paper's Figure 5 averages).

Rows are appended and flushed as training goes. On ``--resume`` the files are cut back to the
rows the checkpoint had seen (``key <= last``) so nothing is counted twice.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from policy.atomic import atomic_write

METRICS_FIELDS = (
    "iteration", "episodes", "uav_steps", "wall_s", "uav_steps_per_s", "mean_return",
    "targets_found", "success_rate", "collisions_per_episode", "loss", "policy_loss",
    "value_loss", "entropy", "epsilon", "approx_kl", "stop_variance",
)
BLOCK_FIELDS = ("block", "episodes", "mean_return", "targets_found", "success_rate",
                "collisions_per_episode", "mean_steps")


class CsvLog:
    """Append-only CSV with a fixed header; ``truncate_after(n)`` keeps rows whose first
    column is <= n (used on resume)."""

    def __init__(self, path: str | Path, fields: Sequence[str]) -> None:
        self.path = Path(path)
        self.fields = tuple(fields)
        if not self.path.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(",".join(self.fields) + "\n", encoding="utf-8")

    def append(self, row: dict) -> None:
        unknown = set(row) - set(self.fields)
        if unknown:
            raise ValueError(f"{self.path.name}: unknown columns {sorted(unknown)}")
        with self.path.open("a", encoding="utf-8", newline="") as handle:
            csv.writer(handle).writerow([_fmt(row.get(f)) for f in self.fields])

    def truncate_after(self, last_key: float) -> None:
        rows = read_csv(self.path)
        kept = [r for r in rows if float(r[self.fields[0]]) <= last_key]

        def write(handle) -> None:
            text = ",".join(self.fields) + "\n" + "".join(
                ",".join(str(r.get(f, "")) for f in self.fields) + "\n" for r in kept)
            handle.write(text.encode())

        atomic_write(self.path, write)


def _fmt(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def read_csv(path: str | Path) -> list[dict[str, str]]:
    """Rows of a CSV file as dicts of strings."""
    with Path(path).open(encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def column(rows: list[dict[str, str]], name: str) -> np.ndarray:
    """One column as float64 (empty cells -> NaN)."""
    return np.array([float(r[name]) if r.get(name) not in (None, "") else np.nan for r in rows])
