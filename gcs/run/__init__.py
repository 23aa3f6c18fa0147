"""One run's edges: its folder and files, signals, and the embedded simulator process."""
