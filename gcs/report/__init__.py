"""What a run leaves for people: the flight report, its plot, tracks, plan text."""
