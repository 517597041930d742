"""The browser page, driven by Playwright in Debian's headless Chromium (``.ci/run``
installs it): launch a run from the form, watch it complete, read the Pareto plot and the
front table, open the report, compare two runs. The screenshot is saved to
``reports/screenshots/``."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# Without the background-networking flags Chromium keeps dialling Google's hosts, which
# this closed network refuses.
ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SHOTS = ROOT / "reports" / "screenshots"


@pytest.fixture
def page():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        context = browser.new_context(viewport={"width": 1400, "height": 1000})
        pg = context.new_page()
        problems = []
        pg.on("pageerror", lambda e: problems.append(str(e)))
        pg.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
        yield pg
        browser.close()
        assert problems == [], problems


@pytest.mark.slow
def test_launch_watch_and_read_a_run_in_the_browser(server_factory, page):
    server = server_factory(workers=1).start()
    page.goto(server.url + "/")
    page.wait_for_selector("#problem option[value='younesian2009.toml']", state="attached")
    assert page.input_value("#problem") == "younesian2009.toml"
    assert page.input_value("#pop") == "100"  # the problem's [algorithm] defaults
    page.fill("#pop", "24")
    page.fill("#gen", "20")
    page.fill("#seed", "3")
    page.click("#launch-button")
    page.wait_for_url("**/#/run/*")
    run_id = page.url.rsplit("/", 1)[1]

    # live: the status reaches 'completed' without a reload; the plot follows the generations
    page.wait_for_function("document.querySelector('#run-status').textContent === 'running' || "
                           "document.querySelector('#run-status').textContent === 'completed'", timeout=60_000)
    page.wait_for_function("document.querySelector('#run-status').textContent === 'completed'", timeout=120_000)
    page.wait_for_function("document.querySelector('#front-plot').layout.title.text.endsWith('generation 20')")

    front = server.get(f"/api/runs/{run_id}/front").json()
    points = page.evaluate("document.querySelector('#front-plot').data[0].x.length")
    rows = page.locator("#front-table tbody tr").count()
    assert points == rows == front["size"] > 0
    assert page.locator("#front-table tr.chosen").count() == 1
    headers = page.locator("#front-table thead th").all_inner_texts()
    assert "c_p [N s/m]" in headers and "aw_max [m/s²]" in headers and "tau_rms_total_max [Pa]" in headers
    assert "knee point" in page.inner_text("#chosen")
    assert page.inner_text("#run-progress").startswith("generation 20/20, 480 evaluations")

    # the table sorts on a click
    page.click("#front-table thead th[data-col='aw_max']")
    shown = [float(t) for t in page.locator("#front-table tbody tr td:nth-child(5)").all_inner_texts()]
    assert shown == sorted(shown)
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "run-page.png"), full_page=True)

    # the report opens in a new tab (fetched with the token, if any, as one document)
    with page.context.expect_page() as popup:
        page.click("#report-link")
    report = popup.value
    report.wait_for_load_state()
    assert report.title().startswith("railmoo") and run_id in report.title()
    assert report.locator("img").count() > 0 and report.evaluate("[...document.images].every(i => i.naturalWidth > 0)")

    # a second run, then the compare view overlays both fronts
    r = server.post("/api/runs", json={"problem": "younesian2009.toml", "pop": 24, "gen": 20, "seed": 4})
    other = r.json()["id"]
    server.wait_for(lambda: server.get(f"/api/runs/{other}").json()["status"] == "completed", what="second run")
    page.goto(server.url + "/#/")
    page.wait_for_selector(f"#runs tr[data-id='{other}'][data-status='completed']")
    page.check(f"#runs tr[data-id='{run_id}'] input")
    page.check(f"#runs tr[data-id='{other}'] input")
    page.click("#compare-button")
    page.wait_for_function("document.querySelector('#compare-plot').data && "
                           "document.querySelector('#compare-plot').data.length === 2")
    sizes = page.evaluate("document.querySelector('#compare-plot').data.map(t => t.x.length)")
    assert all(s > 0 for s in sizes)
    page.screenshot(path=str(SHOTS / "compare.png"))
