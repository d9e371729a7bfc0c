"""The notebooks in a real browser: headless Chromium (Debian's, driven by Playwright).

- the report that `workbench report` writes renders with every network request refused, and
  opened as a file (no module scripts run there) says how to view it;
- the workbench app served by `marimo run` re-runs a stage when its plugin dropdown changes,
  and shows a stage's clear error in that stage's section.

Without Chromium these tests are skipped, saying why; with WORKBENCH_REQUIRE_BROWSER=1 (set by
.ci/run, which installs Chromium) a missing Chromium is a failure. Screenshots go to
$WORKBENCH_TEST_ARTIFACTS (default: the test's temporary folder); with WORKBENCH_UPDATE_DOCS=1
they also replace docs/report.png and docs/workbench.png.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
from scenes import write_scene

from workbench.errors import DataFileError
from workbench.framework.plugins import PluginManager
from workbench.io import read_json

if TYPE_CHECKING:  # imported where used: without Playwright only these tests fail
    from playwright.sync_api import Browser, BrowserContext, Locator, Page, Route

REPO = Path(__file__).resolve().parent.parent
SCENE = REPO / "sample_data" / "push_pick_push"
FIXTURE_PLUGINS = REPO / "tests" / "fixtures" / "plugins"
CHROMIUM = Path(os.environ.get("WORKBENCH_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEWPORT = {"width": 1200, "height": 900}
BIN = Path(sys.executable).parent
REPORT_FIGURES = 11  # calibration 4, tracking 3, segments 2, bundle 2 (see test_notebooks.py)
APP_TIMEOUT_S = 240
SERVER_START_S = 60


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def _serving(command: list[str], url: str, log: Path, **options: Any) -> Iterator[None]:
    """Run a server `command` (output to `log`) until `url` answers; stop it afterwards."""
    with log.open("w") as output:
        server = subprocess.Popen(command, stdout=output, stderr=subprocess.STDOUT, **options)
    try:
        deadline = time.monotonic() + SERVER_START_S
        while True:
            assert server.poll() is None, f"server ended:\n{log.read_text()}"
            assert time.monotonic() < deadline, f"{url} did not answer:\n{log.read_text()}"
            try:
                with urllib.request.urlopen(url, timeout=2):
                    break
            except OSError:
                time.sleep(0.25)
        yield
    finally:
        server.terminate()
        server.wait(timeout=30)


def _screenshot(page: Page, name: str, tmp_path: Path, docs: bool = False) -> Path:
    """Save a screenshot as a test artifact (`docs`: also in docs/ if WORKBENCH_UPDATE_DOCS=1)."""
    folder = Path(os.environ.get("WORKBENCH_TEST_ARTIFACTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    page.screenshot(path=path)
    if docs and os.environ.get("WORKBENCH_UPDATE_DOCS") == "1":
        shutil.copy(path, REPO / "docs" / name)
    return path


@pytest.fixture
def server_environment(tmp_path: Path) -> dict[str, str]:
    """Headless, temporary files under tmp_path, no bytecode beside the notebooks."""
    environment = {**os.environ, "TMPDIR": str(tmp_path), "PYTHONDONTWRITEBYTECODE": "1"}
    environment.pop("DISPLAY", None)
    return environment


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    """Debian's Chromium, headless; missing, it skips the test, or fails it where it is required."""
    from playwright.sync_api import sync_playwright

    if not CHROMIUM.is_file():
        missing = f"{CHROMIUM} not found: apt-get install chromium (or set WORKBENCH_CHROMIUM)"
        if os.environ.get("WORKBENCH_REQUIRE_BROWSER") == "1":
            pytest.fail(missing)
        pytest.skip(missing)
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


class LocalOnly:
    """A browser context that lets requests to one local origin through and refuses the rest."""

    def __init__(self, browser: Browser, origin: str) -> None:
        self.origin = origin
        self.refused: list[str] = []
        self.context: BrowserContext = browser.new_context(viewport=VIEWPORT)
        self.context.route("**/*", self._route)

    def _route(self, route: Route) -> None:
        url = route.request.url
        if url.startswith((f"{self.origin}/", "data:", "blob:")):
            route.continue_()
        else:
            self.refused.append(url)
            route.abort("internetdisconnected")


