"""The HTML report in a real headless browser: the clip table sorts and filters.

Chromium from the system's packages, driven by Selenium through the system's
chromedriver (nothing is downloaded). Skips with the reason when no browser can start.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from batch.batch_clips import write_broken, write_clips

from fpca_robot.batch.options import BatchOptions
from fpca_robot.batch.report_html import write_report
from fpca_robot.batch.robot_bundle import bundle_robot
from fpca_robot.batch.store import ResultStore
from fpca_robot.batch.task import run_clip

pytestmark = pytest.mark.timeout(180)

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    try:
        from selenium import webdriver
        from selenium.common.exceptions import WebDriverException
        from selenium.webdriver.chrome.service import Service
    except ImportError as exc:
        pytest.skip(f"selenium is not installed ({exc})")
    binary = next((shutil.which(b) for b in BROWSERS if shutil.which(b)), None)
    driver_path = shutil.which("chromedriver")
    if binary is None or driver_path is None:
        pytest.skip("no system Chromium and chromedriver (apt-get install chromium "
                    "chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1000"):
        options.add_argument(arg)
    try:
        driver = webdriver.Chrome(service=Service(driver_path), options=options)
    except WebDriverException as exc:
        pytest.skip(f"the browser {binary} does not start: {exc.msg}")
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("report")
    clips = write_clips(folder)
    broken = write_broken(folder, clips[0])
    bundle = bundle_robot("op3")
    db = folder / "results.sqlite"
    with ResultStore(db) as store:
        for path in [*clips, broken]:
            store.put(run_clip(str(path), path.read_bytes(), bundle,
                               BatchOptions(physics=False)))
    out = folder / "report.html"
    write_report(db, out)
    return out


def _column(driver: Any, heading: str) -> list[str]:
    from selenium.webdriver.common.by import By

    table = driver.find_element(By.ID, "clips")
    heads = [th.text for th in table.find_elements(By.CSS_SELECTOR, "thead th")]
    i = heads.index(heading) + 1
    cells = table.find_elements(By.CSS_SELECTOR, f"tbody tr td:nth-child({i})")
    return [c.text for c in cells if c.is_displayed()]


def _num(text: str) -> float:
    return float(text) if text else float("inf")


def test_table_sorts_and_filters(browser: Any, report: Path) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    browser.get(report.as_uri())
    shown = browser.find_element(By.ID, "shown")
    assert shown.text == "4 of 4 clips shown"
    head = browser.find_element(By.XPATH, "//table[@id='clips']//th[text()='duration [s]']")
    head.click()
    assert head.get_attribute("aria-sort") == "ascending"
    values = [_num(t) for t in _column(browser, "duration [s]")]
    assert values == sorted(values) and values[-1] == float("inf")  # the error row last
    head.click()
    assert head.get_attribute("aria-sort") == "descending"
    finite = [v for v in (_num(t) for t in _column(browser, "duration [s]")) if v != float("inf")]
    assert finite == sorted(finite, reverse=True) and len(finite) == 3

    box = browser.find_element(By.ID, "filter")
    box.send_keys("jog")
    assert shown.text == "1 of 4 clips shown"
    assert [Path(c).name for c in _column(browser, "clip")] == ["jog_000.bvh"]
    box.clear()
    box.send_keys("bvh")
    Select(browser.find_element(By.ID, "status")).select_by_value("error")
    assert shown.text == "1 of 4 clips shown"
    assert _column(browser, "status") == ["error"]
    assert "truncated" in _column(browser, "error")[0]
    Select(browser.find_element(By.ID, "status")).select_by_value("")
    assert shown.text == "4 of 4 clips shown"
    images = browser.find_elements(By.CSS_SELECTOR, ".hists img")
    assert images and all(browser.execute_script(
        "return arguments[0].complete && arguments[0].naturalWidth > 0", im) for im in images)
