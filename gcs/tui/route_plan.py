"""Routes missions in the console (``[planner] assignment = "routes"``): the view model the
map and the routes panel draw from planned routes
(:func:`gcs.core.route_missions.plan_flown_routes`, as ``gcs fly`` plans them)."""

from __future__ import annotations

from gcs.core.route_missions import PlannedRoutes
from gcs.mission.spec import Mission
from gcs.tui.view_models import RoutesModel, RouteView, Vec3


def routes_model(planned: PlannedRoutes, mission: Mission) -> RoutesModel:
    """The view model of planned routes (times as the flight predicts them: delays and
    holds as flown)."""
    plan, dec = planned.plan, planned.schedule
    starts = {a.id: a.start_m for a in mission.agents}
    views = []
    for route in plan.solution.routes:
        aid = plan.agents[route.vehicle]
        rl = dec.routes.get(aid)
        if rl is None or not route.stops:
            continue
        delay = dec.added_delay_s.get(aid, 0.0)
        points: tuple[Vec3, ...] = (starts[aid], *rl.legs.waypoints_m)
        views.append(
            RouteView(
                agent=aid,
                goals=tuple(plan.goals[g] for g in route.goals),
                served_s=tuple(
                    dec.served_s.get(plan.goals[s.goal], s.served_s + delay) for s in route.stops
                ),
                end_s=dec.ends_s.get(aid, route.end_s + delay),
                delay_s=delay,
                points_m=points,
            )
        )
    return RoutesModel(
        routes=tuple(views),
        objective=plan.solution.objective,
        unserved=tuple((plan.goals[u.goal], u.reason) for u in plan.solution.unserved),
        predicted_end_s=dec.predicted_end_s,
        predicted_min_separation_m=dec.predicted_min_separation_m,
        separation_m=mission.flight.separation_m,
        conflicts_left=len(dec.unresolved),
    )


def routes_line(model: RoutesModel) -> str:
    """The routes in one log line: goals per vehicle, the end and the predicted separation."""
    parts = [f"{r.agent} {len(r.goals)} goals" for r in model.routes]
    waits = [f"{r.agent} +{r.delay_s:.1f} s" for r in model.routes if r.delay_s > 0]
    line = (
        f"{', '.join(parts) or 'no route'}; ends at {model.predicted_end_s:.0f} s; predicted "
        f"minimum separation {model.predicted_min_separation_m:.2f} m "
        f"(separation_m {model.separation_m:g} m)"
    )
    if waits:
        line += "; pad waits " + ", ".join(waits)
    if model.conflicts_left:
        line += f"; {model.conflicts_left} conflict(s) NOT resolved"
    return line
