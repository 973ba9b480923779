"""The swarm's trajectory pictures: drawn from hand-made world truth with real matplotlib, a failed
UAV marked with a cross where it failed and named in the legend."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sitl_bridge.bus.messages import TargetTruth, VehicleTruth, WorldMessage
from sitl_bridge.swarm.plots import _draw_vehicles, _tracks, save_trajectory_plots

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")


def _world(t: float, a: tuple, b: tuple) -> WorldMessage:
    return WorldMessage(stamp_s=t, vehicles=(VehicleTruth(0, a, (0.0, 0.0, 0.0)), VehicleTruth(1, b, (0.0, 0.0, 0.0))),
                        targets=(TargetTruth((50.0, 50.0, -5.0), True),))


MESSAGES = [_world(0.0, (0.0, 0.0, -10.0), (0.0, 30.0, -10.0)), _world(1.0, (10.0, 0.0, -10.0), (5.0, 30.0, -10.0)),
            _world(2.0, (20.0, 0.0, -10.0), (5.0, 31.0, 0.0)), _world(3.0, (30.0, 0.0, -10.0), (5.0, 31.0, 0.0))]
FAILURE = {"uav": 1, "time_s": 12.4, "step": 25, "pos_ned_m": [5.0, 30.0, -10.0]}


def test_a_failed_uav_gets_a_cross_at_its_failure_point_and_a_legend_entry() -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    try:
        _draw_vehicles(ax, _tracks(MESSAGES, 2), plt.get_cmap("tab10"), three_d=False, failures=[FAILURE])
        labels = [line.get_label() for line in ax.get_lines()]
        assert "UAV 0" in labels and "UAV 1 (failed at 12 s)" in labels
        (cross,) = [line for line in ax.get_lines() if line.get_marker() == "x"]
        assert cross.get_label() == "UAV failure"
        assert np.allclose(np.column_stack(cross.get_data()), [[30.0, 5.0]])  # east 30, north 5 (ENU from NED)
        fig2, ax2 = plt.subplots()
        _draw_vehicles(ax2, _tracks(MESSAGES, 2), plt.get_cmap("tab10"), three_d=False)
        assert not [line for line in ax2.get_lines() if line.get_marker() == "x"]  # no failure, no cross
        plt.close(fig2)
    finally:
        plt.close(fig)


def test_the_pictures_are_written_with_failures(tmp_path: Path) -> None:
    paths = save_trajectory_plots(MESSAGES, 2, (100.0, 100.0, 30.0), tmp_path, "hand", failures=[FAILURE])
    assert [p.name for p in paths] == ["trajectories_3d.png", "trajectories_top.png"]
    assert all(p.stat().st_size > 1000 for p in paths)
