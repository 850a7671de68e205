"""A websocket client that speaks viser's protocol as its browser client does (for the
security tests): msgpack messages out; zstd-compressed batches of them in, each batch
prefixed by its uncompressed and compressed lengths (viser/infra/_infra.py,
viser/client/src/WebsocketMessages). It finds GUI controls by label and sets them."""

from __future__ import annotations

import time

import msgspec
import viser
import zstandard
from viser import _messages as vm
from websockets.sync.client import connect


class ViserClient:
    def __init__(self, url: str, origin: str | None = None, headers: dict | None = None):
        hdrs = dict(headers or {})
        if origin is not None:
            hdrs["Origin"] = origin
        self.ws = connect(url, subprotocols=[f"viser-v{viser.__version__}"],
                          additional_headers=hdrs, max_size=None, open_timeout=60)
        self._unzip = zstandard.ZstdDecompressor()
        self.uuids: dict[str, str] = {}
        self.notifications: list[tuple[str, str]] = []
        self.messages = 0
        # viser counts a client as connected once its camera reports in
        self.send(vm.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 1.0), fov=1.0, near=0.01,
            far=100.0, image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0),
            up_direction=(0.0, 0.0, 1.0)))

    def send(self, message) -> None:
        self.ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))

    def pump(self, seconds: float, until=None) -> None:
        """Read batches for `seconds` (or until `until()` holds), noting GUI controls by
        label and notifications."""
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            try:
                raw = self.ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            n = int.from_bytes(raw[:8], "little")
            c = int.from_bytes(raw[8:16], "little")
            batch = msgspec.msgpack.decode(self._unzip.decompress(raw[16:16 + c],
                                                                  max_output_size=n))
            for m in batch["messages"]:
                self.messages += 1
                props = m.get("props")
                if not isinstance(props, dict):
                    continue
                if "label" in props and "uuid" in m:
                    self.uuids[props["label"]] = m["uuid"]
                if "body" in props and "title" in props:
                    self.notifications.append((props["title"], props["body"]))

    def set(self, label: str, value) -> None:
        self.send(vm.GuiUpdateMessage(uuid=self.uuids[label], updates={"value": value}))

    def click(self, label: str) -> None:
        self.set(label, True)

    def close(self) -> None:
        self.ws.close()
