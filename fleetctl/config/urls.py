"""The forms a vehicle's ``url``, ``laser`` and ``uwb`` may take, checked when the fleet file loads.

``url`` is a MAVSDK connection URL, as MAVSDK parses it (``cpp/src/mavsdk/core/cli_arg.cpp`` and
the table in ``docs/en/cpp/guide/connections.md`` of github.com/mavlink/MAVSDK)::

    udpin://HOST:PORT    listen (HOST 0.0.0.0: every interface)     udpout://HOST:PORT   send to HOST
    tcpin://[HOST]:PORT  listen                                     tcpout://HOST:PORT   connect to HOST
    serial://PATH:BAUD   (serial_flowcontrol://PATH:BAUD with RTS/CTS); PATH starts with / or is COMn

PORT is 1..65535; an ``udpout``/``tcpout`` HOST of 0.0.0.0 is refused (it can listen, not send).
MAVSDK still takes the deprecated ``udp://`` and ``tcp://`` with a warning, guessing the direction
from the host; fleetctl asks for the direction to be written (``udpin``/``udpout``).

``laser`` and ``uwb`` are what ``serial.serial_for_url`` opens (pyserial 3.5,
``documentation/url_handlers.rst`` and the handlers in ``serial/urlhandler/``): a device path
(``/dev/ttyUSB0``, ``COM3``), ``socket://HOST:PORT``, ``rfc2217://HOST:PORT``, ``loop://``,
``spy://PORT``, ``hwgrep://REGEXP``, ``alt://PORT?class=NAME`` or ``cp2110://BUS:DEV:IF``, options
after ``?`` (``&`` for hwgrep). ``laser`` may also be ``"mavlink"`` (PX4's DISTANCE_SENSOR); an
empty string is "no such sensor".
"""

from __future__ import annotations

import re
from urllib.parse import urlsplit

__all__ = ["MAVSDK_FORMS", "SERIAL_FORMS", "mavsdk_url_problem", "serial_url_problem"]

MAVSDK_FORMS = "udpin://HOST:PORT, udpout://HOST:PORT, tcpin://HOST:PORT, tcpout://HOST:PORT or serial://PATH:BAUD"
SERIAL_FORMS = (
    "a device path (/dev/ttyUSB0, COM3) or a pyserial URL (socket://HOST:PORT, rfc2217://HOST:PORT, loop://, "
    "spy://PORT, hwgrep://REGEXP, alt://PORT?class=NAME, cp2110://BUS:DEV:IF)"
)
_NETWORK = ("udpin", "udpout", "tcpin", "tcpout")
_SERIAL = ("serial", "serial_flowcontrol")
_DEPRECATED = {"udp": "udpin://0.0.0.0:PORT (listen) or udpout://HOST:PORT (send)",
               "tcp": "tcpin://HOST:PORT (listen) or tcpout://HOST:PORT (connect)"}
_COM = re.compile(r"(\\\\\.\\)?COM\d+", re.IGNORECASE)  # COM3, \\.\COM12


def mavsdk_url_problem(url: str) -> str | None:
    """What is wrong with ``url`` as a MAVSDK connection URL, or ``None``."""
    scheme, sep, rest = url.partition("://")
    if not sep or scheme not in (*_NETWORK, *_SERIAL, *_DEPRECATED):
        return f"expected a MAVSDK connection URL ({MAVSDK_FORMS}), got {url!r}"
    if scheme in _DEPRECATED:
        return f"{scheme}:// is deprecated in MAVSDK and leaves the direction to a guess; use {_DEPRECATED[scheme]}"
    where, colon, tail = rest.partition(":")  # MAVSDK splits at the first colon, too
    if not colon:
        form = "PATH:BAUD" if scheme in _SERIAL else "HOST:PORT"
        return f"expected {scheme}://{form}, got {url!r}"
    if scheme in _SERIAL:
        if not (where.startswith("/") or _COM.fullmatch(where)):
            return f"{url!r}: the serial device must be a path starting with / (or COMn on Windows)"
        return None if tail.isdigit() else f"{url!r}: the baud rate {tail!r} is not a number"
    if not (tail.isdigit() and 1 <= int(tail) <= 65535):
        return f"{url!r}: the port {tail!r} is not a number in 1..65535"
    if scheme == "udpin" and not where:
        return f"{url!r}: udpin needs the interface to listen on (0.0.0.0 for every interface)"
    if scheme in ("udpout", "tcpout") and where in ("", "0.0.0.0"):
        return f"{url!r}: {scheme} needs the address to send to (0.0.0.0 can only listen)"
    return None


def serial_url_problem(url: str, *, mavlink_ok: bool) -> str | None:
    """What is wrong with ``url`` as a pyserial port (or ``"mavlink"`` when ``mavlink_ok``), or ``None``."""
    if url == "" or (mavlink_ok and url == "mavlink"):
        return None
    either = f"{SERIAL_FORMS}{' or mavlink' if mavlink_ok else ''}"
    scheme, sep, rest = url.partition("://")
    if not sep:
        if url.startswith("/") or _COM.fullmatch(url):
            return None
        return f"expected {either}, got {url!r}"
    check = _HANDLERS.get(scheme.lower())
    if check is None:
        return f"{url!r}: pyserial has no {scheme!r} URLs; expected {either}"
    problem = check(url, rest)
    return f"{url!r}: {problem}" if problem else None


def _host_port(url: str, rest: str) -> str | None:
    try:
        parts = urlsplit(url)
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None or not 1 <= port <= 65535:
        return "expected HOST:PORT with a port in 1..65535 after the scheme"
    return None


def _loop(url: str, rest: str) -> str | None:
    return None if rest == "" or rest.startswith("?") else "loop:// takes only options (loop://?logging=debug)"


def _device(url: str, rest: str) -> str | None:
    port = rest.split("?", 1)[0]
    if not (port.startswith("/") or _COM.fullmatch(port)):
        return "expected a device path after the scheme (spy:///dev/ttyUSB0)"
    if url.lower().startswith("alt://") and "class=" not in rest:
        return "alt:// needs ?class=NAME (a pyserial Serial class)"
    return None


def _hwgrep(url: str, rest: str) -> str | None:
    regexp = rest.split("&", 1)[0]
    try:
        re.compile(regexp)
    except re.error as exc:
        return f"the regular expression {regexp!r} does not compile: {exc}"
    return None if regexp else "hwgrep:// needs a regular expression to match port names"


def _cp2110(url: str, rest: str) -> str | None:
    return None if rest.count(":") == 2 else "expected cp2110://BUS:DEV:IF"


_HANDLERS = {"socket": _host_port, "rfc2217": _host_port, "loop": _loop, "spy": _device, "alt": _device,
             "hwgrep": _hwgrep, "cp2110": _cp2110}
