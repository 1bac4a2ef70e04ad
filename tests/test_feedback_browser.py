"""The rating page in a real browser: headless Chromium (Debian's chromium + chromium-driver, which .ci/run
installs) driven by Selenium, against ``sbx-fast feedback`` in a fresh process (MuJoCo renders the trials offscreen
with OSMesa: it picks its GL backend when imported). The test watches the trial's video play, clicks rating
buttons and checks that the page moves on to the next trial with the best parameters so far.

``SBX_FAST_SCREENSHOT=docs/feedback_page.png`` saves the page's screenshot there (README's picture).
"""

from __future__ import annotations

import ctypes.util
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("flask")
pytest.importorskip("optuna")
pytest.importorskip("mujoco")
pytest.importorskip("imageio_ffmpeg")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")


def _require_browser() -> None:
    missing = [name for name, path in (("chromium", CHROMIUM), ("chromedriver", DRIVER)) if path is None]
    if ctypes.util.find_library("OSMesa") is None:
        missing.append("libOSMesa (libosmesa6)")
    if missing:
        reason = f"{', '.join(missing)} not installed (Debian: apt-get install chromium chromium-driver libosmesa6)"
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the browser test: {reason}")
        pytest.skip(reason)


@pytest.fixture
def server(tmp_path):
    _require_browser()
    env = {**os.environ, "MUJOCO_GL": "osmesa", "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-m", "sbx_fast", "feedback", "--port", "0", "--trial-seconds", "1.0", "--width", "320"]
    command += ["--height", "240", "--fps", "20", "--log-folder", str(tmp_path), "--study-name", "browser"]
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    deadline = time.monotonic() + 120
    try:
        for line in process.stdout:
            lines.append(line)
            found = re.search(r"open (http://\S+) in a browser", line)
            if found:
                yield found.group(1), process
                break
            assert time.monotonic() < deadline, "".join(lines)
        else:
            pytest.fail(f"sbx-fast feedback exited with {process.wait()}:\n{''.join(lines)}")
    finally:
        process.send_signal(signal.SIGINT)  # Ctrl-C: the command stops cleanly
        try:
            status = process.wait(timeout=30)
            output = "".join(lines) + process.stdout.read()
            assert status == 0 and "stopped after" in output, output
        finally:
            if process.poll() is None:
                process.kill()


def _browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--mute-audio",
                     "--autoplay-policy=no-user-gesture-required", "--window-size=1100,720"):  # fmt: skip
        options.add_argument(argument)
    return webdriver.Chrome(options=options, service=Service(DRIVER))  # Debian's driver: nothing is downloaded


def _video(driver):
    return driver.execute_script(
        "const v = document.getElementById('video');"
        "return {ready: v.readyState, time: v.currentTime, paused: v.paused, error: v.error && v.error.code,"
        " src: v.currentSrc, width: v.videoWidth, frames: v.getVideoPlaybackQuality().totalVideoFrames};"
    )


def _wait(condition, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def _playing(driver, trial: int) -> None:
    """The video of ``trial`` has data and plays: its time moves and frames are shown (it loops: time wraps)."""
    first = _wait(lambda: (v := _video(driver))["ready"] >= 2 and v["src"].endswith(f"/video/{trial}") and v, 20, "video")
    assert first["error"] is None and first["width"] == 320
    moved = lambda v: v["time"] != first["time"] and v["frames"] >= first["frames"] + 5  # noqa: E731
    _wait(lambda: moved(_video(driver)), 10, "the video's currentTime and frames to advance")
    assert not _video(driver)["paused"]


def test_rating_page_in_headless_chromium(server):
    from selenium.webdriver.common.by import By

    url, _ = server
    driver = _browser()
    try:
        driver.get(url)
        text = lambda element_id: driver.find_element(By.ID, element_id).text  # noqa: E731
        assert text("trial") == "0" and text("rated") == "0" and text("best-trial") == "-" and text("population") == "10"
        _playing(driver, 0)
        shown = {row.find_element(By.TAG_NAME, "th").text for row in driver.find_elements(By.CSS_SELECTOR, "#params tr")}
        assert shown == {"dx_len", "dz_clear", "dz_pen", "omega_swing", "omega_stance"}
        driver.find_element(By.ID, "rate-p2").click()  # +2: ends trial 0
        _wait(lambda: text("trial") == "1", 30, "the next trial")
        assert text("rated") == "1" and text("best-trial") == "0" and text("best-rating") == "2"
        assert len(driver.find_elements(By.CSS_SELECTOR, "#best-params tr")) == 5
        assert len(driver.find_elements(By.CSS_SELECTOR, "#ratings rect")) == 1
        _playing(driver, 1)
        driver.find_element(By.ID, "rate-m1").click()  # -1: trial 0 stays the best
        _wait(lambda: text("trial") == "2", 30, "the trial after")
        assert text("rated") == "2" and text("best-trial") == "0" and text("best-rating") == "2"
        _playing(driver, 2)
        if os.environ.get("SBX_FAST_SCREENSHOT"):
            driver.save_screenshot(os.environ["SBX_FAST_SCREENSHOT"])
        driver.refresh()  # the server keeps the run: a reload shows the same trial
        assert text("trial") == "2" and text("rated") == "2"
    finally:
        driver.quit()