@pytest.fixture
def report_folder(run_dir: Path, tmp_path: Path, server_environment: dict[str, str]) -> Path:
    """`workbench report RUN` on a copy of the run: the report folder."""
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    result = subprocess.run(
        [str(BIN / "workbench"), "report", str(run)],
        env=server_environment,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    folder = run / "report"
    assert (folder / "index.html").is_file() and (folder / "assets").is_dir()
    return folder


@pytest.fixture
def report_server(report_folder: Path, tmp_path: Path) -> Iterator[str]:
    """The report folder served as docs/notebooks.md says."""
    port = _free_port()
    command = [sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"]
    url = f"http://127.0.0.1:{port}"
    with _serving([*command, "--directory", str(report_folder)], f"{url}/", tmp_path / "http.log"):
        yield url


def test_report_opened_as_a_file_says_how_to_view_it(
    browser: Browser, report_folder: Path, tmp_path: Path
):
    """A double click opens the page from file://, where browsers load no module scripts: the
    page's static HTML says to serve the folder instead of staying blank."""
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.goto((report_folder / "index.html").as_uri())
    note = page.get_by_text(f"python -m http.server --directory {report_folder}")
    assert note.is_visible()
    assert page.get_by_role("link", name="http://localhost:8000/").is_visible()
    _screenshot(page, "report-file.png", tmp_path)
    context.close()


def test_report_renders_its_figures_and_metrics_without_network(
    browser: Browser, report_server: str, tmp_path: Path
):
    guard = LocalOnly(browser, report_server)
    page = guard.context.new_page()
    page.goto(f"{report_server}/")
    figures = page.locator("img[alt^='figure:']")
    figures.nth(REPORT_FIGURES - 1).wait_for(timeout=60_000)
    sizes = figures.evaluate_all(
        "images => images.map(i => [i.alt, i.naturalWidth, i.getBoundingClientRect().width])"
    )
    assert len(sizes) >= REPORT_FIGURES
    for alt, natural_width, shown_width in sizes:
        assert natural_width > 0 and shown_width > 0, alt
    metrics = page.locator("table", has=page.locator("th", has_text="tolerance"))
    row = metrics.locator("tr", has_text="calibration leave-one-out RMS (mm)")
    assert row.is_visible()
    assert "pass" in row.inner_text()
    assert metrics.locator("tr", has_text="calibration cam0 reprojection RMS (px)").is_visible()
    assert page.get_by_text("Not in this run").is_visible()
    assert "planner" in page.get_by_text("Not in this run").inner_text()
    _screenshot(page, "report.png", tmp_path, docs=True)
    assert guard.refused == []  # nothing beyond the local server was even asked for
    guard.context.close()


@contextlib.contextmanager
def _workbench_served(
    tmp_path: Path, environment: dict[str, str], scene: Path, *options: str
) -> Iterator[tuple[str, Path]]:
    """`marimo run notebooks/pipeline.py` on `scene` with the notebook's `options`; its URL and
    output folder."""
    port, out = _free_port(), tmp_path / "out"
    notebook = ["run", str(REPO / "notebooks" / "pipeline.py"), "--headless", "--no-token"]
    arguments = ["--", "--scene", str(scene), "--out", str(out), *options]
    command = [str(BIN / "marimo"), *notebook, "--port", str(port), *arguments]
    url = f"http://127.0.0.1:{port}"
    log = tmp_path / "marimo.log"
    with _serving(command, f"{url}/", log, cwd=tmp_path, env=environment):
        yield url, out


@pytest.fixture
def workbench_app(tmp_path: Path, server_environment: dict[str, str]) -> Iterator[tuple[str, Path]]:
    """`marimo run notebooks/pipeline.py` on push_pick_push; its URL and output folder."""
    with _workbench_served(tmp_path, server_environment, SCENE) as served:
        yield served


def _latest_segmenter(out: Path, expected: str, timeout_s: float = 60) -> str:
    """The segmenter out/latest/run.json records, polled until it is `expected` or time is up."""
    deadline, name = time.monotonic() + timeout_s, ""
    while name != expected and time.monotonic() < deadline:
        time.sleep(0.5)
        with contextlib.suppress(DataFileError):  # latest/ is being rewritten
            name = read_json(out / "latest" / "run.json")["stages"]["segmenter"]["name"]
    return name


def test_served_workbench_reruns_the_segmenter_chosen_in_its_dropdown(
    browser: Browser, workbench_app: tuple[str, Path], tmp_path: Path
):
    url, out = workbench_app
    described = PluginManager.discover().implementations("segmenter")
    guard = LocalOnly(browser, url)
    page = guard.context.new_page()
    page.goto(f"{url}/")
    page.get_by_role("heading", name="The run").wait_for(timeout=APP_TIMEOUT_S * 1000)
    segments = page.locator("img[alt^='figure: segments 3D']")
    drawn_before = segments.get_attribute("src")
    picker = page.locator("marimo-dropdown[data-label*='segmenter plugin'] select")
    assert picker.input_value() == "hough-plane"
    assert page.get_by_text(described["hough-plane"].description).is_visible()
    _screenshot(page, "workbench.png", tmp_path, docs=True)

    picker.select_option("velocity-breaks")
    page.get_by_text(described["velocity-breaks"].description).wait_for(timeout=60_000)
    assert page.get_by_text(described["hough-plane"].description).count() == 0
    page.wait_for_function(
        "before => document.querySelector(\"img[alt^='figure: segments 3D']\")"
        "?.getAttribute('src') !== before",
        arg=drawn_before,
        timeout=60_000,
    )
    assert _latest_segmenter(out, "velocity-breaks") == "velocity-breaks"
    page.get_by_role("heading", name="4. Segmentation").scroll_into_view_if_needed()
    _screenshot(page, "workbench-velocity-breaks.png", tmp_path)
    assert guard.refused == []
    guard.context.close()


@pytest.fixture
def centre_tracker_app(
    tmp_path: Path, server_environment: dict[str, str]
) -> Iterator[tuple[str, Path]]:
    """The workbench app on the tiny scene with the tracker of docs/plugins.md's example (the
    fixture plugin centre_tracker, pip-installed on PYTHONPATH) picked: every marker at the
    image centre, which poses nothing."""
    site, source = tmp_path / "site", tmp_path / "centre_tracker"
    shutil.copytree(FIXTURE_PLUGINS / "centre_tracker", source)
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation"]
    subprocess.run(
        [*pip, "--target", str(site), str(source)], check=True, capture_output=True, cwd=tmp_path
    )
    paths = [str(site), *filter(None, [os.environ.get("PYTHONPATH")])]
    environment = {**server_environment, "PYTHONPATH": os.pathsep.join(paths)}
    scene = write_scene(tmp_path / "scene")
    with _workbench_served(tmp_path, environment, scene, "--tracker", "centre") as served:
        yield served


def test_served_workbench_shows_a_stage_error_in_its_section(
    browser: Browser, centre_tracker_app: tuple[str, Path], tmp_path: Path
):
    """The plugin example's tracker, whose markers all lie at one pixel: its clear error shows
    in red in the tracking section, and the stages that need tracks say they did not run."""
    url, _ = centre_tracker_app
    guard = LocalOnly(browser, url)
    page = guard.context.new_page()
    page.goto(f"{url}/")
    page.get_by_role("heading", name="The run").wait_for(timeout=APP_TIMEOUT_S * 1000)
    tracking = _section(page, "1. Tracking", "2. Calibration")
    failure = tracking.locator("marimo-callout-output[data-kind*='danger']")
    assert failure.count() == 1  # the callout's text is in its shadow root: found by text
    message = failure.get_by_text("is at one pixel in every frame")
    assert message.is_visible()
    text = message.inner_text()
    assert "Tracking failed:" in text and "tracker 'centre', demonstration 'demo1'" in text
    assert "check the tracker's output" in text
    assert "every marker at the image centre" in tracking.inner_text()  # the plugin's line
    reconstruction = _section(page, "3. Reconstruction", "4. Segmentation")
    assert "reconstructor not run: no tracker" in reconstruction.inner_text()
    _screenshot(page, "workbench-stage-error.png", tmp_path)
    assert guard.refused == []
    guard.context.close()


def _section(page: Page, heading: str, next_heading: str) -> Locator:
    """The outermost element holding the stage heading `heading` but not the next one."""
    holding = page.locator("div", has=page.get_by_role("heading", name=heading))
    return holding.filter(has_not=page.get_by_role("heading", name=next_heading)).first
