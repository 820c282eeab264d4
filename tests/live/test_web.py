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
        assert body.count('type="range"') == MODEL.n_components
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


def test_a_slider_moved_in_the_browser_changes_the_coefficients() -> None:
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
