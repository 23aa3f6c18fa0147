"""Top-down rendering of the voxel map into rich Text, two map pixels per terminal cell.

Pure functions over numpy arrays: no textual here. Each terminal cell is a half block whose
upper and lower halves are two pixels, so pixels are roughly square. A pixel that covers several
voxels (zoomed out) shows the most important one: an obstacle in the slice beats unknown space,
which beats an obstacle above or below the slice, which beats free space.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from rich.segment import Segment
from rich.style import Style
from rich.text import Text

from gcs.tui.view_models import MapModel, Vec3

# Layer classes, in priority order (higher wins inside one pixel).
OUTSIDE, FREE, OCC_OTHER, UNKNOWN, OCC_SLICE = -1, 0, 1, 2, 3
CLASS_COLOURS = {
    OUTSIDE: "#000000",
    FREE: "#13202b",
    OCC_OTHER: "#3d4650",
    UNKNOWN: "#3b2f4a",
    OCC_SLICE: "#b8b8b8",
}
GOAL_COLOUR = "#ff5f5f"
GOAL_GLYPH = "★"
START_GLYPH = "○"
PREDICTED_GLYPH = "·"
SERVED_GLYPH = "✓"


@dataclass(frozen=True)
class Viewport:
    """Which part of the grid the map shows: a centre and a scale, in voxel units."""

    center_vox: tuple[float, float]
    """View centre (x, y) in voxel coordinates (voxel i spans [i, i + 1))."""
    vox_per_px: float
    """Voxels per map pixel (> 1 zoomed out, < 1 zoomed in)."""


@dataclass(frozen=True)
class Marker:
    """A glyph drawn on top of the map at a world position."""

    p_world_m: Vec3
    """Where, world metres."""
    glyph: str
    """One cell wide character."""
    style: Style
    """Its style; a missing background takes the map's colour below."""


def fit_viewport(model: MapModel, cols: int, rows: int) -> Viewport:
    """The viewport that shows the whole grid in cols x rows cells."""
    nx, ny, _ = model.shape
    scale = max(nx / max(1, cols), ny / max(1, 2 * rows))
    return Viewport((nx / 2.0, ny / 2.0), max(scale, 1e-3))


def class_layer(occupancy: NDArray[np.int8], k: int) -> NDArray[np.int8]:
    """The (nx, ny) class of every column at slice k."""
    column = occupancy[:, :, k]
    layer = np.full(column.shape, FREE, dtype=np.int8)
    layer[(occupancy == 1).any(axis=2)] = OCC_OTHER
    layer[column == -1] = UNKNOWN
    layer[column == 1] = OCC_SLICE
    return layer


def _pixel_starts(origin: float, scale: float, count: int, n: int) -> tuple[NDArray[np.intp], ...]:
    """First voxel of every pixel along one axis, its end, and which pixels fall in the grid."""
    edges = origin + np.arange(count + 1) * scale
    lo = np.floor(edges[:-1]).astype(np.intp)
    hi = np.maximum(np.ceil(edges[1:]).astype(np.intp), lo + 1)
    inside = (hi > 0) & (lo < n)
    return np.clip(lo, 0, n - 1), np.clip(hi, 1, n), inside


def pixel_classes(
    layer: NDArray[np.int8], view: Viewport, w_px: int, h_px: int
) -> NDArray[np.int8]:
    """(h_px, w_px) classes, row 0 at the top (north up, east right)."""
    nx, ny = layer.shape
    x0 = view.center_vox[0] - w_px * view.vox_per_px / 2.0
    y0 = view.center_vox[1] - h_px * view.vox_per_px / 2.0
    xs, xe, xin = _pixel_starts(x0, view.vox_per_px, w_px, nx)
    ys, ye, yin = _pixel_starts(y0, view.vox_per_px, h_px, ny)
    # max over each pixel's footprint, separably: first along x, then along y
    ix = np.minimum(xs[:, None] + np.arange(int((xe - xs).max()))[None, :], xe[:, None] - 1)
    iy = np.minimum(ys[:, None] + np.arange(int((ye - ys).max()))[None, :], ye[:, None] - 1)
    by_x = layer[ix].max(axis=1)  # (w_px, ny)
    out = by_x[:, iy].max(axis=2)  # (w_px, h_px)
    out[~xin, :] = OUTSIDE
    out[:, ~yin] = OUTSIDE
    return np.ascontiguousarray(out.T[::-1])


