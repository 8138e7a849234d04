"""report.html (snake_avoid.report_html) opened in a real headless browser: Debian's chromium,
driven through Selenium and the system's chromedriver (`.ci/run` installs both with apt-get;
without them these tests fail, they never skip). The page loads without console errors, has a
summary row per designer, shows every image, names the obstacle and link of a failure, stays
within its size bound, and escapes what it shows."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By

from snake_avoid import report_html
from snake_avoid.evaluation import (
    ANIMATION_FRAMES,
    ANIMATION_SIZE,
    ANIMATIONS,
    Episode,
    choose_animated,
    evaluate,
    write_animation,
)
from snake_avoid.scenarios import Scenario, draw_set

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
INSTALL = "apt-get update && apt-get install -y chromium chromium-driver (as .ci/run does)"
POLICIES = ["no_switch", "handtuned", "ppo"]
#: The page's bound at default settings (five designers, ANIMATIONS episodes each).
MAX_HTML_BYTES = 10_000_000


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path, list[Scenario]]:
    """A small evaluation at default settings (animations included): cheap designers, an 8-link
    robot, six scenes of two or three obstacles, which the nominal gait fails."""
    out = tmp_path_factory.mktemp("html")
    scenarios = draw_set("dense", 6, 11, {"count": [2, 3]})
    report = evaluate(POLICIES, scenarios, out, verbose=False, env_overrides={"n": 8})
    return report, out, scenarios


@pytest.fixture(scope="module")
def browser() -> Iterator[webdriver.Chrome]:
    """Headless chromium through the system chromedriver (never Selenium Manager, which would
    download one), recording the console and the DevTools network events."""
    assert CHROMIUM.is_file(), f"no {CHROMIUM}: {INSTALL}"
    assert CHROMEDRIVER.is_file(), f"no {CHROMEDRIVER}: {INSTALL}"
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1280,1400",
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def open_page(driver: webdriver.Chrome, path: Path) -> tuple[list[dict[str, Any]], list[list[Any]], list[str]]:
    """Load `path`; (the console's SEVERE entries, [complete, naturalWidth, alt] of every image,
    the URL of every request but the page's own; data URIs count as requests too)."""
    driver.get_log("browser")  # drop what an earlier page logged
    driver.get_log("performance")
    driver.get(path.resolve().as_uri())
    images = driver.execute_script(
        "return Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.getAttribute('alt')])"
    )
    severe = [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]
    events = [json.loads(entry["message"])["message"] for entry in driver.get_log("performance")]
    urls = [m["params"]["request"]["url"] for m in events if m["method"] == "Network.requestWillBeSent"]
    return severe, images, [u for u in urls if u != path.resolve().as_uri()]


def gifs(out: Path) -> list[Path]:
    return sorted((out / report_html.ANIMATIONS_DIR).glob("*.gif"))


def test_the_page_loads_without_console_errors_with_a_row_per_designer_and_every_image_shown(
    browser: webdriver.Chrome, evaluated: tuple[dict[str, Any], Path, list[Scenario]], tmp_path: Path
) -> None:
    _, out, _ = evaluated
    severe, images, requests = open_page(browser, out / "report.html")
    assert severe == []
    rows = browser.find_elements(By.CSS_SELECTOR, "#summary tbody tr")
    assert [r.get_attribute("data-policy") for r in rows] == POLICIES
    assert all(r.text.startswith(name) for r, name in zip(rows, POLICIES, strict=True))
    # Two plots and every animation, each decoded by the browser.
    assert len(images) == 2 + len(gifs(out)) and len(gifs(out)) >= len(POLICIES)
    assert [alt for _, _, alt in images[:2]] == ["trajectories.png", "success_vs_size.png"]
    assert all(complete and width > 0 for complete, width, _ in images), images
    # Self-contained: nothing fetched but its own data URIs (one per image), no script.
    assert requests and all(u.startswith("data:image/") for u in requests)
    text = (out / "report.html").read_text()
    assert "<script" not in text and "http:" not in text and "https:" not in text
    for table in ("by-family", "by-count", "by-walls", "failures", "paired"):
        assert browser.find_elements(By.CSS_SELECTOR, f"#{table} tbody tr"), table
    assert len(browser.find_elements(By.CSS_SELECTOR, "#paired tbody tr")) == 3
    shot = tmp_path / "report.png"
    assert browser.save_screenshot(str(shot))
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and Image.open(shot).size[0] >= 1000


def test_the_checks_see_a_broken_page(browser: webdriver.Chrome, tmp_path: Path) -> None:
    """The same checks on a page with a missing image: the console has its error, the image no
    width, a file beside it is a request (so the test above would fail on such a page)."""
    page = tmp_path / "broken.html"
    Image.new("RGB", (4, 4)).save(tmp_path / "beside.png")
    page.write_text(
        '<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head>'
        '<body><img src="no.png" alt="x"><img src="beside.png" alt="y">'
    )
    severe, images, requests = open_page(browser, page)
    assert severe and images == [[True, 0, "x"], [True, 4, "y"]]
    assert requests == [(tmp_path / "no.png").as_uri(), (tmp_path / "beside.png").as_uri()]


def test_every_designer_has_animated_episodes_and_a_failure_names_its_obstacle_and_link(
    browser: webdriver.Chrome, evaluated: tuple[dict[str, Any], Path, list[Scenario]]
) -> None:
    report, out, scenarios = evaluated
    browser.get((out / "report.html").resolve().as_uri())
    failures_shown = 0
    for name in POLICIES:
        shown = [r for r in report["episodes"][name] if report_html.animation_path(out, name, r["scenario"]).is_file()]
        assert 1 <= len(shown) <= ANIMATIONS
        if any(not r["success"] for r in report["episodes"][name]):
            assert any(not r["success"] for r in shown), f"{name}: its failures come first"
        for r in shown:
            gif = Image.open(report_html.animation_path(out, name, r["scenario"]))
            assert gif.size == ANIMATION_SIZE and 2 <= gif.n_frames <= ANIMATION_FRAMES
            caption = browser.find_element(By.ID, f"anim-{report_html.slug(name)}-{r['scenario']}").text
            if r["success"]:
                assert "passed" in caption
                continue
            failures_shown += 1
            target = r["failed_obstacle"]
            where = target.replace("_", " ") if isinstance(target, str) else f"obstacle {target} ("
            assert r["failure"] in caption and where in caption and f"link {r['failed_link']}" in caption, caption
            if isinstance(target, int):  # the obstacle's shape and place, from the scenario
                o = scenarios[r["scenario"]].obstacles[target]
                assert f"x = {o.x:.2f}, y = {o.y:.2f} m" in caption
            gif.seek(gif.n_frames - 1)  # the held last frame is framed in red
            corner = np.asarray(gif.convert("RGB"))[0, 0]
            assert corner[0] > 150 and corner[1] < 80, corner
    assert failures_shown >= 2


def test_the_page_stays_within_its_size_bound(
    tmp_path: Path, evaluated: tuple[dict[str, Any], Path, list[Scenario]]
) -> None:
    report, out, _ = evaluated
    size = (out / "report.html").stat().st_size
    assert size <= MAX_HTML_BYTES
    # The bound at default settings: a GIF holds at most ANIMATION_FRAMES frames whatever the
    # episode's length, so the longest episode (400 steps, SnakeAvoid-v1's limit) costs no more
    # than the budget of one of 5 x ANIMATIONS animations, base64 included, beside the plots.
    largest = Image.open(max(gifs(out), key=lambda g: g.stat().st_size))
    frames = []
    for k in range(largest.n_frames):
        largest.seek(k)
        frames.append(np.asarray(largest.convert("RGB")))
    long_episode = [frames[k % len(frames)] for k in range(400)]
    write_animation(tmp_path / "long.gif", long_episode, 50.0, failed=True)
    assert Image.open(tmp_path / "long.gif").n_frames == ANIMATION_FRAMES
    plots = sum((out / p).stat().st_size for p in report_html.PLOTS)
    budget = (MAX_HTML_BYTES * 3 / 4 - 4 * plots) / (5 * ANIMATIONS)  # the plots of a four-family set
    assert (tmp_path / "long.gif").stat().st_size <= budget


def test_what_the_page_shows_is_escaped(evaluated: tuple[dict[str, Any], Path, list[Scenario]], tmp_path: Path) -> None:
    report, out, _ = evaluated
    evil = 'ppo:<img src=x onerror="alert(1)">&'
    text = json.dumps(report).replace('"ppo"', json.dumps(evil))
    renamed = json.loads(text)
    assert evil in renamed["policies"]
    shutil.copytree(out, tmp_path / "out")
    page = report_html.render(renamed, tmp_path / "out")
    assert "<img src=x" not in page and "&lt;img src=x onerror=&quot;alert(1)&quot;&gt;&amp;" in page


def test_failures_come_first_in_the_choice_of_animated_episodes(
    evaluated: tuple[dict[str, Any], Path, list[Scenario]],
) -> None:
    report, _, _ = evaluated
    episodes = [Episode(**r) for r in report["episodes"]["no_switch"]]
    failed = [e.scenario for e in episodes if not e.success]
    passed = [e.scenario for e in episodes if e.success]
    chosen = choose_animated(episodes, 3)
    assert len(chosen) == 3 and len(set(chosen) & set(failed)) == min(len(failed), 3 - min(1, len(passed)))
    assert choose_animated(episodes, 0) == [] and choose_animated(episodes, 1)[0] in failed
    assert sorted(choose_animated(episodes, 100)) == list(range(len(episodes)))
