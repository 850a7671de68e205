"""A viewer client that speaks viser's websocket protocol without a browser and mirrors
what it is sent (tests/viser_client.py is the request/response one of the security tests):
it keeps the scene and the GUI as the server sends them (node poses, controls with their labels and
values) and sends what a browser sends when a user clicks a button or picks an option.
So a test can read the pose the viewer draws and press its controls, as a user would.

The wire format (viser 1.x): each websocket message is an 8-byte inner length, an
8-byte compressed length, zstd of msgpack ``{"messages": [...], "timestampSec",
"binaryBufferLengths"}`` and the binary buffers; each message is a dict with its
``type``. A client message is msgpack of one such dict.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

POSE = {"SetPositionMessage": "position", "SetOrientationMessage": "wxyz"}


class ViserScene(threading.Thread):
    """Connect to the viewer websocket at `url` (the API's /viewer relay) and mirror its
    scene and GUI in a thread of its own."""

    def __init__(self, url: str, headers: dict | None = None):
        super().__init__(daemon=True)
        self.url, self.headers = url, headers
        self.nodes: dict[str, dict[str, np.ndarray]] = {}  # name → posed position, wxyz
        self.names: set[str] = set()  # every scene node there is
        self.gui: dict[str, dict[str, Any]] = {}  # uuid → {"type", "label", "value", ...}
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.connected = threading.Event()
        self.error: str | None = None
        self._ws = None

    # --- receiving -----------------------------------------------------------------
    def run(self) -> None:
        import viser
        from websockets.sync.client import connect

        try:
            with connect(self.url, subprotocols=[f"viser-v{viser.__version__}"],
                         additional_headers=self.headers, open_timeout=60,
                         max_size=None) as ws:
                self._ws = ws
                # viser counts a client as connected (its GUI events are delivered)
                # once the client has reported its camera, as a browser does at once.
                self._send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0, 0, 0],
                            "position": [9.0, -9.0, 5.0], "fov": 1.0, "near": 0.01,
                            "far": 1000.0, "image_height": 600, "image_width": 800,
                            "look_at": [0.0, 0, 0], "up_direction": [0.0, 0, 1]})
                self.connected.set()
                while not self.stop.is_set():
                    try:
                        raw = ws.recv(timeout=0.5)
                    except TimeoutError:
                        continue
                    if isinstance(raw, bytes):
                        self._receive(raw)
        except Exception as err:  # the test reports it
            self.error = repr(err)
            self.connected.set()

    def _receive(self, raw: bytes) -> None:
        import msgspec
        import zstandard

        inner_len = int.from_bytes(raw[:8], "little")
        comp_len = int.from_bytes(raw[8:16], "little")
        inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + comp_len],
                                                        max_output_size=inner_len)
        batch = msgspec.msgpack.decode(inner)
        with self.lock:
            for msg in batch["messages"]:
                self._apply(msg)

    def _apply(self, msg: dict) -> None:
        kind = msg["type"]
        if "name" in msg and "props" in msg and not kind.startswith("Gui"):
            self.names.add(msg["name"])  # a node created (frame, mesh, grid, …)
        if kind in POSE:
            node = self.nodes.setdefault(msg["name"], {"position": np.zeros(3),
                                                       "wxyz": np.array([1.0, 0, 0, 0])})
            node[POSE[kind]] = np.array(msg[POSE[kind]], dtype=float)
        elif kind == "RemoveSceneNodeMessage":
            self.nodes.pop(msg["name"], None)
            self.names.discard(msg["name"])
        elif kind.startswith("Gui") and "uuid" in msg and "props" in msg:
            props = msg["props"] if isinstance(msg["props"], dict) else {}
            self.gui[msg["uuid"]] = {"type": kind, "label": props.get("label"),
                                     "value": msg.get("value"), "props": props}
        elif kind == "GuiUpdateMessage" and msg["uuid"] in self.gui:
            entry = self.gui[msg["uuid"]]
            updates = msg["updates"]
            if "value" in updates:
                entry["value"] = updates["value"]
            entry["props"].update({k: v for k, v in updates.items() if k != "value"})
            entry["label"] = entry["props"].get("label", entry["label"])
        elif kind == "GuiRemoveMessage":
            self.gui.pop(msg["uuid"], None)

    # --- reading ---------------------------------------------------------------------
    def pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position, wxyz) of a scene node as last drawn."""
        with self.lock:
            node = self.nodes[name]
            return node["position"].copy(), node["wxyz"].copy()

    def control(self, label: str) -> tuple[str, dict]:
        """(uuid, entry) of the GUI control with this label (exactly one)."""
        with self.lock:
            found = [(u, dict(e)) for u, e in self.gui.items() if e["label"] == label]
        if len(found) != 1:
            raise KeyError(f"{len(found)} controls labelled {label!r}")
        return found[0]

    def wait_for(self, predicate, timeout: float = 60.0, what: str = "the viewer"):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                value = predicate()
            except KeyError:
                value = None
            if value:
                return value
            if self.error:
                raise AssertionError(f"viewer connection: {self.error}")
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    # --- sending (what a browser sends) --------------------------------------------------
    def set_value(self, label: str, value: Any) -> None:
        """Set a control's value as a user does (a button press is `True`)."""
        uuid, _ = self.control(label)
        self._send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})
        with self.lock:  # viser echoes a client's change to the others, not to it
            self.gui[uuid]["value"] = value

    def _send(self, message: dict) -> None:
        import msgspec

        self._ws.send(msgspec.msgpack.encode(message))

    def click(self, label: str) -> None:
        self.set_value(label, True)

    def close(self) -> None:
        self.stop.set()
        self.join(10)
