"""Seeded city-block maps: streets on a regular grid, buildings of random footprint and height.

Used by ``bench/plan.py`` (200 x 200 x 50 voxels, built in memory) and to write the committed
``missions/city_16uav.toml`` (``python -m gcs.planning.citymap --out missions/city_16uav.toml``).
:func:`generate_tall_city` makes the hard map of issue 14 (tall buildings, poles, endpoints
anywhere in 3D): ``python -m gcs.planning.citymap --tall --agents 100 --goals 100 --out FILE``.
Agents and goals are drawn from the largest connected free region, so every pair is
reachable, and outside the risk cubes of the buildings (Chebyshev distance > r).
About 16 to 24 % of the voxels are occupied at the default settings.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_cdt, label

from gcs.mission.spec import Box, Vec3
from gcs.planning.world import FREE, VoxelWorld

SPREAD_M = 1.2
"""Least distance between two starts or two goals of the tall city (above separation_m)."""


@dataclass(frozen=True)
class City:
    """A generated city: its grid, the buildings as boxes, and endpoints in free space."""

    world: VoxelWorld
    """The rasterised map."""
    buildings: tuple[Box, ...]
    """Building boxes, world metres."""
    starts_m: tuple[Vec3, ...]
    """Agent start positions (voxel centres near street level), world metres."""
    goals_m: tuple[Vec3, ...]
    """Goal positions (voxel centres), world metres."""


def _buildings(
    shape: tuple[int, int, int], rng: np.random.Generator, block: int, street: int
) -> list[tuple[int, int, int, int, int]]:
    """Buildings as voxel boxes (x0, x1, y0, y1, height), one to four per block."""
    nx, ny, nz = shape
    out: list[tuple[int, int, int, int, int]] = []
    for bx in range(street, nx - block // 2, block + street):
        for by in range(street, ny - block // 2, block + street):
            x_end, y_end = min(bx + block, nx), min(by + block, ny)
            split_x = rng.random() < 0.5
            cut = (bx if split_x else by) + int(rng.integers(block // 3, 2 * block // 3))
            parts = (
                [(bx, cut - 1, by, y_end), (cut + 1, x_end, by, y_end)]
                if split_x
                else [(bx, x_end, by, cut - 1), (bx, x_end, cut + 1, y_end)]
            )
            for x0, x1, y0, y1 in parts:
                if rng.random() < 0.2 or x1 - x0 < 2 or y1 - y0 < 2:
                    continue  # a park
                h = int(rng.integers(max(2, nz // 5), max(3, int(nz * 0.9))))
                out.append((x0, x1, y0, y1, h))
    return out


def generate_city(
    shape: tuple[int, int, int] = (200, 200, 50),
    resolution_m: float = 1.0,
    *,
    seed: int = 0,
    n_agents: int = 100,
    n_goals: int = 100,
    block_vox: int = 14,
    street_vox: int = 6,
    risk_radius_vox: int = 2,
) -> City:
    """A city map of the given shape and endpoints drawn from its largest free region."""
    rng = np.random.default_rng(seed)
    occ = np.zeros(shape, dtype=np.int8)
    boxes: list[Box] = []
    for x0, x1, y0, y1, h in _buildings(shape, rng, block_vox, street_vox):
        x0, x1, y0, y1, h = int(x0), int(x1), int(y0), int(y1), int(h)
        occ[x0:x1, y0:y1, :h] = 1
        boxes.append(
            Box(
                (x0 * resolution_m, y0 * resolution_m, 0.0),
                ((x1 - 0.5) * resolution_m, (y1 - 0.5) * resolution_m, (h - 0.5) * resolution_m),
            )
        )
    world = VoxelWorld(occ, (0.0, 0.0, 0.0), resolution_m)
    labels, _ = label(occ == FREE, structure=np.ones((3, 3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    # endpoints outside every risk cube (Chebyshev distance > risk_radius_vox to a building)
    safe = distance_transform_cdt(occ != 1, metric="chessboard") > risk_radius_vox
    region = (labels == int(np.argmax(sizes))) & safe
    low = region.copy()
    low[:, :, max(2, shape[2] // 5) :] = False  # agents take off near street level
    starts = _pick_columns(world, low if low.any() else region, n_agents, rng)
    for p in starts:  # a goal never shares a voxel with a start
        region[world.voxel_of(p)] = False
    goals = _pick(world, region, n_goals, rng)
    return City(world, tuple(boxes), starts, goals)


def generate_tall_city(
    *,
    seed: int = 0,
    n_agents: int = 100,
    n_goals: int = 100,
    blocks: int = 8,
    poles: int = 40,
    risk_radius_vox: int = 2,
    risky_endpoints: bool = True,
    low_fraction: float = 0.5,
) -> City:
    """The hard map of issue 14: 80 x 80 x 20 m at 0.4 m (200 x 200 x 50 voxels).

    ``blocks`` x ``blocks`` city blocks, each one building 4 to 19 m high (so paths must
    go around or over them), ``poles`` thin poles (one voxel, 2 to 12 m) in the streets,
    and agents and goals anywhere in the free space (inside risk cubes too, unless
    ``risky_endpoints`` is False): ``low_fraction`` of them low in the streets (below 4 m,
    under every roof), the others anywhere (above roofs, high in the streets). Starts use
    distinct (x, y) columns.
    """
    resolution_m, shape = 0.4, (200, 200, 50)
    rng = np.random.default_rng(seed)
    occ = np.zeros(shape, dtype=np.int8)
    boxes: list[Box] = []
    pitch = shape[0] // blocks
    street = max(3, pitch // 4)

    def box(x0: int, x1: int, y0: int, y1: int, h: int) -> None:
        occ[x0:x1, y0:y1, :h] = 1
        r = resolution_m
        boxes.append(Box((x0 * r, y0 * r, 0.0), ((x1 - 0.5) * r, (y1 - 0.5) * r, (h - 0.5) * r)))

    for bx in range(blocks):
        for by in range(blocks):
            x0, y0 = bx * pitch + street // 2, by * pitch + street // 2
            h = round(rng.uniform(4.0, 19.0) / resolution_m)
            box(x0, x0 + pitch - street, y0, y0 + pitch - street, h)
    streets = np.argwhere(occ[:, :, 0] == 0)
    for i, j in streets[rng.choice(len(streets), size=poles, replace=False)]:
        box(int(i), int(i) + 1, int(j), int(j) + 1, int(rng.integers(5, 31)))
    world = VoxelWorld(occ, (0.0, 0.0, 0.0), resolution_m)
    labels, _ = label(occ == FREE, structure=np.ones((3, 3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    region = labels == int(np.argmax(sizes))
    if not risky_endpoints:
        region &= distance_transform_cdt(occ != 1, metric="chessboard") > risk_radius_vox
    low = region.copy()
    low[:, :, int(4.0 / resolution_m) :] = False  # below every roof: in the streets
    n_low = round(low_fraction * n_agents), round(low_fraction * n_goals)
    starts = _pick_spread(world, low, n_low[0], rng, columns=True)
    starts += _pick_spread(world, region, n_agents - n_low[0], rng, columns=True, avoid=starts)
    for p in starts:  # a goal never shares a voxel with a start
        region[world.voxel_of(p)] = low[world.voxel_of(p)] = False
    goals = _pick_spread(world, low, n_low[1], rng, columns=False)
    goals += _pick_spread(world, region, n_goals - n_low[1], rng, columns=False, avoid=goals)
    return City(world, tuple(boxes), starts, goals)


def _pick_spread(
    world: VoxelWorld,
    mask: NDArray[np.bool_],
    n: int,
    rng: np.random.Generator,
    *,
    columns: bool,
    avoid: tuple[Vec3, ...] = (),
    min_sep_m: float = SPREAD_M,
) -> tuple[Vec3, ...]:
    """n voxel centres of mask at least min_sep_m apart and from ``avoid`` (distinct columns
    among them and ``avoid`` if asked)."""
    cells = np.argwhere(mask)
    old = [np.asarray(world.voxel_of(p), dtype=np.int64) for p in avoid]
    chosen: list[NDArray[np.int64]] = []
    used = {(int(c[0]), int(c[1])) for c in old}
    sep_vox2 = (min_sep_m / world.resolution_m) ** 2
    for q in rng.permutation(len(cells)):
        c = cells[q]
        if columns and (int(c[0]), int(c[1])) in used:
            continue
        taken = old + chosen
        if taken and np.min(np.sum((np.asarray(taken) - c) ** 2, axis=1)) < sep_vox2:
            continue
        chosen.append(c)
        used.add((int(c[0]), int(c[1])))
        if len(chosen) == n:
            break
    if len(chosen) < n:
        raise ValueError(f"only {len(chosen)} of {n} endpoints fit at {min_sep_m} m apart")
    return tuple(world.voxel_center((int(i), int(j), int(k))) for i, j, k in chosen)


def _pick(
    world: VoxelWorld, mask: NDArray[np.bool_], n: int, rng: np.random.Generator
) -> tuple[Vec3, ...]:
    cells = np.argwhere(mask)
    chosen = cells[rng.choice(len(cells), size=n, replace=False)]
    return tuple(world.voxel_center((int(i), int(j), int(k))) for i, j, k in chosen)


def _pick_columns(
    world: VoxelWorld, mask: NDArray[np.bool_], n: int, rng: np.random.Generator
) -> tuple[Vec3, ...]:
    """n voxel centres in n different (x, y) columns: launch pads are never stacked."""
    columns = np.argwhere(mask.any(axis=2))
    chosen = columns[rng.choice(len(columns), size=n, replace=False)]
    out = []
    for i, j in chosen:
        k = int(rng.choice(np.flatnonzero(mask[i, j])))
        out.append(world.voxel_center((int(i), int(j), k)))
    return tuple(out)


def _vec(v: Vec3) -> str:
    return "[" + ", ".join(repr(round(float(x), 6)) for x in v) + "]"


def mission_toml(city: City, name: str, at_goal: str = "land") -> str:
    """A mission file holding the city's buildings, agents and goals.

    ``at_goal = "hover"`` for goals in the air (above roofs or edges, where a landing would
    be refused).
    """
    nx, ny, nz = city.world.shape
    r = city.world.resolution_m
    lines = [
        f"# Generated by gcs.planning.citymap (seeded); {nx} x {ny} x {nz} voxels of {r} m,",
        f"# {100 * float(np.mean(city.world.occupancy == 1)):.1f} % occupied.",
        f'name = "{name}"',
        "",
        "[world]",
        "bounds_min_m = [0.0, 0.0, 0.0]",
        f"bounds_max_m = [{nx * r}, {ny * r}, {nz * r}]",
        f"resolution_m = {r}",
        "",
        "[planner]",
        "risk_radius_vox = 2",
        "unknown_cost = 10000.0",
        'objective = "sum"',
        "",
        "[flight]",
        "cruise_speed_mps = 1.0",
        f'at_goal = "{at_goal}"',
    ]
    for b in city.buildings:
        lines += [
            "",
            "[[world.obstacles]]",
            'kind = "box"',
            f"min_m = {list(b.min_m)}",
            f"max_m = {list(b.max_m)}",
        ]
    for i, p in enumerate(city.starts_m, start=1):
        lines += ["", "[[agents]]", f'id = "A{i}"', f"start_m = {_vec(p)}"]
    for i, p in enumerate(city.goals_m, start=1):
        lines += ["", "[[goals]]", f'id = "T{i}"', f"position_m = {_vec(p)}"]
    return "\n".join(lines) + "\n"


def main() -> None:
    """Write a city mission file."""
    ap = argparse.ArgumentParser(description="generate a city-block mission file")
    ap.add_argument("--out", required=True)
    ap.add_argument("--shape", type=int, nargs=3, default=[60, 60, 15])
    ap.add_argument("--resolution", type=float, default=1.0)
    ap.add_argument("--agents", type=int, default=16)
    ap.add_argument("--goals", type=int, default=16)
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--block", type=int, default=12)
    ap.add_argument("--street", type=int, default=4)
    ap.add_argument(
        "--tall", action="store_true", help="the tall-building city of issue 14 (fixed size)"
    )
    a = ap.parse_args()
    if a.tall:
        city = generate_tall_city(seed=a.seed, n_agents=a.agents, n_goals=a.goals)
    else:
        city = generate_city(
            (a.shape[0], a.shape[1], a.shape[2]),
            a.resolution,
            seed=a.seed,
            n_agents=a.agents,
            n_goals=a.goals,
            block_vox=a.block,
            street_vox=a.street,
        )
    with open(a.out, "w", encoding="utf-8") as fh:
        name = a.out.rsplit("/", 1)[-1].removesuffix(".toml")
        fh.write(mission_toml(city, name, "hover" if a.tall else "land"))


if __name__ == "__main__":
    main()
