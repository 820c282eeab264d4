"""The live control page in a real headless browser (the system's Chromium, Selenium)."""

from __future__ import annotations

import json
import shutil
import threading
import time
import urllib.request

import numpy as np
import pytest
from live_model import live_model

from fpca_robot.live.synth import LiveSynth
from fpca_robot.live.web import ControlPage

MODEL, ROBOT = live_model()


def _synth() -> LiveSynth:
    idx = [ROBOT.index(n) for n in MODEL.joint_names]
    lo, hi = ROBOT.position_limits()
    return LiveSynth(MODEL, lo[idx], hi[idx], ROBOT.velocity_limits()[idx])


def _loop(synth: LiveSynth, done: threading.Event) -> threading.Thread:
    """Cycles at 125 Hz of walk time on the wall clock (the streamer's calls to goal)."""

    def run() -> None:
        t0 = time.monotonic()
        while not done.is_set():
            synth.goal(time.monotonic() - t0)
            time.sleep(0.008)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_page_serves_state_and_refuses_bad_commands() -> None:
    synth = _synth()
    page = ControlPage(synth).start()
    try:
        assert page.url.startswith("http://127.0.0.1:")
        body = urllib.request.urlopen(page.url, timeout=10).read().decode()
        assert body.count('type="range"') == MODEL.n_components + 1  # and the cadence
        assert all(name in body for name in MODEL.clip_names)
        req = urllib.request.Request(page.url + "command", data=b"coef=1,2,3", method="POST")
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(req, timeout=30)
        assert err.value.code == 400 and "3 coefficients" in json.loads(err.value.read())["error"]
        req = urllib.request.Request(page.url + "command", data=b"clip=clip_002", method="POST")
        assert json.loads(urllib.request.urlopen(req, timeout=30).read())["ok"]
        synth.goal(0.5)
        state = json.loads(urllib.request.urlopen(page.url + "state", timeout=10).read())
        assert np.allclose(state["target"], MODEL.scores[2])
        assert state["commands"] == 1
    finally:
        page.close()


