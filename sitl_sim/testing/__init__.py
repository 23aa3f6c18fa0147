"""For other teams' tests: sitl_sim.Fleet and the pytest plugin."""
