"""Command palette provider: every operator action, searchable by name."""

from __future__ import annotations

from functools import partial

from textual.command import DiscoveryHit, Hit, Hits, Provider

ACTIONS: tuple[tuple[str, str, str], ...] = (
    ("Plan", "plan", "compute the cost matrix, assignment and paths (p)"),
    ("Assign: sum", "assign('sum')", "Hungarian method, minimum total cost (a)"),
    ("Assign: bottleneck", "assign('bottleneck')", "minimise the largest cost, then the sum (b)"),
    ("Upload", "upload", "send each vehicle its planned mission (u)"),
    ("Go", "go", "arm, take off and start every mission together (g)"),
    ("Hold", "hold", "every vehicle holds its position (h)"),
    ("Return to launch", "rtl", "every vehicle returns to its launch point (r)"),
    ("Land", "land", "every vehicle lands where it is (l)"),
    ("Abort all", "abort", "stop every mission and land, after a confirmation (x)"),
    ("Re-plan from current positions", "replan", "re-assign open goals in flight (R)"),
    ("Select a vehicle", "select_vehicle", "focus the fleet table; arrows choose a row (f)"),
    ("Hold selected vehicle", "vehicle('hold')", "only the selected vehicle holds (H)"),
    ("Return selected vehicle to launch", "vehicle('rtl')", "only the selected one (T)"),
    ("Land selected vehicle", "vehicle('land')", "only the selected vehicle lands (L)"),
    (
        "Abort selected vehicle",
        "abort_vehicle",
        "stop its mission and land, after asking (X)",
    ),
    ("Open mission file", "open", "load another mission (o)"),
)


class FleetCommands(Provider):
    """The ground-station actions of :class:`gcs.tui.app.GcsApp`."""

    async def discover(self) -> Hits:
        for title, action, help_text in ACTIONS:
            yield DiscoveryHit(title, partial(self._run, action), help=help_text)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for title, action, help_text in ACTIONS:
            score = matcher.match(title)
            if score > 0:
                yield Hit(
                    score, matcher.highlight(title), partial(self._run, action), help=help_text
                )

    def _run(self, action: str) -> None:
        self.app.call_later(self.app.run_action, action)
