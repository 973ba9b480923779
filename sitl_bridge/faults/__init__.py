"""Fault injection for swarm tests: a seeded lossy, jittery UDP relay for MAVLink links."""
