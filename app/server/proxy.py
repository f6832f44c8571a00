"""Who the client is, and whether its connection is encrypted, when a reverse proxy is in front.

Behind nginx (``deploy/nginx.conf``) every connection the server accepts comes from the proxy:
the TCP peer is the proxy's address, and the connection is plain HTTP even when the student's
browser spoke HTTPS to the proxy. The proxy says what it saw in headers: ``X-Forwarded-For``
(the chain of client addresses, the nearest last), ``X-Real-IP`` (its own peer) and
``X-Forwarded-Proto`` (``https`` or ``http``). Anyone can send those headers, so they are
believed only from the peers named by ``--trusted-proxy`` (:class:`TrustedProxies`); from any
other peer they are ignored. No library is needed: this module reads headers and addresses and
imports neither Panel nor Tornado, so the router (:mod:`app.server.router`), which reads a
request's raw head, and the workers (:mod:`app.server.worker`, :mod:`app.server.login`), which
read Tornado's parsed headers, decide the same way.

- :func:`client_address`: the client's address for the router's per-address page admission and
  the workers' reports of it: the peer itself, unless the peer is trusted and forwards one.
- :func:`is_encrypted`: the request came over HTTPS, to this server or to a trusted proxy.
- :func:`password_allowed`: whether the class password may be asked for on this request
  (``--plain-http-password``: ``loopback``, ``refuse`` or ``allow``).
"""

from __future__ import annotations

import ipaddress
from collections.abc import Iterable, Mapping

__all__ = ["FORWARDING_HEADERS", "PLAIN_HTTP_PASSWORD_MODES", "TrustedProxies", "client_address",
           "head_headers", "is_encrypted", "is_loopback", "lower_headers", "password_allowed"]

#: Headers a proxy adds to say whom and how it forwards (their presence marks a relayed request).
FORWARDING_HEADERS = ("x-forwarded-for", "x-real-ip", "x-forwarded-proto", "forwarded")
#: ``--plain-http-password``: ``loopback`` (the default) asks for the password over plain HTTP
#: only from a browser on this machine; ``refuse`` never; ``allow`` always.
PLAIN_HTTP_PASSWORD_MODES = ("loopback", "refuse", "allow")

_Address = ipaddress.IPv4Address | ipaddress.IPv6Address


def _ip(text: str | None) -> _Address | None:
    """``text`` as an IP address (``[v6]``, ``v4:port`` and IPv4-mapped IPv6 accepted); None if
    it is not one."""
    if not text:
        return None
    s = text.strip()
    if s.startswith("[") and "]" in s:  # [v6] or [v6]:port
        s = s[1:s.index("]")]
    elif s.count(":") == 1:  # v4:port
        s = s.split(":", 1)[0]
    try:
        ip = ipaddress.ip_address(s.split("%", 1)[0])  # (a zone index is dropped)
    except ValueError:
        return None
    mapped = getattr(ip, "ipv4_mapped", None)
    return mapped if mapped is not None else ip


class TrustedProxies:
    """The peers whose forwarding headers are believed (``--trusted-proxy``): addresses or
    networks, e.g. ``"127.0.0.1,::1,172.16.0.0/12"``. Empty: none (every forwarding header is
    ignored).

    Raises ``ValueError`` naming an entry that is neither an address nor a network.
    """

    def __init__(self, spec: str | Iterable[str] = ""):
        entries = spec.split(",") if isinstance(spec, str) else list(spec)
        self.networks: list[ipaddress.IPv4Network | ipaddress.IPv6Network] = []
        for entry in (e.strip() for e in entries):
            if not entry:
                continue
            try:
                net = ipaddress.ip_network(entry, strict=False)
            except ValueError:
                raise ValueError(f"{entry!r} is neither an IP address nor a network such as "
                                 "172.16.0.0/12") from None
            self.networks.append(net)

    def __contains__(self, address: object) -> bool:
        ip = _ip(address) if isinstance(address, str) else None
        return ip is not None and any(ip.version == n.version and ip in n for n in self.networks)

    def __bool__(self) -> bool:
        return bool(self.networks)

    def __str__(self) -> str:
        return ",".join(str(n) if n.num_addresses > 1 else str(n.network_address) for n in self.networks)

    def __repr__(self) -> str:
        return f"TrustedProxies({str(self)!r})"


