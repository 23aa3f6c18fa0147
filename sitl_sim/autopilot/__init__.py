"""PX4's flight logic, split as PX4 splits it (pure).

Commander (arming, modes, failsafes), navigator (the mission), flight tasks, land detector.
"""
