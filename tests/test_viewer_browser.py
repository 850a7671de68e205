"""The viewer in a real headless Chromium (Debian's `chromium`, driven by Playwright):
a live `flycore serve` in a subprocess on free loopback ports, one browser page on its
viewer. A missing browser is an error, never a skip (`.ci/run` installs it).

Screenshots go to the test's tmp folder; with FLYCORE_UPDATE_SCREENSHOTS=1 the viewer's
also to docs/screenshots/viewer.png (the README's picture).
"""

from __future__ import annotations

import contextlib
import io
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ROOT = Path(__file__).resolve().parent.parent
SLOW = 120_000  # ms: software WebGL on two shared cores is slow to answer a click


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(predicate, timeout: float, what: str, every: float = 0.5):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@contextlib.contextmanager
def _serving(data: Path, preset: str, env: dict | None = None):
    """`flycore serve PRESET` on free loopback ports until the block ends."""
    port, viewer_port = _free_port(), _free_port()
    log = open(data / "serve.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "flycore", "serve", preset, "--port", str(port),
         "--viewer-port", str(viewer_port), "--data-dir", str(data)],
        stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})})
    api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120,
                       headers={"Authorization": f"Bearer {env['FLYCORE_TOKEN']}"}
                       if env else None)

    def up():
        try:
            return api.get("/health").status_code == 200
        except httpx.TransportError:
            assert proc.poll() is None, (data / "serve.log").read_text()
            return False

    try:
        _wait(up, 240, "the server")
        banner = (data / "serve.log").read_text()
        viewer = banner.split("viewer ")[1].split()[0]
        yield {"api": api, "viewer": viewer, "data": data, "port": port,
               "viewer_port": viewer_port}
    finally:
        proc.terminate()
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
        api.close()
        log.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with _serving(tmp_path_factory.mktemp("data"), "tunnel") as running:
        yield running


