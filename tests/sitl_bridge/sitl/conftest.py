"""Fixtures shared by the simulated autopilot's tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.harness.sitl_harness import MavClient


@pytest.fixture
def client() -> Iterator[MavClient]:
    """A pymavlink ground station on a free loopback port (``client.port``), closed afterwards."""
    c = MavClient()
    try:
        yield c
    finally:
        c.close()
