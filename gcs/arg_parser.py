"""Command-line parsers whose usage errors are one line (shared by ``gcs`` and ``sitl-sim``).

argparse prints the whole usage block before its error; a tool run from scripts and CI logs
should say what is wrong in one line and point to ``--help``. The exit code stays 2.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn


class OneLineArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser (and sub-parsers) whose errors are ``PROG: error: MESSAGE (see
    PROG --help)`` on stderr, exit code 2."""

    def error(self, message: str) -> NoReturn:
        """Print one line and exit 2."""
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)
