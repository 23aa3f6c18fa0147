"""Vehicle routing (pure: numpy and PyVRP): more goals than vehicles, heterogeneous fleets.

A :class:`~gcs.routing.problem.RoutingProblem` (vehicles with speeds, capabilities, payloads,
endurance and a return rule; goals with service times, requirements, payloads and time
windows; the D*+ costs between all points) is solved by :func:`~gcs.routing.solve.solve`
into typed routes with their times, every goal not served reported with its reason.
"""
