"""Test-only harnesses: simulated autopilots, swarms that can be faulted, zenoh PKI, hostile peers."""
