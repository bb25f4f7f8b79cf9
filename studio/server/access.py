"""Who may reach the studio's port: a token from the printed URL, the page's Origin, the Host header.

The same three checks as Jupyter's server, applied to every HTTP request and websocket handshake
before viser sees it (a refusal is an HTTP 403, so a refused page never gets a websocket):

- Host: the name the browser asked for must be an IP address, `localhost`, this machine's name
  (when bound beyond loopback) or a name given in `allowed_hosts`. DNS rebinding needs a
  hostile *name* that resolves to this machine, so it is refused here.
- Origin: a browser always sends the page's origin with a websocket; it must be the served host
  itself (scheme http or https, same host and port). A page on another site is refused even when
  the user's browser holds the token cookie.
- Token: the printed URL carries `?token=...`; the page request that carries it gets the token
  back as an HttpOnly, SameSite=Strict cookie, which the browser sends with the websocket
  (viser's client drops the query string from its websocket URL). A request without the token
  in its query or cookie is refused. A bind beyond loopback must have a token.

viser 1.1.1 builds its websockets server inside its own thread with no hook for this, so
`start_viser` wraps `websockets.asyncio.server.serve` for the one call viser makes while the
server starts, and fails closed (stops the server, raises) if that call did not happen. The same
wrapper sets the per-connection limits of `CONNECTION_LIMITS`.
"""

from __future__ import annotations

import hmac
import http
import ipaddress
import secrets
import socket
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlsplit

import viser
import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from studio.errors import StudioError

#: Per-connection limits of the websockets server (viser 1.1.1 sets max_size 50 MiB):
#: max_size bounds one incoming frame (the browser sends uploads in 512 KiB parts, one per frame),
#: max_queue the frames buffered before reading from the socket pauses, write_limit the bytes
#: buffered for a client before a send waits for it to read.
CONNECTION_LIMITS: dict[str, Any] = {"max_size": 2 * 1024 * 1024, "max_queue": 8, "write_limit": 64 * 1024}
#: Shortest token accepted from the caller (a generated one has 32 URL-safe characters).
MIN_TOKEN_CHARS = 16


class AccessError(StudioError):
    """The studio cannot be served as asked (e.g. a bind beyond loopback without a token)."""


def is_loopback(host: str) -> bool:
    """Whether a bind address or host name only reaches this machine."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh random token (32 URL-safe characters, 192 bits)."""
    return secrets.token_urlsafe(24)


