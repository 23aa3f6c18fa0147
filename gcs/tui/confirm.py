"""Modal dialogs: the abort-all confirmation and the open-mission prompt."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label


class ConfirmAbort(ModalScreen[bool]):
    """Asks before every vehicle is told to stop and land; dismisses with True to go ahead."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("y", "answer(True)", "Abort all"),
        Binding("n,escape", "answer(False)", "Cancel"),
    ]

    def __init__(self, vehicle_count: int) -> None:
        super().__init__()
        self.vehicle_count = vehicle_count

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label("[b]Abort all?[/b]", id="question")
            yield Label(
                f"All {self.vehicle_count} vehicles stop their missions and land where they are.",
                id="detail",
            )
            with Horizontal(id="buttons"):
                yield Button("Abort all (y)", variant="error", id="yes")
                yield Button("Cancel (n)", variant="primary", id="no")

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class OpenMission(ModalScreen[str | None]):
    """Asks for the path of another mission file; dismisses with the path or None."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, current: str) -> None:
        super().__init__()
        self.current = current

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label("[b]Open mission file[/b]", id="question")
            yield Input(value=self.current, placeholder="missions/paper_4uav.toml", id="path")
            yield Label("enter: open   escape: cancel", id="detail")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        path = event.value.strip()
        self.dismiss(path or None)

    def action_cancel(self) -> None:
        self.dismiss(None)
