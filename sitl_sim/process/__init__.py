"""The simulator's processes: CLI, supervisor and workers, clocks, ports, ground truth."""
