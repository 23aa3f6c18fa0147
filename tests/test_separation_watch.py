"""The live separation watch (gcs.core.separation) on fake telemetry: it warns below the
separation, holds the vehicle that should yield before a predicted conflict becomes a
contact, and releases it once the conflict has passed."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from gcs.core.separation import Body, Hold, Release, SeparationWatch, Warning, closest_approach

BODY_RADIUS_M = 0.15
SEPARATION_M = 1.0
DT_S = 0.1


@dataclass
class Fake:
    """A vehicle flying a straight line at constant speed, unless held."""

    agent: str
    order: int
    p_m: tuple[float, float, float]
    v_mps: tuple[float, float, float]
    goal_m: tuple[float, float, float]
    held: bool = False

    def body(self) -> Body:
        v = (0.0, 0.0, 0.0) if self.held else self.v_mps
        to_go = math.dist(self.p_m, self.goal_m)
        return Body(self.agent, self.order, self.p_m, v, False, True, to_go,
                    resume_v_mps=self.v_mps if self.held else None)  # fmt: skip

    def step(self) -> None:
        if not self.held and math.dist(self.p_m, self.goal_m) > 1e-6:
            self.p_m = tuple(p + v * DT_S for p, v in zip(self.p_m, self.v_mps, strict=True))  # type: ignore[assignment]


def fly(vehicles: list[Fake], watch: SeparationWatch, steps: int) -> tuple[float, list[object]]:
    """Fly the fakes, obeying the watch's holds and releases; (min centre distance, log)."""
    log: list[object] = []
    best = math.inf
    by_id = {v.agent: v for v in vehicles}
    for n in range(steps):
        for d in watch.step([v.body() for v in vehicles], n * DT_S):
            log.append((n * DT_S, d))
            if isinstance(d, Hold):
                by_id[d.agent].held = True
            elif isinstance(d, Release):
                by_id[d.agent].held = False
        for v in vehicles:
            v.step()
        for i, a in enumerate(vehicles):
            for b in vehicles[i + 1 :]:
                best = min(best, math.dist(a.p_m, b.p_m))
    return best, log


def crossing() -> list[Fake]:
    """Two vehicles at 1 m/s whose straight paths cross at the origin at the same time; B
    has farther to go after the crossing."""
    a = Fake("A1", 0, (-5.0, 0.0, 1.0), (1.0, 0.0, 0.0), (3.0, 0.0, 1.0))
    b = Fake("A2", 1, (0.0, -5.0, 1.0), (0.0, 1.0, 0.0), (0.0, 6.0, 1.0))
    return [a, b]


def test_closest_approach_of_two_crossing_points() -> None:
    d, t = closest_approach((-2.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, -2.0, 0.0),
                            (0.0, 1.0, 0.0), 5.0)  # fmt: skip
    assert d == pytest.approx(0.0, abs=1e-9) and t == pytest.approx(2.0)
    d, t = closest_approach((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (5.0, 0.0, 0.0), (1.0, 0.0, 0.0), 5.0)
    assert d == pytest.approx(5.0) and t == 0.0  # same velocity: never closer


def test_the_watch_holds_the_yielding_vehicle_before_contact_and_releases_it() -> None:
    vehicles = crossing()
    watch = SeparationWatch(SEPARATION_M)
    best, log = fly(vehicles, watch, 200)
    holds = [(t, d) for t, d in log if isinstance(d, Hold)]
    releases = [(t, d) for t, d in log if isinstance(d, Release)]
    # A2 is farther from its goal: it yields, once, before the two come within separation
    assert [d.agent for _t, d in holds] == ["A2"] and holds[0][1].yields_to == "A1"
    assert holds[0][1].predicted_min_m < SEPARATION_M
    assert [d.agent for _t, d in releases] == ["A2"] and releases[0][0] > holds[0][0]
    # no contact, and the separation itself kept (the hold comes a look-ahead early)
    assert best > 2 * BODY_RADIUS_M and best >= SEPARATION_M - 0.05, best
    # both reached their goals after the release
    assert all(math.dist(v.p_m, v.goal_m) < 1e-6 for v in vehicles)
    assert watch.holds == 1 and watch.releases == 1 and not watch.held


def test_without_the_watch_the_same_crossing_is_a_contact() -> None:
    """The crossing above, watch disabled: the distances are recorded, nothing is held, and
    the bodies touch (this is what the watch prevents)."""
    watch = SeparationWatch(SEPARATION_M, enabled=False)
    best, log = fly(crossing(), watch, 200)
    assert not log and watch.holds == 0
    assert best < 2 * BODY_RADIUS_M
    assert min(m.distance_m for m in watch.pair_min.values()) < 2 * BODY_RADIUS_M


def test_a_warning_below_the_separation_once_per_approach() -> None:
    watch = SeparationWatch(SEPARATION_M)
    still = (0.0, 0.0, 0.0)

    def at(x_m: float) -> list[Body]:
        return [Body("A1", 0, (0.0, 0.0, 1.0), still, False, True),
                Body("A2", 1, (x_m, 0.0, 1.0), still, False, True)]  # fmt: skip

    out = watch.step(at(0.8), 0.0) + watch.step(at(0.7), 0.1) + watch.step(at(0.9), 0.2)
    warnings = [d for d in out if isinstance(d, Warning)]
    assert len(warnings) == 1 and warnings[0].agents == ("A1", "A2")
    assert warnings[0].distance_m == pytest.approx(0.8)
    assert not [d for d in out if isinstance(d, Hold)]  # standing still: nothing to predict
    watch.step(at(1.5), 0.3)  # apart again: the next approach is warned again
    assert [d for d in watch.step(at(0.6), 0.4) if isinstance(d, Warning)]
    assert watch.warnings == 2
    assert watch.pair_min[("A1", "A2")].distance_m == pytest.approx(0.6)


def test_vehicles_on_the_ground_are_no_conflict() -> None:
    watch = SeparationWatch(SEPARATION_M)
    on_pads = [Body("A1", 0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True, True),
               Body("A2", 1, (0.5, 0.0, 0.0), (-1.0, 0.0, 0.0), True, True)]  # fmt: skip
    assert watch.step(on_pads, 0.0) == [] and not watch.pair_min


def test_only_the_vehicle_whose_hold_clears_the_conflict_is_held() -> None:
    """A2 hovers (not flying a mission) in A1's way: A1 is held even though A2 is farther
    from its goal; and when only the hovering one could yield, holding it would not help:
    the moving one is held."""
    watch = SeparationWatch(SEPARATION_M)
    a1 = Body("A1", 0, (-2.0, 0.0, 1.0), (1.0, 0.0, 0.0), False, True, to_go_m=3.0)
    a2 = Body("A2", 1, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), False, True, to_go_m=9.0)
    (hold,) = [d for d in watch.step([a1, a2], 0.0) if isinstance(d, Hold)]
    assert hold.agent == "A1" and hold.yields_to == "A2"


