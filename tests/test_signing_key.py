"""Signing key files: 32 raw bytes, or a passphrase hashed as MAVProxy does; bad files give
one clear line and exit 2; the key never shows; the link signs what it sends."""

from __future__ import annotations

import hashlib
import socket
from pathlib import Path

import pytest
from fly_support import DATA, assert_no_traceback, gcs

from gcs.link import Link
from gcs.mission.spec import load_mission
from gcs.signing.key import SigningKeyError, load_signing_key

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


def test_raw_and_passphrase_keys(tmp_path: Path) -> None:
    raw = bytes(range(32))
    (tmp_path / "raw.key").write_bytes(raw)
    assert load_signing_key(tmp_path / "raw.key").secret == raw
    (tmp_path / "pass.txt").write_text("  correct horse battery  \n")
    key = load_signing_key(tmp_path / "pass.txt")
    assert key.secret == hashlib.sha256(b"correct horse battery").digest()
    assert key.kind == "passphrase"
    assert key.secret.hex() not in repr(key) and key.secret.hex() not in str(key)
    assert "correct" not in repr(key)


@pytest.mark.parametrize("text", ["a" * 31 + "\n", "b" * 32])
def test_a_32_byte_passphrase_file_is_a_passphrase_not_a_raw_key(tmp_path: Path, text: str) -> None:
    (tmp_path / "pass.txt").write_text(text)
    key = load_signing_key(tmp_path / "pass.txt")
    assert key.kind == "passphrase"
    assert key.secret == hashlib.sha256(text.strip().encode()).digest()


@pytest.mark.parametrize(
    ("content", "words"),
    [(None, "does not exist"), (b"", "is empty"), (b" \n\t", "white space"),
     (b"\xff\xfe\x00\x81" * 3, "malformed")],
)  # fmt: skip
def test_bad_key_files_exit_2_with_one_clear_line(
    tmp_path: Path, content: bytes | None, words: str
) -> None:
    path = tmp_path / "key"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(SigningKeyError, match=words):
        load_signing_key(path)
    proc = gcs("fly", str(DATA / "fly_2v2g.toml"), "--signing-key-file", str(path),
               "--out", str(tmp_path / "run"))  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 2
    assert words in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "run").exists()


def test_everything_sent_is_signed_with_the_key(tmp_path: Path) -> None:
    """Real bytes: a udpout link's packets carry a MAVLink 2 signature that verifies."""
    from pymavlink.dialects.v20 import common as mavlink2

    (tmp_path / "k").write_text("fleet key")
    key = load_signing_key(tmp_path / "k")
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    port = rx.getsockname()[1]
    geo = load_mission(DATA / "fly_2v2g.toml").world.geo_origin
    with Link([f"udpout:127.0.0.1:{port}"], geo, signing_key=key):
        data, _ = rx.recvfrom(2048)  # the first GCS heartbeat
    rx.close()
    checker = mavlink2.MAVLink(None)
    checker.signing.secret_key = key.secret
    msgs = checker.parse_buffer(data)
    assert msgs and msgs[0].get_type() == "HEARTBEAT"
    assert data[2] & 0x01  # MAVLINK_IFLAG_SIGNED
    assert checker.signing.goodsig_count == 1
    wrong = mavlink2.MAVLink(None)
    wrong.signing.secret_key = hashlib.sha256(b"other").digest()
    with pytest.raises(mavlink2.MAVError, match="Invalid signature"):
        wrong.parse_buffer(data)
