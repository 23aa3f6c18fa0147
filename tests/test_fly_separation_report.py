"""report.png marks where the minimum separation happened (with the distances between centres
and bodies, red below ``separation_m``) and circles every crashed vehicle's contact: the
figure's own artists are read back (in-process, no simulator)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from deconflict_support import write_mission

from gcs.core.monitor import VehicleRun
from gcs.mission.spec import load_mission
from gcs.planning.world import VoxelWorld
from gcs.report.flight import FlownTrack, build_report
from gcs.report.plot import plot_report


def _figure_of(monkeypatch: pytest.MonkeyPatch, draw: Any) -> Any:
    """Draw, and keep the figure that is saved."""
    import matplotlib.figure

    saved: list[Any] = []
    real = matplotlib.figure.Figure.savefig

    def keep(fig: Any, *args: Any, **kwargs: Any) -> None:
        saved.append(fig)
        real(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    draw()
    assert len(saved) == 1
    return saved[0]


def test_report_png_marks_the_minimum_separation_and_the_contacts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_mission(
        tmp_path / "m.toml", ((-4.0, -4.0, -0.4), (4.0, 4.0, 2.2)), [],
        [(-3.0, 0.0, 0.0), (0.0, -3.0, 0.0)], [(3.0, 0.0, 1.0), (0.0, 3.0, 1.0)],
    )  # fmt: skip
    mission = load_mission(path)
    world = VoxelWorld.from_spec(mission.world)
    t = np.linspace(0.0, 6.0, 61)
    s = np.clip(t / 6.0, 0.0, 1.0)[:, None]
    tracks = {  # two straight crossings that meet at the origin at t = 3 s
        "A1": FlownTrack("A1", t, np.hstack([-3.0 + 6.0 * s, 0.0 * s, 1.0 + 0.0 * s])),
        "A2": FlownTrack("A2", t, np.hstack([0.0 * s, -3.0 + 6.0 * s, 1.0 + 0.0 * s])),
    }
    runs = [VehicleRun(agent, sysid) for sysid, agent in enumerate(mission.agents, 1)]
    report = build_report(
        runs, tracks, world, success=False, reason="test", acceptance_radius_m=0.4,
        body_radius_m=0.15, separation_m=1.0,
    )  # fmt: skip
    sep = report["separation"]
    assert sep["min_pair"] == ["A1", "A2"] and sep["min_centre_distance_m"] < 0.1
    png = tmp_path / "report.png"
    fig = _figure_of(
        monkeypatch,
        lambda: plot_report(png, mission, world, tracks, {}, crashed={"A1", "A2"}, closest=sep),
    )
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    top = fig.axes[1]
    labels = top.get_legend_handles_labels()[1]
    closest = [lb for lb in labels if lb.startswith("min separation A1-A2:")]
    assert closest and "m centres" in closest[0] and "m bodies" in closest[0], labels
    assert {"A1 crashed", "A2 crashed"} <= set(labels), labels
    notes = {a.get_text() for a in top.texts}
    assert {"A1 crash", "A2 crash"} <= notes, notes
    # the minimum's marker sits where the pair came closest (the origin), in red (< 1 m)
    marks = [c for c in top.collections if c.get_label() == closest[0]]
    assert marks and np.allclose(marks[0].get_offsets()[0], sep["p_world_m"][:2], atol=0.05)
    assert tuple(marks[0].get_facecolor()[0][:3]) == (1.0, 0.0, 0.0)
