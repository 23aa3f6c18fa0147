"""MAVLink 2 signing keys from a file (pure: no pymavlink; sitl_sim imports it too).

A file of exactly 32 bytes that is not all printable ASCII text is the raw secret key.
Anything else is a passphrase: its text (UTF-8, surrounding white space stripped) hashed
with SHA-256, as MAVProxy's ``signing key PASSPHRASE`` does. So a 31-character passphrase
with its newline, or 32 typed characters, is a passphrase, not a raw key (a random raw key
is all printable ASCII with a chance of about 1e-14). A missing or empty file, an empty
passphrase, or bytes that are neither 32 long nor UTF-8 text raise :class:`SigningKeyError`.
The key itself never appears in a message, a repr or a log: :class:`SigningKey` shows only
where it came from.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from gcs.errors import GcsError

KEY_BYTES = 32


class SigningKeyError(GcsError):
    """A signing key file is missing, unreadable, empty or malformed."""


@dataclass(frozen=True)
class SigningKey:
    """A 32-byte MAVLink 2 secret key and where it came from (never the key in repr)."""

    secret: bytes = field(repr=False)
    source: str
    """The file it was read from."""
    kind: str
    """"raw" (32-byte file) or "passphrase" (SHA-256 of the text)."""

    def __post_init__(self) -> None:
        if len(self.secret) != KEY_BYTES:
            raise SigningKeyError(f"a signing key has {KEY_BYTES} bytes, not {len(self.secret)}")

    def __str__(self) -> str:
        return f"signing key from {self.source} ({self.kind})"


def passphrase_key(passphrase: str) -> bytes:
    """The key MAVProxy derives from a passphrase: SHA-256 of its UTF-8 bytes."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def _is_text(data: bytes) -> bool:
    """True if every byte is printable ASCII or white space (typed text)."""
    return all(32 <= b < 127 or b in b"\t\n\r" for b in data)


def load_signing_key(path: Path | str) -> SigningKey:
    """Read a key file (32 raw bytes, or a passphrase); SigningKeyError says what is wrong."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {p} does not exist") from None
    except IsADirectoryError:
        raise SigningKeyError(f"signing key file {p} is a directory") from None
    except OSError as exc:
        raise SigningKeyError(f"cannot read signing key file {p}: {exc.strerror}") from None
    if len(data) == KEY_BYTES and not _is_text(data):
        return SigningKey(data, str(p), "raw")
    if not data:
        raise SigningKeyError(f"signing key file {p} is empty")
    try:
        text = data.decode("utf-8").strip()
    except UnicodeDecodeError:
        raise SigningKeyError(
            f"signing key file {p} is malformed: {len(data)} bytes, neither a {KEY_BYTES}-byte "
            "raw key nor UTF-8 passphrase text"
        ) from None
    if not text:
        raise SigningKeyError(f"signing key file {p} holds only white space (no passphrase)")
    if "\x00" in text:
        raise SigningKeyError(
            f"signing key file {p} is malformed: binary data that is not {KEY_BYTES} bytes long"
        )
    return SigningKey(passphrase_key(text), str(p), "passphrase")
