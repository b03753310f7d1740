"""Where the evaluator may send a submission's requests: only to the networks the operator allows
(loopback by default; compose adds its network), never to the system's own services, never anywhere
a redirect points.

A URL is checked after DNS resolution, on every address the name resolves to, and the evaluation then
connects to the address it checked (the Host header carries the name): a name that resolves to an
allowed address when registered and to another one later (DNS rebinding) cannot move the traffic.
"""

from __future__ import annotations

import asyncio
import ipaddress
import socket
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass
from urllib.parse import urlsplit

import httpx

IPAddress = ipaddress.IPv4Address | ipaddress.IPv6Address
Resolver = Callable[[str, int], Awaitable[list[str]]]


class AddressRefused(ValueError):
    """The URL may not be called; the message says why (it becomes a 422 or a policy_error)."""


@dataclass(frozen=True)
class Target:
    """A checked URL: connect to ``address`` (an IP), send ``host_header``, prefix paths with ``path``
    (``ws``: the websocket's own path)."""

    url: str
    address: str
    port: int
    host_header: str
    path: str
    scheme: str = "http"  # or "ws": the policy-server protocol over a websocket

    @property
    def base_url(self) -> str:
        host = f"[{self.address}]" if ":" in self.address else self.address
        return f"http://{host}:{self.port}{self.path}"

    @property
    def socket_uri(self) -> str:
        """The websocket's URI as the server sees it (its Host); the connection goes to ``address``."""
        return f"ws://{self.host_header}{self.path or '/'}"


async def system_resolver(host: str, port: int) -> list[str]:
    infos = await asyncio.get_running_loop().getaddrinfo(host, port, type=socket.SOCK_STREAM)
    return sorted({str(info[4][0]) for info in infos})


def _normalise(address: str) -> IPAddress:
    ip = ipaddress.ip_address(address.split("%", 1)[0])
    # ::ffff:10.0.0.1 is 10.0.0.1: check the IPv4 address it maps to
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return ip.ipv4_mapped
    return ip


class AllowedAddresses:
    def __init__(
        self,
        networks: Iterable[str],
        denied: Iterable[tuple[str, int]] = (),
        resolver: Resolver = system_resolver,
    ) -> None:
        self.networks = [ipaddress.ip_network(n.strip(), strict=False) for n in networks if n.strip()]
        self.denied = {(_normalise(ip), port) for ip, port in denied}
        self.resolver = resolver

    @classmethod
    def from_settings(cls, networks_csv: str, own_urls: Iterable[str]) -> AllowedAddresses:
        """``own_urls``: the system's services (env, model, orchestrator, evaluator, Redis): refused whatever the
        networks say, on their own address and, when they listen on loopback, on every loopback one."""
        denied: list[tuple[str, int]] = []
        for url in own_urls:
            parts = urlsplit(url)
            if not parts.hostname or parts.port is None:
                continue
            try:
                addresses = [str(i[4][0]) for i in socket.getaddrinfo(parts.hostname, parts.port)]
            except OSError:
                addresses = []
            denied += [(a, parts.port) for a in addresses]
        return cls(networks_csv.split(","), denied)

    def _denied(self, ip: IPAddress, port: int) -> bool:
        if (ip, port) in self.denied:
            return True
        return ip.is_loopback and any(d.is_loopback and p == port for d, p in self.denied)

    async def check(self, url: str) -> Target:
        """The target to connect to, or AddressRefused saying why not."""
        try:
            parts = urlsplit(url)
            port = parts.port
        except ValueError as exc:
            raise AddressRefused(f"not a URL: {exc}") from None
        if parts.scheme not in ("http", "ws"):
            raise AddressRefused("policy servers are reached over http or ws (on loopback or the private network)")
        if parts.username is not None or parts.password is not None:
            raise AddressRefused("the URL must not carry credentials")
        if parts.query or parts.fragment:
            raise AddressRefused("the URL must not carry a query or a fragment")
        host = parts.hostname
        if not host:
            raise AddressRefused("the URL has no host")
        if not host.isascii():
            raise AddressRefused(f"host {host!r} is not ASCII: give its IDNA form (xn--...)")
        port = port or 80
        try:
            addresses = await self.resolver(host, port)
        except (OSError, ValueError) as exc:  # ValueError: IDNA, an embedded NUL
            raise AddressRefused(f"host {host!r} does not resolve ({exc.__class__.__name__})") from None
        if not addresses:
            raise AddressRefused(f"host {host!r} does not resolve")
        checked = []
        for address in addresses:
            ip = _normalise(address)
            if not any(ip in network for network in self.networks):
                allowed = ", ".join(map(str, self.networks))
                raise AddressRefused(f"{host} resolves to {ip}, outside the allowed networks ({allowed})")
            if self._denied(ip, port):
                raise AddressRefused(f"{host}:{port} is one of this system's own services")
            checked.append(ip)
        host_header = host if port == 80 else f"{host}:{port}"
        if ":" in host:
            host_header = f"[{host}]" if port == 80 else f"[{host}]:{port}"
        target = Target(url, str(checked[0]), port, host_header, parts.path.rstrip("/"), parts.scheme)
        try:  # what the evaluation's HTTP client will be given: refused now, not when it is first called
            httpx.URL(target.base_url)
        except httpx.InvalidURL as exc:
            raise AddressRefused(f"not a URL the evaluator can call: {exc}") from None
        return target
