"""UDP MAVLink 2 endpoints, vehicle discovery, routing by system id, and subscriptions.

Concurrency: one receive thread per UDP socket. It parses datagrams with pymavlink's
MAVLink 2 parser, updates each vehicle's :class:`VehicleState`, writes the packet to that
vehicle's .tlog and hands it to subscribers (thread-safe queues). Commands and mission
transfers run in the caller's thread (several at once for a fleet) and block on their own
subscription. Threads rather than asyncio: pymavlink is synchronous, and the TUI calls the
same blocking core from Textual thread workers.

Every packet sent names one vehicle: it goes only to that vehicle's route, and is logged to
that vehicle's .tlog. URLs: ``udpin:HOST:PORT`` (listen; several vehicles may share it),
``udpout:HOST:PORT`` (send to a fixed address); ``udp:`` means ``udpin:`` and
``udpin://HOST:PORT`` is accepted too.

Trust: a vehicle is discovered by its first accepted HEARTBEAT, and its route is then fixed:
to the address that heartbeat came from (udpin) or to the udpout address; a later packet
claiming its system id from any other address is dropped. Where a vehicle sends from may be
given in advance (``vehicle_addresses``): then not even its first heartbeat is taken from
elsewhere (without that, on an unsigned link, whoever speaks first for a system id owns it).
With a signing key, a packet that is not correctly signed MAVLink 2 with a fresh timestamp
(:mod:`gcs.signing.check`) is dropped too, so only a signed packet can discover a vehicle.
Dropped packets change no state, reach no subscriber and no .tlog; they are counted
(:meth:`Link.rejected_counts`) and reported through ``on_warning`` at a limited rate
(:mod:`gcs.link.rejects`).
"""

from __future__ import annotations

import queue
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import LinkError
from gcs.frames import GeoOrigin
from gcs.link.rejects import OTHER_ADDRESS, RejectLog, Warn
from gcs.link.tlog import TlogWriter
from gcs.link.urls import EndpointUrl as EndpointUrl
from gcs.link.urls import resolve_ipv4
from gcs.link.vehicle_state import MAV_TYPE_GCS, VehicleSnapshot, VehicleState
from gcs.signing.check import SignatureChecker, signing_timestamp
from gcs.signing.key import SigningKey

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # as QGroundControl
_RX_POLL_S = 0.2
_WAIT_STEP_S = 0.05

TlogFactory = Callable[[int], TlogWriter | None]


def link_id_of(sysid: int) -> int:
    """The fixed signing link id of the link to one vehicle (its system id)."""
    return sysid & 0xFF


def _sign(mav: Any, key: SigningKey, link_id: int) -> None:
    """Make a MAVLink object sign what it packs (as mavutil's setup_signing does). Only
    encoders get the key: received packets are checked by :class:`SignatureChecker`, not by
    pymavlink (whose check lets a wrong key poison a stream's timestamp)."""
    mav.signing.secret_key = key.secret
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = signing_timestamp()


class _Endpoint:
    """One UDP socket with its own parser."""

    def __init__(self, url: EndpointUrl) -> None:
        self.url = url
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(_RX_POLL_S)
        self.fixed_addr: tuple[str, int] | None = None
        try:
            if url.kind == "udpin":
                self.sock.bind((url.host, url.port))
            else:
                self.fixed_addr = resolve_ipv4(url.host, url.port)
                self.sock.bind(("0.0.0.0", 0))
        except OSError as exc:
            self.sock.close()
            why = exc.strerror or str(exc)
            raise LinkError(f"cannot open {url.kind}:{url.host}:{url.port}: {why}") from None
        self.parser = mavlink2.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.parser.robust_parsing = True


class Subscription:
    """Messages of some types from one vehicle, queued for one waiting thread."""

    def __init__(self, sysid: int, types: frozenset[str]) -> None:
        self.sysid = sysid
        self.types = types
        self._queue: queue.Queue[Any] = queue.Queue()

    def offer(self, sysid: int, msg: Any) -> None:
        if sysid == self.sysid and msg.get_type() in self.types:
            self._queue.put(msg)

    def get(self, timeout_s: float) -> Any | None:
        """Next message, or None after timeout_s."""
        try:
            return self._queue.get(timeout=max(0.0, timeout_s))
        except queue.Empty:
            return None


