"""Strategic deconfliction: predicted trajectories in time, conflicts between them, and
schedules (start delays, re-planned paths) that keep every pair of vehicles apart."""