@pytest.fixture(scope="module")
def browser():
    assert CHROMIUM.exists(), (
        f"{CHROMIUM} is missing: apt-get install -y chromium (browser tests must run)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def page(server, browser):
    pg = browser.new_page(viewport={"width": 1400, "height": 900})
    pg.set_default_timeout(SLOW)
    pg.goto(server["viewer"])
    pg.wait_for_selector("canvas")
    pg.get_by_text("scenario tunnel").wait_for()  # the first snapshot has been drawn
    close = pg.locator(".mantine-Notification-closeButton")  # "software WebGL" notice
    if close.count():
        close.first.click()
    yield pg
    pg.close()


def _shot(pg, locator=None) -> np.ndarray:
    from PIL import Image

    raw = (locator or pg).screenshot()
    return np.asarray(Image.open(io.BytesIO(raw)).convert("RGB"), dtype=np.int16)


def _status_time(pg) -> float:
    text = pg.get_by_text("t = ", exact=False).first.inner_text()
    return float(text.split("t = ")[1].split()[0])


def _row(pg, label: str):
    """The GUI row of the input labelled `label` (viser: label → its input's id)."""
    target = pg.locator("label", has_text=label).first.get_attribute("for")
    return pg.locator(f"[id='{target}']").locator("xpath=ancestor::div[3]")


def _slider_value(pg, label: str) -> float:
    target = pg.locator("label", has_text=label).first.get_attribute("for")
    return float(pg.locator(f"[id='{target}'] [role=slider]").get_attribute("aria-valuenow"))


def test_viewer_shows_scene_panel_plots_and_eye_that_change_as_it_runs(server, page,
                                                                          tmp_path):
    api = server["api"]
    assert page.get_by_role("tab", name="Controller").is_visible()
    assert page.locator(".uplot").count() == 4  # rates, velocities, altitude, modes
    eye = page.locator("img:not([src^='data:image/svg'])").first  # not the logo
    eye.wait_for()
    assert "Mercator" in page.inner_text("body")
    api.post("/sim/start").raise_for_status()
    # a second of flight down the tunnel, so the plots have a history for the picture
    _wait(lambda: api.get("/state").json()["t"] > 1.0, 240, "the session to run")
    t0 = _wait(lambda: _status_time(page) > 0.01 and _status_time(page), 60, "status")
    page.evaluate("document.querySelectorAll('*').forEach(e => { e.scrollTop = 0; })")
    before, plot_before, eye_src = _shot(page), _shot(page, page.locator(".uplot").first), \
        eye.get_attribute("src")
    _wait(lambda: api.get("/state").json()["t"] > t0 + 0.1, 120, "more simulated time")
    time.sleep(2)
    after, plot_after = _shot(page), _shot(page, page.locator(".uplot").first)
    t1 = _status_time(page)
    print(f"status t {t0:.3f} → {t1:.3f} s")
    assert t1 > t0 + 0.05
    assert np.abs(plot_after - plot_before).max() > 50, "the plot did not scroll"
    assert eye.get_attribute("src") != eye_src, "the eye image was not updated"
    changed = np.mean(np.abs(after - before).sum(axis=2) > 30)
    print(f"{changed:.1%} of the pixels changed")
    assert changed > 0.01
    from PIL import Image

    Image.fromarray(before.astype(np.uint8)).save(tmp_path / "viewer.png")
    Image.fromarray(after.astype(np.uint8)).save(tmp_path / "viewer_later.png")
    if os.environ.get("FLYCORE_UPDATE_SCREENSHOTS") == "1":  # the README's picture
        out = ROOT / "docs" / "screenshots" / "viewer.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(before.astype(np.uint8)).save(out)


def test_gust_button_adds_a_gust_the_api_sees(server, page):
    api = server["api"]
    api.delete("/gusts")
    page.get_by_role("tab", name="Perturb").click()
    page.get_by_role("button", name="Lateral gust").click()
    gusts = _wait(lambda: api.get("/gusts").json(), 60, "the gust in GET /gusts")
    assert len(gusts) == 1
    g = gusts[0]["gust"]
    state = api.get("/state").json()
    yaw = state["attitude"]["yaw"]
    left = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    # the default amplitude 0.3 m/s, to the fly's left (its heading at the click)
    print("gust", g)
    assert g["kind"] == "one_minus_cosine" and g["shape"] == "bump"
    assert np.dot(g["velocity"], left) == pytest.approx(0.3, abs=0.02)
    assert g["start"] <= state["t"]


def test_gain_set_through_the_api_moves_the_slider_and_back(server, page, browser):
    api = server["api"]
    page.get_by_role("tab", name="Controller").click()
    page.get_by_text("gain_pitch", exact=True).wait_for()
    loaded = api.get("/gains").json()["angular_rate"]["gain_pitch"]
    new = round(loaded * 1.5, 6)
    api.patch("/gains", json={"angular_rate": {"gain_pitch": new}}).raise_for_status()
    _wait(lambda: abs(_slider_value(page, "gain_pitch") - new) < 1e-9, 60,
          "the slider to follow PATCH /gains")
    # and a value typed into the viewer reaches GET /gains
    field = _row(page, "gain_pitch").locator("input[type=text]")
    field.fill(str(loaded))
    field.press("Enter")
    _wait(lambda: abs(api.get("/gains").json()["angular_rate"]["gain_pitch"] - loaded)
          < 1e-9, 60, "GET /gains to show the viewer's value")
    # a second browser sees the same state
    other = browser.new_page(viewport={"width": 1000, "height": 700})
    other.set_default_timeout(SLOW)
    other.goto(server["viewer"])
    other.get_by_text("scenario tunnel").wait_for()
    other.get_by_role("tab", name="Controller").click()
    other.get_by_text("gain_pitch", exact=True).wait_for()
    assert abs(_slider_value(other, "gain_pitch") - loaded) < 1e-9
    other.close()


def _finished_run(api, duration: float) -> str:
    run = api.post("/runs", json={"preset": "hover", "duration": duration}).json()
    done = _wait(lambda: api.get(f"/runs/{run['id']}").json()["status"] in
                 ("done", "diverged", "failed"), 300, "the headless run")
    assert done
    assert api.get(f"/runs/{run['id']}").json()["status"] == "done"
    return run["id"]


def test_a_finished_run_opens_in_replay_and_the_timeline_moves_it(server, page):
    api = server["api"]
    run_id = _finished_run(api, 0.05)
    page.get_by_role("tab", name="Replay").click()
    page.get_by_role("button", name="Refresh list").click()
    time.sleep(1)
    _row(page, "Recording").locator("input").first.click()
    page.get_by_role("option", name=run_id).click()
    page.get_by_role("button", name="Open").click()
    page.get_by_text(f"Replay of {run_id}", exact=False).wait_for()
    field = _row(page, "Time (s)").locator("input[type=text]")
    field.fill("0.04")
    field.press("Enter")
    _wait(lambda: abs(_status_time(page) - 0.04) < 1e-3, 60, "the replay cursor at 0.04 s")
    field.fill("0.01")
    field.press("Enter")
    _wait(lambda: abs(_status_time(page) - 0.01) < 1e-3, 60, "the replay cursor at 0.01 s")
    page.get_by_role("button", name="Back to live").click()
    page.get_by_text("scenario tunnel").wait_for()


def test_exported_viser_file_plays_in_the_static_client(server, browser, page, tmp_path):
    api = server["api"]
    api.post("/sim/pause")  # leave the CPU to the browser's software WebGL
    page.close()  # (the last test) the live viewer's rendering would starve the player
    run_id = _finished_run(api, 0.04)
    r = api.get(f"/runs/{run_id}/export.viser", params={"speed": 0.02, "fps": 30})
    r.raise_for_status()
    assert len(r.content) > 1000
    (tmp_path / "run.viser").write_bytes(r.content)
    pg = browser.new_page(viewport={"width": 640, "height": 480})
    pg.set_default_timeout(SLOW)
    base = f"http://127.0.0.1:{server['port']}"
    pg.goto(f"{base}/replay/?playbackPath={base}/runs/{run_id}/export.viser")
    pg.wait_for_selector("canvas")
    pg.get_by_text("Software WebGL").wait_for()  # the client has started rendering
    clock = pg.locator("input[class*='NumberInput']").first  # the player's time box

    def playing() -> bool:  # the file is loaded once the player's clock runs
        before = clock.input_value()
        time.sleep(0.5)
        return clock.input_value() != before

    _wait(playing, 120, "the static client playing the file")

    def still_at(t: float) -> np.ndarray:
        """Seek the player to t s (which pauses it) and wait for a steady picture; seek
        again if it does not settle (under load a seek can land while the player still
        runs, seen once in CI)."""
        for _ in range(3):
            clock.fill(f"{t}")
            clock.press("Enter")
            _wait(lambda: abs(float(clock.input_value()) - t) < 1e-3, 60,
                  f"the player at {t} s")
            prev = None
            for _ in range(20):
                time.sleep(1.0)
                cur = _shot(pg)[:-50]  # without the player's bar (its time box changes)
                if prev is not None and (np.abs(cur - prev).sum(axis=2) > 30).mean() < 1e-4:
                    return cur
                prev = cur
        raise AssertionError("the static client's picture never settled")

    # 0.04 s of flight at 0.02× plays in 2 s; a 200 Hz wingbeat beats 4 times a second of
    # playback, so 0.1 s later (the time box's step) the wings are 0.4 of a beat on, near
    # the other end of their stroke.
    a, b = still_at(0.5), still_at(0.6)
    from PIL import Image

    Image.fromarray(a.astype(np.uint8)).save(tmp_path / "static_client_a.png")
    Image.fromarray(b.astype(np.uint8)).save(tmp_path / "static_client_b.png")
    d = np.abs(b - a).sum(axis=2) > 30
    h, w = d.shape
    box = np.zeros_like(d)  # the fly sits at the middle: the export's camera looks at it
    box[h // 2 - 80:h // 2 + 80, w // 2 - 100:w // 2 + 100] = True
    print(f"static client: {d[box].mean():.2%} of the pixels around the fly changed, "
          f"{d[~box].mean():.3%} elsewhere")
    assert d[box].mean() > 0.005, "the fly did not move in the static client"
    # the change is the fly's (its wings and force arrow), not the whole picture's
    assert d[box].mean() > 10 * d[~box].mean()
    pg.close()


def test_live_recording_and_unknown_runs_export(server):
    api = server["api"]
    r = api.get("/recording/export.viser", params={"speed": 1.0, "fps": 10})
    assert r.status_code == 200 and len(r.content) > 1000
    assert r.headers["content-disposition"].endswith('recording.viser"')
    missing = api.get("/runs/no-such-run/export.viser")
    assert missing.status_code == 404 and missing.json()["field"] == "run_id"
    assert api.get("/runs/x/export.viser", params={"speed": 0}).status_code == 422


def test_front_page_embeds_the_viewer(server, browser):
    pg = browser.new_page(viewport={"width": 1300, "height": 900})
    pg.set_default_timeout(SLOW)
    pg.goto(f"http://127.0.0.1:{server['port']}/")
    frame = pg.frame_locator("iframe#viewer")
    frame.get_by_text("scenario tunnel").wait_for()  # the viewer, live, inside the page
    assert frame.get_by_role("tab", name="Controller").count() == 1
    pg.close()


def test_with_a_token_the_viewer_is_reached_only_through_the_api(tmp_path, browser):
    """FLYCORE_TOKEN set: viser is not advertised, the front page embeds the relay at
    /viewer/ (server/viewer_proxy.py), the login link opens it, and without the token the
    relay's page and websocket are refused."""
    with _serving(tmp_path, "hover", {"FLYCORE_TOKEN": "class-demo-token"}) as running:
        base = f"http://127.0.0.1:{running['port']}"
        assert running["viewer"] == f"{base}/viewer/"
        assert running["api"].get("/viewer").json() == {"port": None, "path": "/viewer/"}
        assert httpx.get(f"{base}/viewer/").status_code == 401
        stranger = browser.new_page()
        stranger.goto(f"{base}/viewer/")
        assert "access token" in stranger.content()
        stranger.close()
        pg = browser.new_page(viewport={"width": 1200, "height": 800})
        pg.set_default_timeout(SLOW)
        pg.goto(f"{base}/?token=class-demo-token")  # the printed login link
        frame = pg.frame_locator("iframe#viewer")
        frame.get_by_text("scenario hover").wait_for()  # viser's state, through the relay
        assert pg.locator("iframe#viewer").get_attribute("src") == f"{base}/viewer/"
        pg.screenshot(path=str(tmp_path / "front-with-token.png"))
        pg.close()
