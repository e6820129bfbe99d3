"""The design page in a real browser: ``edrm app`` on a free port, driven in headless Chromium by Playwright.

Chromium is the system's (Debian's ``chromium`` package at /usr/bin/chromium; ``.ci/run`` installs it). Without
it the test is skipped with the reason. Playwright's CSS locators pierce the page's (open) shadow roots, so
what the test reads is what the page renders. It saves a screenshot, and records the time from a gain change
to the updated plots (``EDRM_APP_RESULTS``: also write screenshot and timings to that folder).
"""

from __future__ import annotations

import json
import os
import re
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import edrm
from edrm.app._page import METRIC_ROWS
from edrm.cli import app as cli
from edrm.config import scenario_from_toml

CHROMIUM = Path("/usr/bin/chromium")
#: Chromium's flags for a closed network and a root user (no sandbox), no first-run or background traffic.
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
]  # fmt: skip

playwright_api = pytest.importorskip(
    "playwright.sync_api", reason="playwright is not installed (pip install playwright)"
)

if not CHROMIUM.is_file():
    pytest.skip(
        f"no browser: Chromium not found at {CHROMIUM} (Debian: apt-get install chromium chromium-driver; .ci/run "
        "installs it)",
        allow_module_level=True,
    )

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def app_url():
    """``edrm app paper --port 0`` in a subprocess: the address it prints."""
    script = Path(sys.executable).with_name("edrm")
    launcher = [str(script)] if script.is_file() else [sys.executable, "-c", "from edrm.cli import main; main()"]
    process = subprocess.Popen(
        [*launcher, "app", "paper", "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    lines: list[str] = []
    url = None
    deadline = time.monotonic() + 120
    assert process.stdout is not None
    while url is None and time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            break
        lines.append(line)
        found = re.search(r"at (http://127\.0\.0\.1:\d+/)", line)
        url = found.group(1) if found else None
    if url is None:
        process.kill()
        pytest.fail("edrm app printed no address:\n" + "".join(lines))
    yield url, process
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail("edrm app did not stop on Ctrl-C")
    output = "".join(lines) + (process.stdout.read() or "")
    assert "Traceback" not in output, output  # a refused value is a message in the page, never a traceback
    assert process.returncode == 0, output


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


def _results_folder(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("EDRM_APP_RESULTS", tmp_path))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _page_metrics(page) -> dict[str, float]:
    """The metrics table as rendered: the exact value of each row (``data-value``), after checking its text."""
    found = {}
    for key, _, _, scale in METRIC_ROWS:
        cell = page.locator(f'tr[data-key="{key}"] td.value')
        if cell.count() == 0:
            continue
        exact = float(cell.get_attribute("data-value"))
        assert cell.inner_text().strip() == f"{exact * scale:.6g}"  # the plain text a reader sees
        found[key] = exact
    return found


def _metrics_of(scenario) -> dict[str, float]:
    metrics = edrm.simulate(scenario).metrics()
    return {key: getattr(metrics, key) for key, _, _, _ in METRIC_ROWS if getattr(metrics, key) is not None}


#: In the page: note the time of the next Enter key, then of the first frame after the status shows run ``n``
#: (the status and the plots arrive in one patch, so that frame draws the updated plots).
_TIME_NEXT_RUN = """n => {
    if (!window.edrmListening) {
        const noteEnter = e => { if (e.key === "Enter") window.edrmEnterAt = performance.now(); };
        document.addEventListener("keydown", noteEnter, true);
        window.edrmListening = true;
    }
    const holder = root => {
        if (root.querySelector("[data-run]")) return root;
        for (const element of root.querySelectorAll("*")) {
            const found = element.shadowRoot && holder(element.shadowRoot);
            if (found) return found;
        }
        return null;
    };
    const root = holder(document);
    window.edrmTimedRun = null;
    const tick = () => {
        const status = root.querySelector("[data-run]");
        if (status && status.getAttribute("data-run") === String(n)) {
            requestAnimationFrame(() => { window.edrmTimedRun = performance.now(); });
        } else {
            requestAnimationFrame(tick);
        }
    };
    tick();
}"""


def _run_number(page) -> int:
    return int(page.locator("[data-run]").get_attribute("data-run"))


def _wait_for_run(page, number: int) -> None:
    page.wait_for_selector(f'[data-run="{number}"]', timeout=60_000)
    # two animation frames: the plots the same patch updated are drawn
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


def _enter(page, label: str, text: str) -> None:
    """Type into the field labelled ``label`` as a user does: select all, type, Enter."""
    field = page.get_by_label(label, exact=True)
    field.click()
    field.press("Control+A")
    field.type(text)
    field.press("Enter")


def _source_data(page, name: str, column: str) -> list[float]:
    """A column of the Bokeh data source ``name`` as the browser holds it (what the plot draws)."""
    return page.evaluate(
        """([name, column]) => {
            const doc = window.Bokeh.documents[0];
            const data = doc.get_model_by_name(name).data;
            const values = data instanceof Map ? data.get(column) : data[column];
            return Array.from(values, v => (v === null || Number.isNaN(v) ? null : v));
        }""",
        [name, column],
    )


def test_design_page_in_chromium(app_url, browser, tmp_path):
    url, process = app_url
    results = _results_folder(tmp_path)
    page = browser.new_page(viewport={"width": 1500, "height": 1150}, accept_downloads=True)
    requests: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    page.goto(url)
    _wait_for_run(page, 1)

    # the page starts with the paper's run: its metrics are those of edrm.simulate
    paper = edrm.scenarios.paper()
    assert _page_metrics(page) == _metrics_of(paper)

    # change a gain through the page's own field: mu, typed
    mu = "250, 6, 0.03"
    _enter(page, "mu (p + 2 per axis; rows by ';')", mu)
    _wait_for_run(page, 2)
    changed = paper.with_({"controller.gains.mu": [250.0, 6.0, 0.03]})
    shown = _page_metrics(page)
    assert shown == _metrics_of(changed)
    # the plots: the error curve the browser holds is the run's (every k-th sample, in mm)
    result = edrm.simulate(changed)
    plotted = np.array([np.nan if v is None else v for v in _source_data(page, "edrm-error-source", "error_mm")])
    stride = int(np.ceil(result.t.size / 4000))
    expected = np.linalg.norm(result.task_error[::stride], axis=1) * 1e3
    np.testing.assert_allclose(plotted[expected > 0], expected[expected > 0], rtol=1e-12)
    # the live analysis shows the eigenvalues of Lambda - Psi mu for the new gains
    eigenvalues = edrm.analyze(changed)[0].eigenvalues
    analysis_text = page.locator(".edrm-analysis").first.inner_text()
    slowest = min(eigenvalues, key=abs)
    assert f"{slowest.real:.4g}" in analysis_text

    # an invalid value: the config's message next to the field, the run unchanged
    _enter(page, "control rate (Hz)", "-5")
    message = page.locator('[data-error-for="simulation.control_rate"]')
    message.wait_for(timeout=30_000)
    assert "simulation.control_rate: -5 is not allowed; Input should be greater than 0" in message.inner_text()
    assert _run_number(page) == 2 and _page_metrics(page) == shown
    # ... and the page keeps serving: a valid value clears the message and runs
    _enter(page, "control rate (Hz)", "1000")
    _wait_for_run(page, 3)
    assert page.locator('[data-error-for="simulation.control_rate"]').count() == 0

    # download the settings: the TOML loads and reproduces the page's metrics
    with page.expect_download(timeout=30_000) as download_info:
        page.get_by_role("button", name="Download scenario TOML").click()
    toml_path = results / "downloaded.toml"
    download_info.value.save_as(toml_path)
    downloaded = scenario_from_toml(toml_path.read_text(), source=str(toml_path))
    assert downloaded.controller.gains.mu == [250.0, 6.0, 0.03]
    assert _metrics_of(downloaded) == _page_metrics(page) == shown
    run = CliRunner().invoke(cli, ["run", str(toml_path), "--out", str(tmp_path / "run")])  # as a user runs it
    assert run.exit_code == 0, run.output
    written = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert {key: written[key] for key in shown} == shown

    # the quick Monte Carlo: its summary is that of edrm.monte_carlo on the same plants
    page.get_by_role("button", name="Run a quick Monte Carlo").click()
    page.wait_for_selector('[data-monte-carlo="200"]', timeout=120_000)
    study = edrm.monte_carlo(changed, trials=200, seed=0, workers=1)
    median = np.median(study.metric("rms_task_error_m")[study.status == "ok"]) * 1e3
    assert f"median {median:.4g} mm" in page.locator("[data-monte-carlo]").inner_text()
    page.locator("img").last.wait_for(timeout=30_000)  # the box plots

    # responsiveness: from the Enter key on a gain to the first frame drawn after the page's update, five times,
    # timed inside the browser (performance.now) so that the test's own polling does not count
    timings = []
    for first in (240.0, 260.0, 236.465, 300.0, 250.0):
        field = page.get_by_label("mu (p + 2 per axis; rows by ';')", exact=True)
        field.fill(f"{first:g}, 6, 0.03")
        page.evaluate(_TIME_NEXT_RUN, _run_number(page) + 1)
        field.press("Enter")
        page.wait_for_function("() => window.edrmTimedRun !== null", timeout=60_000)
        timings.append(page.evaluate("() => (window.edrmTimedRun - window.edrmEnterAt) / 1000"))
        assert _page_metrics(page) == _metrics_of(paper.with_({"controller.gains.mu": [first, 6.0, 0.03]}))
    page.get_by_label("robot preset", exact=True).scroll_into_view_if_needed()  # the controls from their top
    page.screenshot(path=str(results / "app.png"), full_page=True)
    assert (results / "app.png").stat().st_size > 10_000

    # every script, style and call went to the app itself
    outside = [u for u in requests if not u.startswith((url, "blob:", "data:", url.replace("127.0.0.1", "localhost")))]
    assert outside == []

    report = {
        "scenario": "paper",
        "measured": "in the browser, from the Enter key on mu to the first frame after the updated plots arrived",
        "gain_change_to_plots_s": timings,
        "median_s": statistics.median(timings),
        "browser": page.context.browser.version,
    }
    (results / "app_timings.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"\ndesign page: gain change to updated plots, median {report['median_s'] * 1e3:.0f} ms over 5 changes")
    assert all(0 < t < 60 for t in timings)
    # another tab is another session: it starts from the scenario, whatever the first tab changed
    other = browser.new_page()
    other.goto(url)
    _wait_for_run(other, 1)
    assert _page_metrics(other) == _metrics_of(paper)
    other.close()
    page.close()
    assert process.poll() is None  # still serving
