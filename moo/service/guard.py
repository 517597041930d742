"""The service's guard: the ASGI middleware every request passes before any route.

It owns the checks that do not depend on what a request asks: the Host (a tokenless
service answers loopback names only, against DNS rebinding), the bearer token of
``/api`` (when the service has one), the Origin of POSTs and of report GETs (which write
the report; no cross-site requests from other pages) and the size of request bodies. Its
refusals are JSON ``{"error": ..., "detail": ...}``, as every other error of the API.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import re

from .schemas import MAX_BODY_BYTES

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")

# A Host header: a name (no colon, no brackets) or a bracketed IPv6 address, then
# optionally ":<digits>". Anything else (``localhost:evil.com``) names no known host.
HOST = re.compile(r"(\[[0-9A-Fa-f:.]+\]|[^:\[\]]+)(?::[0-9]+)?")

# GETs with side effects (drawing a report writes it): refused from other sites' pages.
SIDE_EFFECT_GETS = re.compile(r"/api/runs/[^/]+/report/?")


def is_loopback(host):
    """Whether ``host`` (a name or an address) is this machine's loopback."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Refusal(Exception):
    """A request the guard answers itself: ``status`` with ``{"error", "detail"}``."""

    def __init__(self, status, error, detail, headers=()):
        super().__init__(error)
        self.status, self.error, self.detail, self.headers = status, error, detail, list(headers)


class Guard:
    """ASGI middleware: refuses requests with an unknown Host, a missing or wrong bearer
    token, a cross-site Origin or a body over :data:`~moo.service.schemas.MAX_BODY_BYTES`.

    Parameters
    ----------
    app : ASGI app
        The app behind the guard.
    token : str, optional
        Bearer token every ``/api`` request must carry.
    hosts : sequence of str, optional
        Host names answered (None: any).
    """

    def __init__(self, app, token, hosts):
        self.app, self.token, self.hosts = app, token, hosts

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope["headers"])
        host = headers.get(b"host", b"").decode("latin-1")
        try:
            self._check_host(host)
            if scope["path"].startswith("/api"):
                self._check_api(scope["method"], headers, host, scope["path"])
                if headers.get(b"content-length") is None and scope["method"] == "POST":
                    receive = await _read_chunked(receive)  # chunked: read it, up to the limit
                    if receive is None:  # the client went away
                        return
        except Refusal as refusal:
            return await _send(send, refusal)
        await self.app(scope, receive, send)

    def _check_host(self, host):
        if self.hosts is None:
            return
        match = HOST.fullmatch(host)
        if match is None or match.group(1) not in self.hosts:
            raise Refusal(400, "unknown host", f"Host {host!r}: this service answers {', '.join(self.hosts)} "
                                               f"only (start it with --token to serve other names)")

    def _check_api(self, method, headers, host, path=""):
        if self.token is not None:
            given = headers.get(b"authorization", b"").decode("latin-1")
            if not hmac.compare_digest(given.encode(), f"Bearer {self.token}".encode()):
                raise Refusal(401, "unauthorized", "this service needs the header 'Authorization: Bearer <token>'",
                              [(b"www-authenticate", b"Bearer")])
        origin = headers.get(b"origin")
        side_effects = method == "POST" or (method in ("GET", "HEAD") and SIDE_EFFECT_GETS.fullmatch(path))
        if side_effects and origin is not None and origin.decode("latin-1").split("://", 1)[-1] != host:
            raise Refusal(403, "cross-site request", f"Origin {origin.decode('latin-1')!r} is not this service "
                                                     f"({host})")
        if method != "POST" and side_effects and headers.get(b"sec-fetch-site", b"").lower() == b"cross-site":
            raise Refusal(403, "cross-site request", f"Sec-Fetch-Site: cross-site (a page of another site); "
                                                     f"this service draws reports for its own page only")
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > MAX_BODY_BYTES:
            raise Refusal(413, "request too large",
                          f"{int(length)} bytes; at most {MAX_BODY_BYTES} (inline problems ≤ 1 MiB)")


async def _read_chunked(receive):
    """Read a body sent without a length, refusing it past the limit; a ``receive`` that
    replays it, or None if the client disconnected."""
    body, more = b"", True
    while more:
        message = await receive()
        if message["type"] == "http.disconnect":
            return None
        body += message.get("body", b"")
        more = message.get("more_body", False)
        if len(body) > MAX_BODY_BYTES:
            raise Refusal(413, "request too large", f"at most {MAX_BODY_BYTES} bytes")
    sent = False

    async def replay():
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay


async def _send(send, refusal):
    body = json.dumps({"error": refusal.error, "detail": refusal.detail}).encode()
    await send({"type": "http.response.start", "status": refusal.status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            *refusal.headers]})
    await send({"type": "http.response.body", "body": body})
