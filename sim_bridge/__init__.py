"""sim_bridge: simulated antennas that stand in for the hardware (PyBullet worlds)."""
