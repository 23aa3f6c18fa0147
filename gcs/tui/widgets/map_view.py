"""The map panel: top-down occupancy at an altitude slice, paths, goals and live vehicles."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from rich.segment import Segment
from rich.style import Style
from textual.binding import Binding, BindingType
from textual.geometry import Region
from textual.strip import Strip
from textual.widget import Widget

from gcs.planning.plan_types import PlanResult
from gcs.tui.palette import QUIET_STYLE, agent_colour, blend, vehicle_label
from gcs.tui.view_models import MapModel, RoutesModel, Vec3, VehicleView
from gcs.tui.widgets.map_render import (
    CLASS_COLOURS,
    FREE,
    GOAL_COLOUR,
    GOAL_GLYPH,
    PREDICTED_GLYPH,
    SERVED_GLYPH,
    START_GLYPH,
    Marker,
    Viewport,
    base_colours,
    fit_viewport,
    marker_cells,
    row_segments,
)

ZOOM_STEP = 1.5
PAN_FRACTION = 0.25
TRAIL_PERIOD_S = 1.0
"""The flown tracks are redrawn at most this often (they repaint the whole map)."""
TRAIL_MAX_POINTS = 2000
"""Per vehicle; older points are dropped (a point every half voxel: hundreds of metres)."""
TRAIL_WEIGHT = 0.45
"""How much of the agent's colour a flown track keeps (the rest is the free-space colour)."""


