"""The fleet table: one row per vehicle; a row turns red when its link goes quiet.

Focused (f), the arrows select a vehicle: the one-vehicle commands (H, T, L, X) act on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

from rich.text import Text
from textual.binding import Binding, BindingType
from textual.widgets import DataTable
from textual.widgets.data_table import ColumnKey

from gcs.tui.palette import QUIET_STYLE, agent_colour
from gcs.tui.view_models import VehicleView

COLUMNS: tuple[tuple[str, str], ...] = (
    ("sysid", "id"),
    ("agent", "agent"),
    ("mode", "mode"),
    ("armed", "arm"),
    ("battery", "batt"),
    ("position", "x, y, z (m)"),
    ("goal", "goal"),
    ("dist", "to go"),
    ("link", "link"),
)


def _fmt_opt(value: float | None, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def _link_age(age_s: float) -> str:
    """Whole seconds (fewer cell updates at 5 Hz); "-" before the first heartbeat."""
    if age_s == float("inf"):
        return "-"
    return "<1s" if age_s < 1.0 else f"{age_s:.0f}s"


def vehicle_cells(v: VehicleView) -> list[str]:
    """Plain cell texts of one vehicle, in column order."""
    pos = "-" if v.p_world_m is None else "{:+5.1f},{:+5.1f},{:+4.1f}".format(*v.p_world_m)
    mode = "CRASHED" if v.crashed else v.mode.removeprefix("AUTO.")
    to_go = _fmt_opt(v.dist_to_go_m, ".1f")
    if v.goal_reached:
        to_go = "✓" + _fmt_opt(v.dist_to_go_m, ".2f")
    return [
        str(v.sysid),
        v.agent or "-",
        mode,
        "yes" if v.armed else "no",
        _fmt_opt(v.battery_pct, ".0f") + ("%" if v.battery_pct is not None else ""),
        pos,
        (v.goal or "-") + (f" {len(v.served)}/{v.route_len}" if v.route_len else ""),
        to_go,
        _link_age(v.link_age_s),
    ]


class FleetTable(DataTable[Text]):
    """DataTable of vehicles keyed by system id; cells are updated in place.

    The row cursor shows once the table was focused: no vehicle is selected before that."""

    BINDINGS: ClassVar[list[BindingType]] = [  # shown in the footer while focused
        Binding("H", "app.vehicle('hold')", "Hold one"),
        Binding("T", "app.vehicle('rtl')", "RTL one"),
        Binding("L", "app.vehicle('land')", "Land one"),
        Binding("X", "app.abort_vehicle", "Abort one"),
    ]

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id, cursor_type="row", show_cursor=False, zebra_stripes=False)
        self.agents: tuple[str, ...] = ()
        self.quiet_sysids: set[int] = set()

    def on_mount(self) -> None:
        for key, label in COLUMNS:
            self.add_column(label, key=key)

    def on_focus(self) -> None:
        self.show_cursor = True

    def selected_sysid(self) -> int | None:
        """System id of the selected row (None before the operator selected one)."""
        if not self.show_cursor or not self.is_valid_row_index(self.cursor_row):
            return None
        key = self.coordinate_to_cell_key(self.cursor_coordinate).row_key.value
        return int(key) if key is not None else None

    def set_agents(self, agents: Sequence[str]) -> None:
        """The mission's agent ids (to colour each row's agent column); clears the rows."""
        self.agents = tuple(agents)
        self.clear()
        self.quiet_sysids = set()

    def update_vehicles(self, vehicles: Sequence[VehicleView]) -> None:
        """Add new vehicles and update the cells of known ones."""
        for v in sorted(vehicles, key=lambda v: v.sysid):
            cells = self._styled(v)
            key = str(v.sysid)
            if key not in self.rows:
                self.add_row(*cells, key=key)
                continue
            row = self.get_row(key)
            for (col, _), new, old in zip(COLUMNS, cells, row, strict=True):
                if new != old:
                    wider = new.cell_len > self.columns[ColumnKey(col)].content_width
                    self.update_cell(key, col, new, update_width=wider)
        self.quiet_sysids = {v.sysid for v in vehicles if v.quiet}

    def _styled(self, v: VehicleView) -> list[Text]:
        texts = [Text(c) for c in vehicle_cells(v)]
        if v.quiet or v.crashed:
            for t in texts:
                t.stylize(QUIET_STYLE)
        else:
            texts[1].stylize(f"bold {agent_colour(self.agents, v.agent)}")
            if v.armed:
                texts[3].stylize("bold yellow")
        return texts
