"""The 3-D viewer through the API's own port: ``/viewer/`` (SECURITY.md, docs/viewer.md).

viser serves its client and its websocket on a port of its own, with no notion of an
access token. Off loopback the server therefore binds viser to loopback only and relays
it here, behind the same `Access` middleware as every API call: the page at
``/viewer/`` is viser's bundled client (one self-contained ``index.html``), which opens
its websocket at ``/viewer`` — its page's URL without the slash — and this relay pumps
that socket to viser's. One port then carries the API, the front page and the viewer,
which is also what a reverse proxy needs.

viser always listens on loopback, and its websocket admits only this relay: the relay
sends a key made at start (`RELAY_HEADER`), and `gate_viser` closes every other
connection (4403) before viser reads a message of it. A page in a browser on the
server's own machine can therefore not drive the session through viser's port either:
every way into the viewer passes the API's checks of Origin, Host and token first.

The relay holds no queue of its own: a browser that stops reading stalls only its own
relay task, and viser's per-client send queue drops that client's frames, never the
session's steps (the session is another process).
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import secrets
from pathlib import Path

from fastapi import FastAPI, WebSocket
from fastapi.responses import FileResponse, JSONResponse
from starlette.websockets import WebSocketDisconnect

MAX_MESSAGE = 50 * 1024 * 1024  # bytes: viser's own websocket limit (viser/infra/_infra.py)
RELAY_HEADER = "X-Flycore-Relay"
REFUSED = 4403  # the close code of a connection that did not come through the relay


def relay_key() -> str:
    return secrets.token_urlsafe(24)


def gate_viser(server, key: str) -> None:
    """Admit to a `viser.ViserServer` only the websocket connections that carry `key` in
    `RELAY_HEADER` (the relay's), closing the others at connect.

    viser (1.1) has no hook in its handshake, so this uses its websocket server's
    connect callbacks, which run before any message of the connection is read, and
    drops the messages of a refused connection that were already in flight."""
    ws = server._websock_server
    admitted: set[int] = set()
    wanted = key.encode()

    async def check(client) -> None:
        connection = ws._live_connections.get(client.client_id)
        request = getattr(connection, "request", None)
        offered = request.headers.get(RELAY_HEADER, "") if request is not None else ""
        if hmac.compare_digest(offered.encode("utf-8", "replace"), wanted):
            admitted.add(client.client_id)
            return
        client._handle_incoming_message = _ignore  # its client-scoped handlers too
        if connection is not None:
            await connection.close(REFUSED, "flycore: open the viewer through the API "
                                   "(/viewer/)")

    def gone(client) -> None:
        admitted.discard(client.client_id)

    handle = ws._handle_incoming_message

    async def gated(client_id, message) -> None:
        if client_id in admitted:
            await handle(client_id, message)

    ws._handle_incoming_message = gated
    ws.on_client_connect(check)
    ws.on_client_disconnect(gone)


async def _ignore(client_id, message) -> None:
    return None


def client_page() -> Path | None:
    """viser's bundled browser client, or None when the wheel lacks the build."""
    import viser

    page = Path(viser.__file__).parent / "client" / "build" / "index.html"
    return page if page.exists() else None


def mount_viewer_proxy(app: FastAPI) -> None:
    """``GET /viewer/`` and the websocket ``/viewer``, relayed to the viser port named by
    ``app.state.viewer_port`` (None: no viewer, the socket is closed with 1013)."""

    @app.get("/viewer/", include_in_schema=False)
    def viewer_page():
        page = client_page()
        if page is None or getattr(app.state, "viewer_port", None) is None:
            return JSONResponse({"detail": "this server runs without the 3-D viewer "
                                 "(flycore serve --no-viewer)", "field": None}, status_code=404)
        return FileResponse(page, media_type="text/html")

    @app.websocket("/viewer")
    async def viewer_socket(browser: WebSocket):
        import websockets.asyncio.client as wsc

        port = getattr(app.state, "viewer_port", None)
        if port is None:
            await browser.close(code=1013)  # try again later: no viewer in this server
            return
        key = getattr(app.state, "viewer_key", None)
        try:
            upstream = await wsc.connect(f"ws://127.0.0.1:{port}",
                                         subprotocols=browser.scope.get("subprotocols") or None,
                                         additional_headers={RELAY_HEADER: key} if key else None,
                                         max_size=MAX_MESSAGE, compression=None)
        except OSError:
            await browser.close(code=1011)
            return
        await browser.accept(subprotocol=upstream.subprotocol)
        up = asyncio.create_task(_to_viser(browser, upstream))
        down = asyncio.create_task(_to_browser(upstream, browser))
        try:
            await asyncio.wait({up, down}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in (up, down):
                task.cancel()
            await upstream.close()
            with contextlib.suppress(RuntimeError, WebSocketDisconnect):
                await browser.close()  # (the browser may have gone first)


async def _to_viser(browser: WebSocket, upstream) -> None:
    with contextlib.suppress(WebSocketDisconnect):
        while True:
            message = await browser.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            await upstream.send(data if data is not None else message.get("text", ""))


async def _to_browser(upstream, browser: WebSocket) -> None:
    import websockets.exceptions

    with contextlib.suppress(websockets.exceptions.ConnectionClosed, WebSocketDisconnect,
                             RuntimeError):
        async for message in upstream:
            if isinstance(message, bytes):
                await browser.send_bytes(message)
            else:
                await browser.send_text(message)
