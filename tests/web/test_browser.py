"""The live view in a real browser during a real simulated mission: headless Debian Chromium,
driven over WebDriver (Selenium and Debian's chromedriver), loads the page `pvswarm sim --web`
serves while five drones fly thirty waypoints, one is killed and one's camera blurs.

Checked as a person would see it: every drone on the map (`data-drone-id` markers), moving;
the killed one shown lost within 2 s of the kill; a rejected capture's thumbnail on click; at
the end the progress shown equals the sim's summary. Set PVSWARM_SCREENSHOTS=DIR to keep the
screenshots (the README's come from here).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service

from survey.camera import camera_preset
from survey.files import write_plan
from survey.planner import PlanSettings, plan_coverage
from survey.plant import plant_from_geojson
from survey.synth import fixed_tilt_plant
from tests.support import ProcessGroup, free_port

pytestmark = pytest.mark.slow

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--window-size=1400,900")
LOST_WITHIN_S = 2.0
POLL_S = 0.1

PAGE_STATE = """
const drones = [...document.querySelectorAll('svg [data-drone-id]')].map(g => ({
  id: g.dataset.droneId, x: g.dataset.x, y: g.dataset.y, link: g.dataset.link,
  lostAt: g.dataset.lostAt ? Number(g.dataset.lostAt) : null}));
return {drones, link: document.getElementById('link').dataset.state,
        progress: {...document.getElementById('progress').dataset},
        rejections: document.querySelectorAll('#layer-rejections [data-capture-id]').length};
