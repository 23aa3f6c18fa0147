"""Connection URLs of the link (``udpin:HOST:PORT``, ``udpout:HOST:PORT``) and the
addresses they name."""

from __future__ import annotations

import socket
from dataclasses import dataclass

from gcs.errors import LinkError


@dataclass(frozen=True)
class EndpointUrl:
    """A parsed connection URL."""

    kind: str
    host: str
    port: int

    @staticmethod
    def parse(url: str) -> EndpointUrl:
        """Parse ``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` (``udp:`` = ``udpin:``)."""
        text = url.strip().replace("://", ":")
        parts = text.split(":")
        if len(parts) != 3 or parts[0] not in ("udp", "udpin", "udpout"):
            raise LinkError(f"bad connection URL {url!r}: expected udpin:HOST:PORT or udpout:...")
        try:
            port = int(parts[2])
        except ValueError:
            raise LinkError(f"bad connection URL {url!r}: port is not a number") from None
        if not 0 < port < 65536:
            raise LinkError(f"bad connection URL {url!r}: port out of range")
        kind = "udpout" if parts[0] == "udpout" else "udpin"
        return EndpointUrl(kind, parts[1] or "0.0.0.0", port)


def resolve_ipv4(host: str, port: int) -> tuple[str, int]:
    """The IPv4 address packets from a udpout peer come from (0.0.0.0 answers as loopback)."""
    info = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    addr = str(info[0][4][0])
    return ("127.0.0.1" if addr == "0.0.0.0" else addr, port)