def world_to_pixel(
    model: MapModel, view: Viewport, w_px: int, h_px: int, p_world_m: Sequence[float]
) -> tuple[int, int] | None:
    """Pixel (column, row from the top) of a world point, or None when off screen."""
    fx = (p_world_m[0] - model.origin_m[0]) / model.resolution_m
    fy = (p_world_m[1] - model.origin_m[1]) / model.resolution_m
    px = math.floor((fx - view.center_vox[0]) / view.vox_per_px + w_px / 2.0)
    pb = math.floor((fy - view.center_vox[1]) / view.vox_per_px + h_px / 2.0)
    py = h_px - 1 - pb
    if 0 <= px < w_px and 0 <= py < h_px:
        return px, py
    return None


def path_pixels(
    model: MapModel, view: Viewport, w_px: int, h_px: int, points_m: Sequence[Vec3]
) -> set[tuple[int, int]]:
    """Pixels a polyline crosses, sampled finer than one pixel."""
    step_m = max(min(view.vox_per_px, 1.0) * model.resolution_m * 0.5, 1e-6)
    hit: set[tuple[int, int]] = set()
    pts = list(points_m)
    for a, b in zip(pts, pts[1:] or pts, strict=False):
        seg = math.dist(a[:2], b[:2])
        n = max(1, math.ceil(seg / step_m))
        for t in range(n + 1):
            p = [a[i] + (b[i] - a[i]) * t / n for i in range(2)]
            px = world_to_pixel(model, view, w_px, h_px, p)
            if px is not None:
                hit.add(px)
    return hit


def base_colours(
    model: MapModel,
    k: int,
    view: Viewport,
    cols: int,
    rows: int,
    paths: Sequence[tuple[str, Sequence[Vec3]]],
) -> NDArray[np.object_]:
    """(2 * rows, cols) pixel colours of the slice with the paths drawn over it."""
    w_px, h_px = max(1, cols), max(1, 2 * rows)
    classes = pixel_classes(class_layer(model.occupancy, k), view, w_px, h_px)
    colours: NDArray[np.object_] = np.empty(classes.shape, dtype=object)
    for cls, colour in CLASS_COLOURS.items():
        colours[classes == cls] = colour
    for colour, points in paths:
        for px, py in path_pixels(model, view, w_px, h_px, points):
            colours[py, px] = colour
    return colours


def marker_cells(
    model: MapModel, view: Viewport, cols: int, rows: int, markers: Sequence[Marker]
) -> dict[tuple[int, int], Marker]:
    """Cell (column, row) of every visible marker; later markers win a shared cell."""
    cells: dict[tuple[int, int], Marker] = {}
    for m in markers:
        pix = world_to_pixel(model, view, cols, 2 * rows, m.p_world_m)
        if pix is not None:
            cells[(pix[0], pix[1] // 2)] = m
    return cells


_STYLE_CACHE: dict[tuple[str, str], Style] = {}


def _half_block(top: str, bottom: str) -> Style:
    key = (top, bottom)
    style = _STYLE_CACHE.get(key)
    if style is None:
        style = _STYLE_CACHE[key] = Style(color=top, bgcolor=bottom)
    return style


def row_segments(
    colours: NDArray[np.object_], row: int, glyphs: dict[int, Marker]
) -> list[Segment]:
    """One terminal row as segments: runs of equal half blocks, marker glyphs on top."""
    top_row, bottom_row = colours[2 * row], colours[2 * row + 1]
    segments: list[Segment] = []
    run_style: Style | None = None
    run_len = 0
    for col in range(colours.shape[1]):
        marker = glyphs.get(col)
        if marker is not None:
            if run_len:
                segments.append(Segment("▀" * run_len, run_style))
                run_len, run_style = 0, None
            segments.append(Segment(marker.glyph, Style(bgcolor=bottom_row[col]) + marker.style))
            continue
        style = _half_block(top_row[col], bottom_row[col])
        if style is not run_style and run_len:
            segments.append(Segment("▀" * run_len, run_style))
            run_len = 0
        run_style = style
        run_len += 1
    if run_len:
        segments.append(Segment("▀" * run_len, run_style))
    return segments


def render_map(
    model: MapModel,
    k: int,
    view: Viewport,
    cols: int,
    rows: int,
    paths: Sequence[tuple[str, Sequence[Vec3]]],
    markers: Sequence[Marker],
) -> Text:
    """The whole map as rich Text (paths are (colour, world points) pairs)."""
    colours = base_colours(model, k, view, cols, rows, paths)
    cells = marker_cells(model, view, cols, rows, markers)
    text = Text(no_wrap=True, overflow="crop", end="")
    for row in range(rows):
        glyphs = {c: m for (c, r), m in cells.items() if r == row}
        for seg in row_segments(colours, row, glyphs):
            text.append(seg.text, seg.style)
        if row < rows - 1:
            text.append("\n")
    return text