def test_yield_rules_schedule_lag_then_distance_then_order() -> None:
    def pair(lag_a: float | None, lag_b: float | None, go_a: float, go_b: float) -> str:
        watch = SeparationWatch(SEPARATION_M)
        a = Body("A1", 0, (-2.0, 0.0, 1.0), (1.0, 0.0, 0.0), False, True, go_a, lag_a)
        b = Body("A2", 1, (0.0, -2.0, 1.0), (0.0, 1.0, 0.0), False, True, go_b, lag_b)
        (hold,) = [d for d in watch.step([a, b], 0.0) if isinstance(d, Hold)]
        return hold.agent

    assert pair(3.0, 1.0, 5.0, 9.0) == "A1"  # further behind its schedule
    assert pair(None, 1.0, 5.0, 9.0) == "A2"  # no schedule for both: farther from its goal
    assert pair(None, None, 9.0, 5.0) == "A1"
    assert pair(None, None, 5.0, 5.0) == "A2"  # a tie: the later agent of the mission


def test_a_vehicle_blocked_by_one_standing_in_its_way_is_given_up() -> None:
    """A2 hovers where A1's path goes: A1 is held (no contact), never released, and after
    the stalemate time given up (the core then holds it for good)."""
    from gcs.core.separation import Stalemate

    watch = SeparationWatch(SEPARATION_M, stalemate_s=5.0)
    hover = Body("A2", 1, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), False, False)
    moving = Body("A1", 0, (-1.5, 0.0, 1.0), (1.0, 0.0, 0.0), False, True, 4.0)
    (hold,) = [d for d in watch.step([moving, hover], 0.0) if isinstance(d, Hold)]
    assert hold.agent == "A1"
    held = Body("A1", 0, (-1.2, 0.0, 1.0), (0.0, 0.0, 0.0), False, True, 3.7,
                resume_v_mps=(1.0, 0.0, 0.0))  # fmt: skip
    for n in range(1, 50):
        out = watch.step([held, hover], n * 0.1)
        assert not [d for d in out if isinstance(d, Release)]
    out = watch.step([held, hover], 5.5)
    assert [(d.agent, d.blocked_by) for d in out if isinstance(d, Stalemate)] == [("A1", "A2")]
    assert not watch.held and watch.stalemates == 1


def test_schedule_lag_is_the_predicted_minus_the_scheduled_arrival() -> None:
    from gcs.core.separation import schedule_lag_s

    # 10 s flown, 4 m to go at 1 m/s: arrives at 14 s; scheduled at 12 s: 2 s behind
    assert schedule_lag_s(10.0, 4.0, 1.0, 12.0) == pytest.approx(2.0)
    assert schedule_lag_s(10.0, 1.0, 1.0, 12.0) == pytest.approx(-1.0)  # ahead


def test_a_vehicle_landing_at_its_goal_stops_above_one_hovering_under_it() -> None:
    """One that finishes its mission (landing at its goal, no longer "can yield") is still
    held before it would touch a vehicle hovering in its descent (a returned lost vehicle,
    held there): a contact is never let through for the sake of reaching a goal."""
    watch = SeparationWatch(SEPARATION_M)
    hover = Body("A1", 0, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0), False, False)
    p_m = (0.05, 0.0, 1.5)
    held = False
    for n in range(40):
        lander = Body("A2", 1, p_m, (0.0, 0.0, 0.0 if held else -0.7), False, False,
                      0.0, finishing=True)  # fmt: skip
        for d in watch.step([hover, lander], n * DT_S):
            held = held or (isinstance(d, Hold) and d.agent == "A2")
        if not held:
            p_m = (p_m[0], p_m[1], p_m[2] - 0.7 * DT_S)
    assert held
    assert math.dist(p_m, hover.p_m) > 2 * BODY_RADIUS_M