def lower_headers(headers: Mapping) -> dict[str, str]:
    """``headers`` (Tornado's ``HTTPHeaders``, Bokeh's request proxy's dict, any mapping) with
    lower-case names and each name's values joined by commas."""
    out: dict[str, str] = {}
    for name, value in headers.items():
        text = ",".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)
        key = str(name).lower()
        out[key] = f"{out[key]},{text}" if key in out else text
    return out


def head_headers(head: bytes) -> dict[str, str]:
    """The headers of a raw request head (the request line, then ``Name: value`` lines), with
    lower-case names and repeated headers joined by commas, as :func:`lower_headers`."""
    out: dict[str, str] = {}
    for line in head.split(b"\r\n\r\n", 1)[0].split(b"\r\n")[1:]:
        name, sep, value = line.partition(b":")
        if not sep:
            continue
        key = name.strip().decode("latin-1").lower()
        text = value.strip().decode("latin-1")
        out[key] = f"{out[key]},{text}" if key in out else text
    return out


def _normal(address: str) -> str:
    ip = _ip(address)
    return str(ip) if ip is not None else address


def client_address(peer: str, headers: Mapping[str, str], trusted: TrustedProxies) -> str:
    """The client's address: ``peer`` (the TCP peer), unless ``peer`` is in ``trusted`` and
    forwards one. Then ``X-Real-IP`` (nginx's own peer, which a client cannot forge) unless it
    is itself a trusted proxy; else the nearest address of ``X-Forwarded-For`` that is not a
    trusted proxy (the chain is read from its end, the nearest proxy's entry, towards the
    client, and stops at an entry that is not an address); else ``X-Real-IP``. ``headers`` has
    lower-case names (:func:`lower_headers`, :func:`head_headers`). Always an address in its
    normal form (an IPv4-mapped IPv6 address as IPv4), or ``peer`` as given if it is not one.
    """
    if not trusted or peer not in trusted:
        return _normal(peer)
    real = _ip(headers.get("x-real-ip"))
    if real is not None and str(real) not in trusted:
        return str(real)
    chain = [e.strip() for e in headers.get("x-forwarded-for", "").split(",") if e.strip()]
    found = None
    for entry in reversed(chain):
        ip = _ip(entry)
        if ip is None:
            break
        found = ip
        if str(ip) not in trusted:
            break
    found = found if found is not None else real
    return str(found) if found is not None else _normal(peer)


def is_encrypted(peer: str, protocol: str, headers: Mapping[str, str], trusted: TrustedProxies) -> bool:
    """Whether the request came over HTTPS: ``protocol`` (the server's own view of the connection)
    is ``https``, or ``peer`` is a trusted proxy whose ``X-Forwarded-Proto`` (its last value:
    what that proxy itself saw) is ``https``."""
    if protocol == "https":
        return True
    if not trusted or peer not in trusted:
        return False
    values = [v.strip().lower() for v in headers.get("x-forwarded-proto", "").split(",") if v.strip()]
    return bool(values) and values[-1] == "https"


def is_loopback(address: str) -> bool:
    """Whether ``address`` is a loopback address (127.0.0.0/8, ::1)."""
    ip = _ip(address)
    return ip is not None and ip.is_loopback


def password_allowed(mode: str, peer: str, protocol: str, headers: Mapping[str, str],
                     trusted: TrustedProxies) -> bool:
    """Whether the class password may be asked for (the login page shown, its form taken) on this
    request. Over HTTPS (:func:`is_encrypted`) always; over plain HTTP as ``mode`` says:

    - ``allow``: yes (e.g. a closed lab network, said explicitly);
    - ``refuse``: no;
    - ``loopback``: only if the password stays on this machine: the peer is a loopback address
      and, if it is a trusted proxy, the client it forwards is one too; an untrusted loopback
      peer that forwards for someone (it sends :data:`FORWARDING_HEADERS`) is a relay from
      anywhere, so no.
    """
    if is_encrypted(peer, protocol, headers, trusted):
        return True
    if mode == "allow":
        return True
    if mode != "loopback" or not is_loopback(peer):
        return False
    if trusted and peer in trusted:
        return is_loopback(client_address(peer, headers, trusted))
    return not any(h in headers for h in FORWARDING_HEADERS)