class Link:
    """The ground station's MAVLink link to a fleet."""

    def __init__(
        self,
        urls: Sequence[str],
        geo: GeoOrigin,
        *,
        tlog_factory: TlogFactory | None = None,
        signing_key: SigningKey | None = None,
        on_warning: Warn | None = None,
        vehicle_addresses: Mapping[int, tuple[str, int]] | None = None,
    ) -> None:
        """``on_warning`` gets one line per (vehicle, reason) of dropped packets per
        :data:`gcs.link.rejects.REPORT_PERIOD_S`, from a receive thread (keep it quick).
        ``vehicle_addresses``: system id -> the (host, port) its packets come from, when
        known in advance (an embedded simulator's vehicle i sends from 127.0.0.1:14580 +
        K + i): then not even its first heartbeat is taken from anywhere else."""
        self._geo = geo
        self._key = signing_key
        self._checker = None if signing_key is None else SignatureChecker(signing_key.secret)
        self._rejects = RejectLog(on_warning)
        self._packers: dict[int, Any] = {}
        self._tlog_factory = tlog_factory
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._vehicles: dict[int, VehicleState] = {}
        self._tlogs: dict[int, TlogWriter | None] = {}
        self._routes: dict[int, tuple[_Endpoint, tuple[str, int]]] = {}
        self._sources: dict[int, tuple[str, int]] = {
            sysid: resolve_ipv4(*addr) for sysid, addr in (vehicle_addresses or {}).items()
        }
        """Where each vehicle's packets must come from (configured, else fixed when it was
        discovered)."""
        self._subs: list[Subscription] = []
        self.mav = mavlink2.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        """Encoder of messages (``link.mav.X_encode``); packing is per vehicle."""
        if signing_key is not None:
            _sign(self.mav, signing_key, 0)
        self._endpoints: list[_Endpoint] = []
        try:
            for url in urls:
                self._endpoints.append(_Endpoint(EndpointUrl.parse(url)))
        except LinkError:
            self.close()
            raise
        self._threads = [
            threading.Thread(target=self._rx_loop, args=(ep,), daemon=True, name=f"rx-{ep.url}")
            for ep in self._endpoints
        ]
        for t in self._threads:
            t.start()
        for ep in self._endpoints:
            if ep.fixed_addr is not None:
                self._send_heartbeat(ep, ep.fixed_addr)

    # --- vehicles -------------------------------------------------------------------------
    def sysids(self) -> list[int]:
        """System ids of the vehicles heard so far, sorted."""
        with self._lock:
            return sorted(self._vehicles)

    def vehicle(self, sysid: int) -> VehicleState:
        """The state of one vehicle (LinkError if never heard)."""
        with self._lock:
            state = self._vehicles.get(sysid)
        if state is None:
            raise LinkError(f"no vehicle with system id {sysid} on the link")
        return state

    def snapshot(self, sysid: int) -> VehicleSnapshot:
        """Frozen state of one vehicle."""
        return self.vehicle(sysid).snapshot()

    def wait_for_vehicles(
        self, sysids: Sequence[int], timeout_s: float, *, poll: Callable[[], None] | None = None
    ) -> None:
        """Block until a heartbeat from each system id; LinkError naming the missing ones,
        or at once when the link is closed meanwhile (another thread gives up: the TUI
        quits). Ctrl-C interrupts it within one short sleep."""
        deadline = time.monotonic() + timeout_s
        while True:
            heard = set(self.sysids())
            missing = [s for s in sysids if s not in heard]
            if not missing:
                return
            if self._stop.is_set():
                raise LinkError("the link was closed while waiting for vehicles")
            if time.monotonic() >= deadline:
                names = ", ".join(str(s) for s in missing)
                others = sorted(heard - set(sysids))
                extra = f" (heard only {', '.join(map(str, others))})" if others else ""
                raise LinkError(
                    f"no heartbeat from system id(s) {names} after {timeout_s:g} s{extra}"
                )
            if poll is not None:
                poll()
            time.sleep(min(_WAIT_STEP_S, max(0.0, deadline - time.monotonic())))

    def rejected_counts(self, sysid: int | None = None) -> dict[str, int]:
        """Packets dropped so far, by reason (signing reasons of :mod:`gcs.signing.check`,
        or ``"other address"``): those claiming one system id, or all."""
        return self._rejects.counts(sysid)

    def rejected_by_vehicle(self) -> dict[int, dict[str, int]]:
        """Packets dropped so far: claimed system id -> reason -> count."""
        return self._rejects.by_vehicle()

    # --- sending --------------------------------------------------------------------------
    def send(self, sysid: int, msg: Any) -> None:
        """Send one message to one vehicle (to the address its packets come from)."""
        with self._lock:
            route = self._routes.get(sysid)
            tlog = self._tlogs.get(sysid)
        if route is None:
            raise LinkError(f"no route to system id {sysid}: never heard from it")
        endpoint, addr = route
        with self._send_lock:
            buf = self._pack(sysid, msg)
            try:
                endpoint.sock.sendto(buf, addr)
            except OSError as exc:
                raise LinkError(f"send to system id {sysid} failed: {exc.strerror}") from None
        if tlog is not None:
            tlog.write(buf)

    @property
    def signing(self) -> bool:
        """True when everything sent is signed."""
        return self._key is not None

    def _pack(self, sysid: int | None, msg: Any) -> bytes:
        """Pack with the vehicle's own packer (its sequence numbers and signing link id);
        call with the send lock held."""
        packer = self.mav if sysid is None else self._packer(sysid)
        if self._key is not None:  # never behind the wall clock (standard), never backwards
            packer.signing.timestamp = max(packer.signing.timestamp, signing_timestamp())
        buf: bytes = msg.pack(packer)
        packer.seq = (packer.seq + 1) % 256
        return buf

    def _packer(self, sysid: int) -> Any:
        packer = self._packers.get(sysid)
        if packer is None:
            packer = mavlink2.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
            if self._key is not None:
                _sign(packer, self._key, link_id_of(sysid))
            self._packers[sysid] = packer
        return packer

    def _send_heartbeat(self, endpoint: _Endpoint, addr: tuple[str, int]) -> None:
        msg = _gcs_heartbeat(self.mav)
        with self._send_lock:
            buf = self._pack(None, msg)
            with suppress(OSError):
                endpoint.sock.sendto(buf, addr)

    def send_gcs_heartbeats(self) -> None:
        """One GCS heartbeat to every known vehicle (call at about 1 Hz)."""
        for sysid in self.sysids():
            self.send(sysid, _gcs_heartbeat(self.mav))

    @contextmanager
    def subscribe(self, sysid: int, types: Sequence[str]) -> Iterator[Subscription]:
        """Queue messages of the given types from one vehicle while the block runs."""
        sub = Subscription(sysid, frozenset(types))
        with self._lock:
            self._subs.append(sub)
        try:
            yield sub
        finally:
            with self._lock:
                self._subs.remove(sub)

    # --- receiving ------------------------------------------------------------------------
    def _rx_loop(self, endpoint: _Endpoint) -> None:
        while not self._stop.is_set():
            try:
                data, addr = endpoint.sock.recvfrom(65535)
            except TimeoutError:
                self._rejects.flush()
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            try:
                msgs = endpoint.parser.parse_buffer(data) or []
            except Exception:  # pymavlink raises bare MAVError on garbage
                continue
            for msg in msgs:
                if msg.get_type() != "BAD_DATA":
                    self._dispatch(endpoint, addr, msg)

    def _refusal(self, endpoint: _Endpoint, addr: tuple[str, int], msg: Any) -> str | None:
        """Why a packet is dropped (None: accepted); call with the lock held. With a key, a
        forgery is counted by what is wrong with its signature; a packet from another address
        than its vehicle's never advances the signing timestamps, even if correctly signed."""
        pinned = self._sources.get(msg.get_srcSystem())
        if pinned is None and endpoint.fixed_addr is not None:
            pinned = endpoint.fixed_addr  # a udpout peer: its address is configured
        elsewhere = pinned is not None and addr != pinned
        if self._checker is not None:
            reason = self._checker.check(bytes(msg.get_msgbuf()), record=not elsewhere)
            if reason is not None:
                return reason
        return OTHER_ADDRESS if elsewhere else None

    def _dispatch(self, endpoint: _Endpoint, addr: tuple[str, int], msg: Any) -> None:
        sysid = msg.get_srcSystem()
        now = time.monotonic()
        with self._lock:
            reason = self._refusal(endpoint, addr, msg)
            state = self._vehicles.get(sysid) if reason is None else None
            if reason is None and state is None:
                if not _is_vehicle_heartbeat(msg):
                    return
                state = self._vehicles[sysid] = VehicleState(sysid, self._geo)
                self._tlogs[sysid] = self._tlog_factory(sysid) if self._tlog_factory else None
                self._sources[sysid] = addr
                self._routes[sysid] = (endpoint, endpoint.fixed_addr or addr)
            tlog = self._tlogs.get(sysid)
            subs = list(self._subs)
        if state is None:
            self._rejects.drop(sysid, reason or "", addr)
            return
        if tlog is not None:
            tlog.write(msg.get_msgbuf())
        state.apply(msg, now)
        for sub in subs:
            sub.offer(sysid, msg)

    def close(self) -> None:
        """Stop the receive threads, close the sockets and the .tlog files."""
        self._stop.set()
        for t in getattr(self, "_threads", []):
            t.join(timeout=2.0)
        for ep in self._endpoints:
            ep.sock.close()
        with self._lock:
            for tlog in self._tlogs.values():
                if tlog is not None:
                    tlog.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _gcs_heartbeat(mav: Any) -> Any:
    """A ground station's HEARTBEAT (MAV_TYPE_GCS, no autopilot, active)."""
    return mav.heartbeat_encode(
        MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE
    )


def _is_vehicle_heartbeat(msg: Any) -> bool:
    return bool(
        msg.get_type() == "HEARTBEAT"
        and msg.get_srcComponent() == mavlink2.MAV_COMP_ID_AUTOPILOT1
        and msg.type != MAV_TYPE_GCS
    )
