"""Who may talk to the server, and how much they may send (SECURITY.md).

One ASGI middleware in front of the API:

* **Token.** Bound to loopback the server trusts the machine's users; bound to any other
  address it requires an access token (``FLYCORE_TOKEN``, or one generated and printed at
  start): a bearer header for scripts, or a one-time login link (``/?token=…``) that sets
  a cookie for the browser. Without it every request is refused with 401.
* **Same origin.** A browser request whose ``Origin`` is another site is refused (403),
  so a page elsewhere cannot drive the session (no cross-origin writes, no CORS).
* **Body size.** Request bodies over the limit are refused with 413 before they are read
  whole.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlsplit

MAX_BODY = 16 * 1024 * 1024  # bytes: a scenario document with a long set-point table
COOKIE = "flycore_token"


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def token_for(host: str, given: str | None) -> str | None:
    """The access token the server needs: the given one, a new one off loopback, or None."""
    if given:
        return given
    return None if is_loopback(host) else secrets.token_urlsafe(24)


class Access:
    """ASGI middleware: token, same-origin and body-size checks (see the module doc)."""

    def __init__(self, app, token: str | None, max_body: int = MAX_BODY):
        self.app, self.token, self.max_body = app, token, max_body

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
        origin = headers.get("origin")
        if origin and origin != "null" and urlsplit(origin).netloc != headers.get("host"):
            return await _refuse(scope, send, 403, f"cross-origin request from {origin} refused")
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        if self.token is not None:
            offered = self._offered(headers, query)
            if offered is None or not hmac.compare_digest(offered, self.token):
                return await _refuse(scope, send, 401, "an access token is needed: "
                                     "Authorization: Bearer TOKEN, or the login link "
                                     "printed when the server started")
            if "token" in query and scope["type"] == "http" and scope["method"] == "GET":
                return await _login(scope, send, self.token)  # the one-time link
        if scope["type"] == "http":
            length = headers.get("content-length")
            if length is not None and length.isdigit() and int(length) > self.max_body:
                return await _refuse(scope, send, 413, f"request body over {self.max_body} "
                                     "bytes")
            receive = self._limited(receive)
            started = False

            async def tracked(message):
                nonlocal started
                started = started or message["type"] == "http.response.start"
                await send(message)
            try:
                return await self.app(scope, receive, tracked)
            except BodyTooLarge:
                if not started:
                    await _refuse(scope, send, 413, f"request body over {self.max_body} bytes")
                return None
        return await self.app(scope, receive, send)

    def _offered(self, headers: dict, query: dict) -> str | None:
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip()
        cookie = SimpleCookie(headers.get("cookie", ""))
        if COOKIE in cookie:
            return cookie[COOKIE].value
        return query.get("token", [None])[0]

    def _limited(self, receive):
        seen = 0
        limit = self.max_body

        async def wrapped():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:  # a chunked body that grows past the limit
                    raise BodyTooLarge
            return message
        return wrapped


class BodyTooLarge(Exception):
    """Raised inside a request whose streamed body passes the limit."""


async def _refuse(scope, send, status: int, detail: str) -> None:
    if scope["type"] == "websocket":
        await send({"type": "websocket.close", "code": 4401 if status == 401 else 4403})
        return
    body = json.dumps({"detail": detail, "field": None}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


async def _login(scope, send, token: str) -> None:
    """Set the token cookie and redirect to the same path without the token."""
    cookie = f"{COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict"
    await send({"type": "http.response.start", "status": 303,
                "headers": [(b"location", scope["path"].encode() or b"/"),
                            (b"set-cookie", cookie.encode()), (b"content-length", b"0")]})
    await send({"type": "http.response.body", "body": b""})