def _browser():  # type: ignore[no-untyped-def]
    """Headless system Chromium under Selenium (skips where there is none)."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    if chromium is None or driver_path is None:
        pytest.skip("no system Chromium and chromedriver (apt install chromium "
                    "chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    try:
        browser = webdriver.Chrome(service=Service(driver_path), options=options)
    except Exception as exc:  # the browser could not start here
        pytest.skip(f"headless Chromium does not start: {exc}")
    return browser


def test_a_slider_moved_in_the_browser_changes_the_coefficients() -> None:
    browser = _browser()
    synth = _synth()
    page = ControlPage(synth).start()
    done = threading.Event()
    loop = _loop(synth, done)
    try:
        browser.set_page_load_timeout(30)
        browser.get(page.url)
        slider = browser.find_element("id", "a0")
        assert float(slider.get_attribute("max")) == pytest.approx(3 * MODEL.stddevs[0],
                                                                  rel=1e-4)
        # Move the slider with the keyboard, as a person would: each arrow is one step.
        from selenium.webdriver.common.keys import Keys

        slider.click()
        before = float(slider.get_attribute("value"))
        for _ in range(20):
            slider.send_keys(Keys.ARROW_RIGHT)
        browser.execute_script("arguments[0].dispatchEvent(new Event('change'))", slider)
        moved = float(slider.get_attribute("value"))
        assert moved > before
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not any(
                r["source"] == "web" and not r["refused"] for r in synth.records):
            time.sleep(0.05)
        applied = [r for r in synth.records if r["source"] == "web" and not r["refused"]]
        assert applied, "the loop never applied the page's coefficients"
        assert applied[-1]["coef"][0] == pytest.approx(moved, rel=1e-3)
        # The page shows the loop's state.
        deadline = time.monotonic() + 10
        text = ""
        while time.monotonic() < deadline and "rate" not in text:
            text = browser.find_element("id", "state").text
            time.sleep(0.1)
        assert "limit margin" in text
    finally:
        done.set()
        loop.join(timeout=5)
        browser.quit()
        page.close()


def _wait(what, timeout: float = 30.0):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = what()
        if value:
            return value
        time.sleep(0.1)
    return what()


_PIXELS = """const img = document.getElementById('view');
if (!img.complete || img.naturalWidth === 0) return null;
const c = document.createElement('canvas');
c.width = img.naturalWidth; c.height = img.naturalHeight;
c.getContext('2d').drawImage(img, 0, 0);
return c.toDataURL('image/png');"""


def test_the_start_button_starts_the_loop_and_the_view_follows_the_robot() -> None:
    from fpca_robot.live.view import RobotView, commanded_pose

    browser = _browser()
    synth = _synth()
    view = RobotView(ROBOT.scene_path, ROBOT.joint_names, commanded_pose(synth, ROBOT),
                     hz=5.0).start()
    page = ControlPage(synth, view=view).start()
    done = threading.Event()

    def session() -> None:  # as the CLI: wait for start, then the loop
        while not page.started.wait(0.1):
            if done.is_set():
                return
        t0 = time.monotonic()
        while not done.is_set():
            synth.goal(time.monotonic() - t0)
            time.sleep(0.008)

    thread = threading.Thread(target=session, daemon=True)
    thread.start()
    try:
        browser.set_page_load_timeout(30)
        browser.get(page.url)
        state = browser.find_element("id", "state")
        assert _wait(lambda: "waiting for start" in state.text, 10)
        time.sleep(0.5)
        assert synth.last_goal is None and not page.started.is_set()  # nothing moves yet
        browser.find_element("id", "start").click()
        assert _wait(lambda: synth.last_goal is not None), "start did not start the loop"
        assert _wait(lambda: "walk time" in state.text, 10)
        assert browser.find_element("id", "start").get_attribute("disabled") is not None
        # The view: frames of the moving robot, each one another picture.
        first = _wait(lambda: browser.execute_script(_PIXELS), 60)
        if first is None:
            pytest.skip(f"no view of the robot here: {view.error or 'no frame in 60 s'}")
        u0 = synth.last_u
        later = _wait(lambda: (synth.last_u > u0 + 0.3 and
                               browser.execute_script(_PIXELS) not in (None, first))
                      and browser.execute_script(_PIXELS), 30)
        assert later and later != first, "the view did not change while the robot moved"
        assert view.frames >= 2 and view.error == ""
        info = browser.find_element("id", "viewinfo").text
        assert "frames" in info
    finally:
        done.set()
        thread.join(timeout=5)
        browser.quit()
        page.close()


def test_cli_live_web_waits_for_start(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import socket

    from fpca_robot.cli import main
    from fpca_robot.model.robot_file import save_robot_model

    model_path = tmp_path / "robot_model.npz"
    save_robot_model(MODEL, model_path)
    with socket.socket() as sock:  # a free port on the loopback
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    stats = tmp_path / "stats.json"
    result: list[int] = []
    argv = ["live", str(model_path), "--robot", "op3", "--mock", "--clock", "emulated",
            "--duration", "1", "--no-stdin", "--web", "--web-port", str(port),
            "--view-hz", "0", "--stats-json", str(stats)]
    thread = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}/"
    state = _wait(lambda: _get_json(url + "state"), 60)
    assert state and not state["started"] and not state["running"]
    time.sleep(0.5)
    assert not stats.exists() and thread.is_alive()  # waiting: the walk has not begun
    req = urllib.request.Request(url + "start", data=b"", method="POST")
    assert json.loads(urllib.request.urlopen(req, timeout=10).read())["ok"]
    thread.join(timeout=120)
    assert result == [0]
    data = json.loads(stats.read_text())
    assert data["stopped_reason"] == "duration" and data["cycles"] >= 125


def _get_json(url: str):  # type: ignore[no-untyped-def]
    try:
        return json.loads(urllib.request.urlopen(url, timeout=5).read())
    except OSError:
        return None


def test_the_view_says_why_there_is_no_picture(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from fpca_robot.live.view import RobotView, commanded_pose

    synth = _synth()
    view = RobotView(tmp_path / "missing.xml", ROBOT.joint_names,
                     commanded_pose(synth, ROBOT)).start()
    page = ControlPage(synth, view=view).start()
    try:
        assert _wait(lambda: view.error, 60), "the failed renderer was not reported"
        assert "no view" in view.error and "missing.xml" in view.error
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(page.url + "view.jpg", timeout=10)
        assert err.value.code == 503 and "missing.xml" in err.value.read().decode()
        state = json.loads(urllib.request.urlopen(page.url + "state", timeout=10).read())
        assert "missing.xml" in state["view_error"]
    finally:
        page.close()
    bare = ControlPage(synth).start()
    try:
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(bare.url + "view.jpg", timeout=10)
        assert err.value.code == 503 and b"no view of the robot" in err.value.read()
    finally:
        bare.close()
