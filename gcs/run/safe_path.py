"""Output paths that stay inside their folder: a name joined to a folder, refused if the
result (symbolic links resolved) is anywhere else.

Names come from mission files (agent and goal ids) and from vehicles (system ids); the ids
are validated already (:data:`gcs.mission.parse.ID_PATTERN`), and this is the second line:
every writer of a run folder or an export folder builds its paths here, so no name can make
it write outside (``../``, an absolute path, a symbolic link planted in the folder).
"""

from __future__ import annotations

from pathlib import Path

from gcs.errors import OutputError


class OutsideFolderError(OutputError):
    """An output name would put the file outside its folder."""


def inside(folder: Path, *names: str) -> Path:
    """``folder / name / ...``, or OutsideFolderError if that resolves outside ``folder``."""
    path = folder.joinpath(*names)
    base = folder.resolve()
    if not names or not path.resolve().is_relative_to(base) or path.resolve() == base:
        shown = "/".join(names)
        raise OutsideFolderError(f"{shown!r}: not a file name inside {folder}: not writing it")
    return path
