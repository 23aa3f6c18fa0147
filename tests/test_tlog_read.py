"""gcs.link.tlog.iter_tlog reads what pymavlink's mavlogfile reads (the same messages and
times for the ids asked), over MAVLink 1, MAVLink 2, signed packets and a record cut off at
the end; it never decodes the packets it skips."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v10 import common as v1
from pymavlink.dialects.v20 import common as v2

from gcs.frames import GeoOrigin
from gcs.link.tlog import TlogWriter, iter_tlog, read_track

GEO = GeoOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
WANTED = (v2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, v2.MAVLINK_MSG_ID_MISSION_CURRENT)


def _packets() -> list[bytes]:
    """A vehicle's mixed stream: heartbeats and attitudes between the wanted messages, in
    MAVLink 2 (unsigned and signed) and MAVLink 1."""
    plain = v2.MAVLink(None, srcSystem=3, srcComponent=1)
    signed = v2.MAVLink(None, srcSystem=3, srcComponent=1)
    signed.signing.secret_key = bytes(range(32))
    signed.signing.sign_outgoing = True
    signed.signing.link_id = 3
    signed.signing.timestamp = 1
    old = v1.MAVLink(None, srcSystem=3, srcComponent=1)
    out = []
    for n in range(30):
        mav: Any = (plain, signed, old)[n % 3]
        lat = int((GEO.lat_deg + n * 1e-6) * 1e7)
        out.append(mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav))
        out.append(mav.attitude_encode(n, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav))
        out.append(mav.mission_current_encode(n // 10).pack(mav))
        # zeros at the end of the payload: MAVLink 2 truncates them on the wire
        out.append(
            mav.global_position_int_encode(n * 100, lat, int(GEO.lon_deg * 1e7), 490_000 + n,
                                           2000, 0, 0, 0, 0).pack(mav)
        )  # fmt: skip
    return out


def _write(path: Path, packets: list[bytes]) -> None:
    log = TlogWriter(path)
    for n, pkt in enumerate(packets):
        log.write(pkt, 1_797_000_000.0 + n * 0.05)
    log.close()


def _mavlogfile(path: Path) -> list[tuple[float, Any]]:
    log = mavutil.mavlogfile(str(path))
    out = []
    while (msg := log.recv_match(type=["GLOBAL_POSITION_INT", "MISSION_CURRENT"])) is not None:
        out.append((msg._timestamp, msg))
    log.close()
    return out


def test_iter_tlog_reads_what_mavlogfile_reads(tmp_path: Path) -> None:
    path = tmp_path / "v.tlog"
    packets = _packets()
    assert {p[0] for p in packets} == {0xFD, 0xFE} and any(p[2] & 1 for p in packets)
    _write(path, packets)
    ours, theirs = list(iter_tlog(path, WANTED)), _mavlogfile(path)
    assert len(ours) == len(theirs) == 60
    for (t_a, a), (t_b, b) in zip(ours, theirs, strict=True):
        assert math.isclose(t_a, t_b, abs_tol=1e-6)
        assert a.get_type() == b.get_type() and a.to_dict() == b.to_dict()
        assert a.get_srcSystem() == 3 and a.get_srcComponent() == 1


def test_a_record_cut_off_at_the_end_ends_the_read(tmp_path: Path) -> None:
    path = tmp_path / "v.tlog"
    packets = _packets()
    _write(path, packets)
    whole = path.read_bytes()
    path.write_bytes(whole[:-5])  # the last GLOBAL_POSITION_INT, cut by a crash
    assert len(list(iter_tlog(path, WANTED))) == 59
    path.write_bytes(whole[: -len(packets[-1]) - 8 + 3])  # only part of its timestamp
    assert len(list(iter_tlog(path, WANTED))) == 59


def test_read_track_gives_positions_and_the_current_item(tmp_path: Path) -> None:
    path = tmp_path / "v.tlog"
    _write(path, _packets())
    track = read_track(path, GEO)
    assert len(track) == 30
    assert [s.mission_seq for s in track] == [n // 10 for n in range(30)]
    assert [s.t_boot_s for s in track] == [n / 10 for n in range(30)]
    north = [s.p_world_m[1] for s in track]
    assert north[0] < 0.01 and 3.2 < north[-1] - north[0] < 3.3  # 29e-6 deg of latitude
    assert read_track(tmp_path / "missing.tlog", GEO) == []


def test_every_packet_with_no_ids_and_a_damaged_one_skipped(tmp_path: Path) -> None:
    path = tmp_path / "v.tlog"
    packets = _packets()
    _write(path, packets)
    assert len(list(iter_tlog(path, None))) == len(packets)
    data = bytearray(path.read_bytes())
    data[8 + 10] ^= 0xFF  # the first packet's payload: its checksum no longer matches
    path.write_bytes(bytes(data))
    got = list(iter_tlog(path, None))
    assert len(got) == len(packets) - 1 and got[0][1].get_type() == "ATTITUDE"