"""


@pytest.fixture
def browser(tmp_path: Path) -> Iterator[webdriver.Chrome]:
    if not (os.access(CHROMIUM, os.X_OK) and os.access(CHROMEDRIVER, os.X_OK)):
        pytest.skip("needs Debian's chromium and chromium-driver (tests/system-deps.sh "
                    "installs them as root)")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={tempfile.mkdtemp(dir=tmp_path)}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(options=options,
                              service=Service(executable_path=CHROMEDRIVER, port=free_port()))
    try:
        yield driver
    finally:
        driver.quit()


def api_state(base: str) -> dict[str, Any] | None:
    try:
        with urllib.request.urlopen(f"{base}/api/state", timeout=2) as answer:
            doc: dict[str, Any] = json.load(answer)
            return doc
    except (urllib.error.URLError, ConnectionError, TimeoutError):
        return None


def keep_screenshot(browser: webdriver.Chrome, tmp_path: Path, name: str) -> None:
    browser.save_screenshot(str(tmp_path / name))
    keep = os.environ.get("PVSWARM_SCREENSHOTS")
    if keep:
        shutil.copy(tmp_path / name, Path(keep) / name)


def test_the_page_shows_a_simulated_mission_with_a_loss(
        procs: ProcessGroup, browser: webdriver.Chrome, tmp_path: Path) -> None:
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    log = (tmp_path / "sim.log").open("wb")
    sim = procs.pvswarm("--log-format", "json", "sim", "--drones", "5", "--waypoints", "30",
                        "--kill", "2@0.4", "--blur", "3@0.3", "--json", "--out",
                        str(tmp_path / "out"), "--web", f"127.0.0.1:{port}", stderr=log)
    deadline = time.monotonic() + 90
    while (doc := api_state(base)) is None or len(doc["drones"]) < 5:
        assert sim.poll() is None and time.monotonic() < deadline, "the sim did not serve"
        time.sleep(POLL_S)
    browser.get(f"{base}/")
    while browser.execute_script(PAGE_STATE)["link"] != "live":  # the first snapshot is in
        assert time.monotonic() < deadline, "the page never went live"
        time.sleep(POLL_S)

    api_positions: dict[str, set[tuple[float, float]]] = {}
    page_positions: dict[str, set[tuple[str, str]]] = {}
    lost_in_api = lost_on_page = None
    kill_at: float | None = None
    markers: set[int] = set()
    deadline = time.monotonic() + 240
    while lost_on_page is None or lost_in_api is None:
        assert sim.poll() is None and time.monotonic() < deadline, "no loss seen"
        doc = api_state(base)
        if doc is not None:
            assert [d["id"] for d in doc["drones"]] == ["1", "2", "3", "4", "5"]
            for d in doc["drones"]:
                api_positions.setdefault(d["id"], set()).add((d["lat"], d["lon"]))
            two = doc["drones"][1]
            if two["state"] == "lost":
                lost_in_api = two
            kill_at = next((e["at"] for e in doc["events"] if e["kind"] == "fault"
                            and e["text"].startswith("kill 2")), kill_at)
        page = browser.execute_script(PAGE_STATE)
        markers.add(len(page["drones"]))
        for d in page["drones"]:
            page_positions.setdefault(d["id"], set()).add((d["x"], d["y"]))
            if d["id"] == "2" and d["link"] == "lost":
                lost_on_page = d
        time.sleep(POLL_S)

    assert markers == {5}
    assert browser.page_source.count('data-drone-id="') == 5
    assert all(len(p) > 3 for p in api_positions.values()), "positions did not change"
    assert all(len(page_positions[d]) > 3 for d in ("1", "3", "4", "5"))
    assert kill_at is not None
    assert 0.0 <= lost_on_page["lostAt"] - kill_at <= LOST_WITHIN_S
    keep_screenshot(browser, tmp_path, "live-view.png")

    while not browser.execute_script(PAGE_STATE)["rejections"]:
        assert sim.poll() is None and time.monotonic() < deadline, "no rejection shown"
        time.sleep(POLL_S)
    marker = browser.find_element("css selector", "#layer-rejections [data-capture-id]")
    browser.execute_script(  # a click on the marker itself, even under a drone's
        "arguments[0].dispatchEvent(new MouseEvent('click', {bubbles: true}))", marker)
    image = browser.find_element("css selector", "#detail img")
    deadline = time.monotonic() + 10
    while not browser.execute_script("return arguments[0].naturalWidth", image):
        assert time.monotonic() < deadline, "the thumbnail did not load"
        time.sleep(POLL_S)
    assert "blur" in browser.find_element("id", "detail").text
    keep_screenshot(browser, tmp_path, "live-view-rejection.png")

    stdout, _ = sim.communicate(timeout=300)
    assert sim.returncode == 0, (tmp_path / "sim.log").read_text()[-3000:]
    summary = json.loads(stdout)
    deadline = time.monotonic() + 10
    while (page := browser.execute_script(PAGE_STATE))["link"] != "ended":
        assert time.monotonic() < deadline, "the page never heard the end"
        time.sleep(POLL_S)
    progress = page["progress"]
    assert int(progress["inspected"]) == summary["waypoints_inspected"] == 30
    assert int(progress["total"]) == summary["waypoints_total"]
    assert int(progress["failed"]) == summary["waypoints_failed"]
    assert page["rejections"] == summary["captures_rejected"]


def test_the_page_draws_a_plan_keeps_its_token_and_reconnects_to_a_restarted_watch(
        procs: ProcessGroup, browser: webdriver.Chrome, tmp_path: Path) -> None:
    (tmp_path / "fleet.key").write_text("0123456789abcdef0123456789abcdef")
    (tmp_path / "fleet.key").chmod(0o600)
    config = tmp_path / "operator.toml"
    config.write_text('fleet_id = "plant"\nfleet_secret_file = "fleet.key"\n[swarmlink]\n'
                      f'connect = ["tcp/127.0.0.1:{free_port()}"]\n')  # no drone answers
    port = free_port()
    plan = plan_coverage(plant_from_geojson(fixed_tilt_plant()), camera_preset("thermal-640"),
                         PlanSettings(gsd_m=0.03))
    write_plan(tmp_path / "plan.geojson", plan)

    def watch(*extra: str) -> tuple[subprocess.Popen[bytes], str]:
        proc = procs.pvswarm("--log-format", "json", "mission", "watch", "--config",
                             str(config), "--http", f"127.0.0.1:{port}", *extra,
                             stderr=subprocess.DEVNULL)
        assert proc.stdout is not None
        return proc, proc.stdout.readline().decode().split(": ", 1)[1].strip()

    def link_state(want: str, within_s: float) -> None:
        deadline = time.monotonic() + within_s
        while browser.find_element("id", "link").get_attribute("data-state") != want:
            assert time.monotonic() < deadline, f"the page never showed {want}"
            time.sleep(POLL_S)

    first, url = watch("--require-token", "--plan", str(tmp_path / "plan.geojson"))
    assert "?token=" in url
    browser.get(url)
    link_state("live", 15)
    assert "token" not in browser.current_url  # kept in a cookie, not in the address bar
    drawn = browser.execute_script(
        "return [document.querySelectorAll('#layer-tables [data-table-id]').length,"
        " document.querySelectorAll('#layer-passes [data-pass-id]').length]")
    assert drawn == [len(plan.targets), len(plan.passes)]
    keep_screenshot(browser, tmp_path, "live-view-plan.png")
    procs.kill(first)
    link_state("reconnecting", 10)
    watch()
    link_state("live", 15)
