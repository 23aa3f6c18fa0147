"""The simulator's battery, in-process: a hover drains a full pack in endurance_s, harder
flying (thrust above g) faster, idling motors little, a disarmed vehicle nothing; the
failsafe's levels are said once each and act by COM_LOW_BAT_ACT."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from gcs.mission.spec import FlightSpec
from sitl_sim.autopilot.battery_failsafe import BatteryFailsafe, BatteryLevel
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.autopilot.params import ParamStore, default_definitions
from sitl_sim.dynamics.battery import IDLE_POWER, Battery, power_frac
from sitl_sim.dynamics.plant import GRAVITY_MPS2


def test_hover_drains_in_the_endurance_and_harder_flying_faster() -> None:
    hover = Battery()
    for _ in range(300):
        hover.drain(0.1, 60.0, power_frac(GRAVITY_MPS2, flying=True, armed=True))
    assert hover.charge_frac == pytest.approx(0.5)
    climb = Battery()
    for _ in range(300):
        climb.drain(0.1, 60.0, power_frac(1.3 * GRAVITY_MPS2, flying=True, armed=True))
    assert 1.0 - climb.charge_frac == pytest.approx(0.5 * 1.3**1.5)
    assert climb.current_a > hover.current_a and climb.voltage_v < hover.voltage_v
    assert power_frac(GRAVITY_MPS2, flying=False, armed=True) == IDLE_POWER
    assert power_frac(GRAVITY_MPS2, flying=False, armed=False) == 0.0
    forever = Battery()
    forever.drain(1e6, float("inf"), 1.0)
    assert forever.charge_frac == 1.0


@dataclass
class FakeAutopilot:
    armed: bool = True
    in_air: bool = True
    crashed: bool = False
    mode: FlightMode = FlightMode.MISSION
    texts: list[str] = field(default_factory=list)

    def text(self, severity: int, text: str) -> None:
        self.texts.append(text)

    def rtl(self, t: float) -> int:
        self.mode = FlightMode.RTL
        return 0

    def land(self, t: float) -> int:
        self.mode = FlightMode.LAND
        return 0


@pytest.mark.parametrize(
    ("act", "modes"),
    [
        (0, [FlightMode.MISSION] * 2),
        (2, [FlightMode.LAND] * 2),
        (3, [FlightMode.RTL, FlightMode.LAND]),
    ],
)
def test_levels_are_said_once_and_acted_on(act: int, modes: list[FlightMode]) -> None:
    params = ParamStore(default_definitions(1, FlightSpec(), 60.0))
    params.values[params.index_of["COM_LOW_BAT_ACT"]] = act
    ap = FakeAutopilot()
    fs = BatteryFailsafe(ap, params)  # type: ignore[arg-type]
    seen = []
    for charge in (0.5, 0.15, 0.14, 0.07, 0.06, 0.05, 0.01):
        fs.check(0.0, charge)
        if fs.level >= BatteryLevel.CRITICAL:
            seen.append(ap.mode)
    assert fs.level is BatteryLevel.EMERGENCY and len(ap.texts) == 3
    assert ap.texts[0] == "Low battery level (15%): return advised"
    assert [seen[0], seen[-1]] == modes
    assert all("failsafe" not in t for t in ap.texts) == (act == 0)
