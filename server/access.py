"""Who may talk to the server, and how much they may send (SECURITY.md).

One ASGI middleware in front of every route — the API, the event stream, the front page,
the viewer's page and its websocket relay:

* **Host.** The request's ``Host`` must be one of the server's own names (`HostPolicy`):
  a loopback name on the bound port, an IP address when the server listens off loopback,
  or a name given with ``--allowed-host`` (a reverse proxy's). Anything else is 421, so a
  web page whose name rebinds to 127.0.0.1 cannot talk to a loopback server (F4).
* **Same origin.** A browser request whose ``Origin`` is another site is refused (403),
  so a page elsewhere cannot drive the session (no cross-origin writes, no CORS).
  ``Origin: null`` (sandboxed frames, ``file:`` and ``data:`` pages) may only read (F20).
* **Token.** Bound to loopback the server trusts the machine's users; bound to any other
  address it requires an access token (``FLYCORE_TOKEN`` of at least MIN_TOKEN
  characters, or one generated and printed at start): a bearer header for scripts, or the
  login link (``/?token=…``, the only place a token is read from a URL) that exchanges it
  for a random session cookie for the browser. Without it every request is refused with
  401; a client that offers wrong tokens too often is answered 429 (F21).
* **Body size.** Request bodies over the limit are refused with 413 before they are read
  whole.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
import time
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from urllib.parse import parse_qs, urlsplit

MAX_BODY = 16 * 1024 * 1024  # bytes: a scenario document with a long set-point table
COOKIE = "flycore_session"
MIN_TOKEN = 16  # characters of FLYCORE_TOKEN (a generated one has 32)
SESSION_AGE = 12 * 3600  # s a browser's login lasts
MAX_SESSIONS = 1000  # browser logins kept (the oldest is dropped)
MAX_FAILURES = 60  # wrong tokens a client may offer per FAILURE_WINDOW ...
FAILURE_WINDOW = 60.0  # ... s before it is answered 429
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def token_for(host: str, given: str | None) -> str | None:
    """The access token the server needs: the given one, a new one off loopback, or None.
    Raises ValueError for a given token shorter than MIN_TOKEN characters."""
    if given:
        if len(given) < MIN_TOKEN:
            raise ValueError(f"FLYCORE_TOKEN has {len(given)} characters; an access token "
                             f"needs at least {MIN_TOKEN}")
        return given
    return None if is_loopback(host) else secrets.token_urlsafe(24)


def split_host(value: str) -> tuple[str, int | None]:
    """(name, port) of a Host header: ``[::1]:8000`` → (``[::1]``, 8000)."""
    value = value.strip().lower()
    name, port = value, None
    if value.startswith("["):
        name, _, rest = value.partition("]")
        name += "]"
        port_text = rest[1:] if rest.startswith(":") else None
    else:
        name, sep, port_text = value.rpartition(":")
        if not sep:
            name, port_text = value, None
    if port_text is not None:
        if not port_text.isdigit():
            return value, -1
        port = int(port_text)
    return name, port


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name.strip("[]"))
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class HostPolicy:
    """The Host names a server answers to (F4): loopback names on its bound `port`; any
    IP address, on any port, when it listens off loopback (`any_ip`: a page whose URL is
    an address cannot be rebound to another machine, and such a server needs the token);
    and the `names` given for a reverse proxy (``flycore.example.org`` any port, or
    ``name:port``). A name is what DNS rebinding needs, so no other name is answered."""

    port: int
    names: tuple[str, ...] = ()
    any_ip: bool = False

    def allows(self, host: str | None) -> bool:
        if not host:
            return False
        name, port = split_host(host)
        for given in self.names:
            g_name, g_port = split_host(given)
            if name == g_name and (g_port is None or g_port == (port or 80)):
                return True
        if name in LOOPBACK_NAMES or (name.startswith("127.") and _is_ip(name)):
            # Off loopback (a container whose port is published as another) any port.
            return self.any_ip or (port or 80) == self.port
        return self.any_ip and _is_ip(name) and port != -1


class Access:
    """ASGI middleware: Host, same-origin, token and body-size checks (the module doc).
    `hosts` None checks no Host (an app inside a test, whose client names itself
    ``testserver``); `flycore serve` always gives one."""

    def __init__(self, app, token: str | None, max_body: int = MAX_BODY,
                 hosts: HostPolicy | None = None):
        self.app, self.max_body, self.hosts = app, max_body, hosts
        self.token = None if token is None else token.encode()
        self._sessions: dict[str, float] = {}  # browser session value → expiry
        self._failures: dict[str, tuple[int, float]] = {}  # client → (count, since)

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
        if self.hosts is not None and not self.hosts.allows(headers.get("host")):
            return await _refuse(scope, send, 421, f"this server does not answer to the "
                                 f"name {headers.get('host')!r} (flycore serve "
                                 "--allowed-host NAME for a reverse proxy's)")
        origin = headers.get("origin")
        reading = scope["type"] == "http" and scope["method"] in ("GET", "HEAD")
        if origin == "null":
            if not reading:
                return await _refuse(scope, send, 403, "a request from an opaque origin "
                                     "(Origin: null) may only read")
        elif origin and urlsplit(origin).netloc.lower() != headers.get("host", "").lower():
            return await _refuse(scope, send, 403, f"cross-origin request from {origin} refused")
        if self.token is not None:
            client = (scope.get("client") or ("?", 0))[0]
            query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
            login = reading and scope["path"] == "/" and "token" in query
            offered = query["token"][0] if login else _bearer(headers)
            if offered is not None:
                if not hmac.compare_digest(offered.encode("utf-8", "surrogateescape"),
                                           self.token):
                    return await self._failed(scope, send, client)
                if login:
                    return await _login(scope, send, self._new_session())
            elif not self._session_ok(headers):
                return await _refuse(scope, send, 401, "an access token is needed: "
                                     "Authorization: Bearer TOKEN, or the login link "
                                     "printed when the server started")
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

    async def _failed(self, scope, send, client: str) -> None:
        now = time.monotonic()
        count, since = self._failures.get(client, (0, now))
        if now - since > FAILURE_WINDOW:
            count, since = 0, now
        self._failures[client] = (count + 1, since)
        if len(self._failures) > MAX_SESSIONS:
            self._failures.pop(next(iter(self._failures)))
        if count + 1 > MAX_FAILURES:
            return await _refuse(scope, send, 429, f"more than {MAX_FAILURES} wrong tokens "
                                 f"in {FAILURE_WINDOW:g} s; wait")
        return await _refuse(scope, send, 401, "the access token is wrong")

    def _new_session(self) -> str:
        value = secrets.token_urlsafe(24)
        self._sessions[value] = time.monotonic() + SESSION_AGE
        while len(self._sessions) > MAX_SESSIONS:
            self._sessions.pop(next(iter(self._sessions)))
        return value

    def _session_ok(self, headers: dict) -> bool:
        try:
            cookie = SimpleCookie(headers.get("cookie", ""))
        except CookieError:
            return False
        if COOKIE not in cookie:
            return False
        expiry = self._sessions.get(cookie[COOKIE].value)
        return expiry is not None and time.monotonic() < expiry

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


def _bearer(headers: dict) -> str | None:
    auth = headers.get("authorization", "")
    return auth[7:].strip() if auth.lower().startswith("bearer ") else None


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


async def _login(scope, send, session: str) -> None:
    """Set the session cookie and redirect to the front page, without the token in the
    URL (so it stays out of the history, logs and Referer headers)."""
    secure = "; Secure" if scope.get("scheme") == "https" else ""
    cookie = (f"{COOKIE}={session}; Path=/; Max-Age={SESSION_AGE}; HttpOnly; "
              f"SameSite=Strict{secure}")
    await send({"type": "http.response.start", "status": 303,
                "headers": [(b"location", b"/"), (b"set-cookie", cookie.encode()),
                            (b"content-length", b"0"), (b"cache-control", b"no-store"),
                            (b"referrer-policy", b"no-referrer")]})
    await send({"type": "http.response.body", "body": b""})