class MapView(Widget, can_focus=True):
    """Top-down map; keys change the slice ([ ]), zoom (+ -), pan (arrows) and fit (0)."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("right_square_bracket", "slice(1)", "Up", key_display="]"),
        Binding("left_square_bracket", "slice(-1)", "Down", key_display="["),
        Binding("plus,equals_sign", "zoom(1)", "Zoom+", show=False),
        Binding("minus", "zoom(-1)", "Zoom-", show=False),
        Binding("0", "fit", "Fit", show=False),
        Binding("left", "pan(-1, 0)", show=False),
        Binding("right", "pan(1, 0)", show=False),
        Binding("up", "pan(0, 1)", show=False),
        Binding("down", "pan(0, -1)", show=False),
    ]

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.model: MapModel | None = None
        self.slice_k = 0
        self.view: Viewport | None = None
        """None: fit the whole grid to the panel."""
        self._paths: list[tuple[str, Sequence[Vec3]]] = []
        self._agents: tuple[str, ...] = ()
        self._owner: dict[str, str] = {}
        """Goal id -> the agent planned to serve it."""
        self._vehicles: tuple[VehicleView, ...] = ()
        self._cache_key: object = None
        self._paths_version = 0
        self._colours: NDArray[np.object_] | None = None
        self._base_rows: list[Strip] = []
        self._marker_rows: dict[int, Strip] = {}
        self._trails: dict[str, list[Vec3]] = {}
        self._trail_drawn_s = 0.0

    @property
    def agents(self) -> tuple[str, ...]:
        """The mission's agent ids, in order (they pick the colours)."""
        return self._agents

    # -- inputs -------------------------------------------------------------------------
    def set_model(self, model: MapModel, agents: Sequence[str], k: int | None = None) -> None:
        """Show a new map (a mission was loaded); the slice defaults to the agents' height."""
        self.model, self._agents = model, tuple(agents)
        starts = list(model.starts_m.values())
        if k is None:
            z = sum(p[2] for p in starts) / len(starts) if starts else model.origin_m[2]
            k = model.slice_of(z)
        self.slice_k, self.view = k, None
        self._paths, self._owner, self._vehicles = [], {}, ()
        self._trails = {}
        self._changed()

    def set_plan(self, plan: PlanResult | None) -> None:
        """Draw every assigned agent's planned path in its colour."""
        self._paths, self._owner = [], {}
        if plan is not None:
            for aid, path in plan.paths.items():
                colour = agent_colour(self._agents, aid)
                self._paths.append((colour, self._path_points(path.voxels)))
                self._owner[path.goal] = aid
        self._paths_version += 1
        self.refresh()

    def set_routes(self, routes: RoutesModel) -> None:
        """Draw every vehicle's route (a routes mission) in its colour; its goals take the
        colour, and turn into a tick once served."""
        self._paths = [(agent_colour(self._agents, r.agent), r.points_m) for r in routes.routes]
        self._owner = routes.owner_of()
        self._paths_version += 1
        self.refresh()

    def set_vehicles(self, vehicles: Sequence[VehicleView]) -> None:
        """Move the live markers (cheap: only rows with markers are redrawn) and extend the
        flown tracks (drawn dimmed over the planned paths, at most once a second)."""
        self._vehicles = tuple(vehicles)
        grew = self._extend_trails(vehicles)
        now = time.monotonic()
        if grew and now - self._trail_drawn_s >= TRAIL_PERIOD_S:
            self._trail_drawn_s = now
            self._paths_version += 1
            self.refresh()
        else:
            self._refresh_markers()

    def _extend_trails(self, vehicles: Sequence[VehicleView]) -> bool:
        if self.model is None:
            return False
        step_m = self.model.resolution_m / 2
        grew = False
        for v in vehicles:
            if v.agent is None or v.p_world_m is None:
                continue
            trail = self._trails.setdefault(v.agent, [])
            if not trail or math.dist(trail[-1], v.p_world_m) >= step_m:
                trail.append(v.p_world_m)
                del trail[:-TRAIL_MAX_POINTS]
                grew = True
        return grew

    def _overlays(self) -> list[tuple[str, Sequence[Vec3]]]:
        """Planned paths, then the flown tracks over them."""
        background = CLASS_COLOURS[FREE]
        trails = [
            (blend(agent_colour(self._agents, aid), background, TRAIL_WEIGHT), points)
            for aid, points in self._trails.items()
            if len(points) > 1
        ]
        return [*self._paths, *trails]

    # -- actions ------------------------------------------------------------------------
    def action_slice(self, delta: int) -> None:
        """Move the altitude slice up or down one voxel layer."""
        if self.model is not None:
            self.slice_k = max(0, min(self.model.shape[2] - 1, self.slice_k + delta))
            self._changed()

    def action_zoom(self, direction: int) -> None:
        """Zoom in (1) or out (-1) about the view centre."""
        view = self._current_view()
        if view is not None:
            scale = view.vox_per_px / ZOOM_STEP if direction > 0 else view.vox_per_px * ZOOM_STEP
            self.view = Viewport(view.center_vox, min(max(scale, 0.05), 64.0))
            self._changed()

    def action_pan(self, dx: int, dy: int) -> None:
        """Pan a quarter of the panel east/west (dx) or north/south (dy)."""
        view = self._current_view()
        if view is not None:
            w, h = self._size_cells()
            cx = view.center_vox[0] + dx * PAN_FRACTION * w * view.vox_per_px
            cy = view.center_vox[1] + dy * PAN_FRACTION * 2 * h * view.vox_per_px
            self.view = Viewport((cx, cy), view.vox_per_px)
            self._changed()

    def action_fit(self) -> None:
        """Show the whole grid again."""
        self.view = None
        self._changed()

    # -- drawing (line API: cached strips, only rows with markers are rebuilt) ---------
    def render_line(self, y: int) -> Strip:
        cols, rows = self._size_cells()
        if self.model is None:
            text = "no mission loaded" if y == 0 else ""
            return Strip([Segment(text.ljust(cols)[:cols], Style(dim=True))], cols)
        self._ensure_base(cols, rows)
        strip = self._marker_rows.get(y)
        if strip is None:
            strip = self._base_rows[y] if 0 <= y < len(self._base_rows) else Strip.blank(cols)
        return strip

    def _ensure_base(self, cols: int, rows: int) -> None:
        assert self.model is not None
        view = self._current_view()
        key = (self.slice_k, view, cols, rows, id(self.model), self._paths_version)
        if key == self._cache_key:
            return
        assert view is not None
        colours = base_colours(self.model, self.slice_k, view, cols, rows, self._overlays())
        self._colours = colours
        self._base_rows = [Strip(row_segments(colours, r, {}), cols) for r in range(rows)]
        self._cache_key = key
        self._marker_rows = self._build_marker_rows(cols, rows)

    def _build_marker_rows(self, cols: int, rows: int) -> dict[int, Strip]:
        assert self.model is not None and self._colours is not None
        view = self._current_view()
        assert view is not None
        cells = marker_cells(self.model, view, cols, rows, self._markers())
        by_row: dict[int, dict[int, Marker]] = {}
        for (c, r), m in cells.items():
            by_row.setdefault(r, {})[c] = m
        return {r: Strip(row_segments(self._colours, r, g), cols) for r, g in by_row.items()}

    def _refresh_markers(self) -> None:
        """Rebuild the marker rows and repaint only the rows that changed."""
        if self.model is None or self._cache_key is None or self._colours is None:
            self.refresh()
            return
        cols, rows = self._size_cells()
        old = self._marker_rows
        new = self._build_marker_rows(cols, rows)
        self._marker_rows = new
        for r in set(old) | set(new):
            if old.get(r) is None or new.get(r) is None or old[r] != new[r]:
                self.refresh(Region(0, r, cols, 1))

    def _markers(self) -> list[Marker]:
        assert self.model is not None
        out: list[Marker] = []
        for v in self._vehicles:  # first: starts, goals and vehicles win a shared cell
            if v.quiet or v.crashed:
                continue
            dots = Style(color=agent_colour(self._agents, v.agent), bold=True)
            out += [Marker(p, PREDICTED_GLYPH, dots) for p in v.predicted_m[1:]]
        for aid, p in self.model.starts_m.items():
            colour = agent_colour(self._agents, aid)
            out.append(Marker(p, START_GLYPH, Style(color=colour, bold=True)))
        served = {g: v.agent for v in self._vehicles for g in v.served}
        for gid, p in self.model.goals_m.items():
            owner = served.get(gid) or self._owner.get(gid)
            colour = agent_colour(self._agents, owner) if owner else GOAL_COLOUR
            glyph = SERVED_GLYPH if gid in served else GOAL_GLYPH
            out.append(Marker(p, glyph, Style(color=colour, bold=True)))
        for v in self._vehicles:
            if v.p_world_m is None:
                continue
            style = Style.parse(QUIET_STYLE) if v.quiet or v.crashed else None
            if style is None:
                style = Style(color="black", bgcolor=agent_colour(self._agents, v.agent), bold=True)
            out.append(Marker(v.p_world_m, vehicle_label(v.sysid), style))
        return out

    def _path_points(self, voxels: Sequence[tuple[int, int, int]]) -> list[Vec3]:
        assert self.model is not None
        o, r = self.model.origin_m, self.model.resolution_m
        return [tuple(o[a] + (v[a] + 0.5) * r for a in range(3)) for v in voxels]  # type: ignore[misc]

    def _size_cells(self) -> tuple[int, int]:
        return max(1, self.size.width), max(1, self.size.height)

    def _current_view(self) -> Viewport | None:
        if self.model is None:
            return None
        if self.view is None:
            return fit_viewport(self.model, *self._size_cells())
        return self.view

    def _changed(self) -> None:
        self._cache_key = None
        self._update_title()
        self.refresh()

    def _update_title(self) -> None:
        if self.model is None:
            self.border_title = "Map"
            return
        nz = self.model.shape[2]
        z = self.model.slice_alt_m(self.slice_k)
        view = self._current_view()
        scale = "" if view is None else f" {view.vox_per_px * self.model.resolution_m:.2g} m/col"
        self.border_title = f"Map z {z:+.1f} m [{self.slice_k + 1}/{nz}]{scale}"
        marks = f"{GOAL_GLYPH} goal {SERVED_GLYPH} served {START_GLYPH} start"
        self.border_subtitle = f"{marks}, dim: flown"

    def on_resize(self) -> None:
        self._cache_key = None
        self._update_title()
        self.refresh()
