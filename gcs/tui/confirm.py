"""Modal dialogs: the abort confirmations (all, one vehicle) and the open-mission prompt."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label


class Confirm(ModalScreen[bool]):
    """A yes/no question; dismisses with True to go ahead (y), False to cancel (n, escape)."""

    AUTO_FOCUS = "#no"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("y", "answer(True)", "Yes"),
        Binding("n,escape", "answer(False)", "Cancel"),
    ]

    def __init__(self, question: str, detail: str, yes_label: str) -> None:
        super().__init__()
        self.question, self.detail, self.yes_label = question, detail, yes_label

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label(f"[b]{self.question}[/b]", id="question")
            yield Label(self.detail, id="detail")
            with Horizontal(id="buttons"):
                yield Button(f"{self.yes_label} (y)", variant="error", id="yes")
                yield Button("Cancel (n)", variant="primary", id="no")

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class ConfirmAbort(Confirm):
    """Asks before every vehicle is told to stop and land."""

    def __init__(self, vehicle_count: int) -> None:
        detail = f"All {vehicle_count} vehicles stop their missions and land where they are."
        super().__init__("Abort all?", detail, "Abort all")


class ConfirmAbortVehicle(Confirm):
    """Asks before one vehicle is told to stop its mission and land."""

    def __init__(self, name: str, sysid: int) -> None:
        detail = (
            f"{name} (system id {sysid}) stops its mission and lands where it is. "
            "The other vehicles fly on."
        )
        super().__init__(f"Abort {name}?", detail, f"Abort {name}")


class ConfirmQuit(Confirm):
    """Asks before quitting while vehicles are armed."""

    def __init__(self, armed_count: int, embedded: bool) -> None:
        then = (
            "The embedded simulator stops with the console."
            if embedded
            else "They keep flying their missions without this console."
        )
        super().__init__(f"Quit with {armed_count} vehicles armed?", then, "Quit")


class OpenMission(ModalScreen[str | None]):
    """Asks for the path of another mission file; dismisses with the path or None."""

    AUTO_FOCUS = "#path"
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