@dataclass(frozen=True)
class AccessPolicy:
    """What a request must show to be served.

    Attributes:
        token: the secret from the printed URL; None serves without one (loopback binds only).
        allowed_hosts: host names accepted in the Host header besides IP addresses and localhost.
    """

    token: str | None
    allowed_hosts: frozenset[str] = frozenset()

    @classmethod
    def for_bind(cls, bind_host: str, token: str | bool = True, allowed_hosts: Iterable[str] = ()) -> AccessPolicy:
        """The policy for serving on `bind_host`.

        Args:
            bind_host: the interface address viser binds.
            token: True generates one, a string is used as given, False serves without a token.
            allowed_hosts: extra host names (e.g. a name this machine is reached by on the network).

        Raises:
            AccessError: no token for a bind beyond loopback, or a given token that is too short.
        """
        if token is False:
            if not is_loopback(bind_host):
                raise AccessError(f"host = {bind_host!r} reaches beyond this machine: serving it needs a "
                                  "token (drop --no-token); only a loopback host (127.0.0.1, ::1, localhost) "
                                  "may be served without one")
            secret = None
        elif token is True:
            secret = new_token()
        elif isinstance(token, str) and len(token) >= MIN_TOKEN_CHARS and token.isprintable() and " " not in token:
            secret = token
        else:
            raise AccessError(f"token of {len(str(token))} characters: allowed is a printable string of at least "
                              f"{MIN_TOKEN_CHARS} characters without spaces")
        names = {h.lower() for h in allowed_hosts}
        if not is_loopback(bind_host):
            names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
        return cls(token=secret, allowed_hosts=frozenset(names))

    def refusal(self, headers: Mapping[str, str], path: str, port: int) -> str | None:
        """Why a request must be refused (None: serve it).

        Args:
            headers: the request's headers (Host, Origin, Cookie).
            path: the request target, with its query string.
            port: the local port the request arrived on (names the token cookie).
        """
        host = headers.get("Host")
        if not host:
            return "no Host header"
        name = urlsplit(f"//{host}").hostname or ""
        if not (_is_ip(name) or name == "localhost" or name.endswith(".localhost") or name in self.allowed_hosts):
            return f"Host {_quote(host)} is not this studio's address (allowed: an IP address, localhost" + (
                f", {', '.join(sorted(self.allowed_hosts))})" if self.allowed_hosts else ")")
        origin = headers.get("Origin")
        if origin is not None:
            parts = urlsplit(origin)
            if parts.scheme not in ("http", "https") or parts.netloc.lower() != host.lower():
                return f"Origin {_quote(origin)} is not the studio's own page (http://{host})"
        if self.token is not None and not self._has_token(headers, path, port):
            return "no valid token: open the URL `studio serve` printed (it ends in ?token=...)"
        return None

    def cookie_name(self, port: int) -> str:
        """The token cookie's name (per port: browsers share cookies across the ports of a host)."""
        return f"gripper_studio_token_{port}"

    def _has_token(self, headers: Mapping[str, str], path: str, port: int) -> bool:
        assert self.token is not None
        offered = parse_qs(urlsplit(path).query).get("token", [])
        offered += [v for k, v in _cookies(headers.get("Cookie", "")) if k == self.cookie_name(port)]
        return any(hmac.compare_digest(v.encode(), self.token.encode()) for v in offered)

    def guard(self, inner: Callable[[Any, Request], Response | None] | None) -> Callable[[Any, Request], Any]:
        """A websockets `process_request` that refuses with 403, else runs `inner` (viser's page server)."""

        def process_request(connection: Any, request: Request) -> Response | None:
            port = int(connection.local_address[1])
            try:
                reason = self.refusal(request.headers, request.path, port)
            except Exception as exc:  # e.g. a header sent twice: websockets refuses to pick one
                reason = f"malformed request headers ({type(exc).__name__})"
            if reason is not None:
                body = f"Gripper Studio refused this request: {reason}\n".encode()
                return Response(http.HTTPStatus.FORBIDDEN, "Forbidden",
                                Headers({"Content-Type": "text/plain; charset=utf-8",
                                         "Content-Length": str(len(body))}), body)
            response = inner(connection, request) if inner is not None else None
            if response is not None and self.token is not None and "token=" in request.path:
                response.headers["Set-Cookie"] = (f"{self.cookie_name(port)}={self.token}; Path=/; HttpOnly; "
                                                  "SameSite=Strict")
            return response

        return process_request


def start_viser(policy: AccessPolicy, **kwargs: Any) -> viser.ViserServer:
    """A `viser.ViserServer(**kwargs)` whose every request first passes `policy`.

    Raises:
        RuntimeError: viser did not start its server through `websockets.asyncio.server.serve`
            (another viser version): the studio is not served unguarded.
    """
    original = websockets.asyncio.server.serve
    installed = threading.Event()

    def serve(handler: Any, *args: Any, process_request: Any = None, **options: Any) -> Any:
        if getattr(handler, "__module__", "") == "viser.infra._infra":
            installed.set()
            process_request = policy.guard(process_request)
            options.update(CONNECTION_LIMITS)
        return original(handler, *args, process_request=process_request, **options)

    with _SERVE_PATCH_LOCK:
        websockets.asyncio.server.serve = serve  # type: ignore[assignment,misc]
        try:
            server = viser.ViserServer(**kwargs)
        finally:
            websockets.asyncio.server.serve = original  # type: ignore[misc]
    if not installed.is_set():
        server.stop()
        raise RuntimeError(f"viser {viser.__version__} did not start through websockets.asyncio.server.serve; "
                           "the studio's access checks could not be installed, so it is not served")
    return server


_SERVE_PATCH_LOCK = threading.Lock()


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def _cookies(header: str) -> list[tuple[str, str]]:
    out = []
    for item in header.split(";"):
        key, sep, value = item.strip().partition("=")
        if sep:
            out.append((key, value))
    return out


def _quote(value: str, limit: int = 60) -> str:
    return repr(value if len(value) <= limit else value[:limit] + "...")
