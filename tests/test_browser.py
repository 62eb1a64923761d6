"""The classroom notebooks in a real browser: JupyterLab on localhost, driven by playwright with the
system chromium (``make test`` installs it as root). Opens 00_body_model and 10_explore_priors,
runs all cells through Lab's Run menu and checks that every cell finished without an error or a
warning box, that the figures, the widgets (and in 00 the 3D view) are there, and that moving a
slider in 10 changes the picture. Screenshots go to ``test-artifacts/`` (or
``$DEXAVATAR_TEST_ARTIFACTS``). Results go to a temporary ``$DEXAVATAR_RESULTS``, so the committed
results are not touched (10 then trains its tiny priors and shows its warning).

Skip or fail: without chromium or playwright the browser tests are skipped on a workstation, but
they **fail** where the browser is required: when ``$CI`` is set (to anything but empty, ``0``,
``false`` or ``no``), or when ``$DEXAVATAR_REQUIRE_BROWSER`` is ``1``, which ``make test`` sets when
it runs as root (its ``browser`` step installs chromium then, so a missing browser is a broken
setup, not a choice). A CI job therefore cannot pass with these tests silently skipped."""
from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dexavatar import paths

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = Path(os.environ.get("DEXAVATAR_TEST_ARTIFACTS", paths.REPO_ROOT / "test-artifacts"))


def browser_required(environ=os.environ) -> bool:
    """True where a missing browser must fail the tests (the module's docstring): ``$CI`` set, or
    ``$DEXAVATAR_REQUIRE_BROWSER=1`` (``make test`` as root)."""
    ci = environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")
    return ci or environ.get("DEXAVATAR_REQUIRE_BROWSER", "").strip() == "1"


def missing_browser(chromium=None, playwright=None) -> str | None:
    """Why the browser tests cannot run here (chromium or playwright missing), or None."""
    import importlib.util

    if chromium is None:
        return "chromium is not installed (apt-get install -y chromium)"
    if playwright is None and importlib.util.find_spec("playwright") is None:
        return "playwright is not installed (it is in environment.txt: make setup)"
    return None


def need_browser(chromium=CHROMIUM, environ=os.environ, playwright=None):
    """Skip, or fail where the browser is required, when the browser tests cannot run."""
    why = missing_browser(chromium, playwright)
    if why is None:
        return
    if browser_required(environ):
        pytest.fail(f"{why}; the browser test is required here (CI / make test as root), so this fails instead of skipping",
                    pytrace=False)
    pytest.skip(why)


def test_a_missing_browser_fails_in_ci_and_skips_elsewhere():
    with pytest.raises(pytest.fail.Exception):
        need_browser(None, {"CI": "true"})
    with pytest.raises(pytest.fail.Exception):
        need_browser(None, {"DEXAVATAR_REQUIRE_BROWSER": "1"})
    for env in ({}, {"CI": ""}, {"CI": "false"}, {"DEXAVATAR_REQUIRE_BROWSER": "0"}):
        with pytest.raises(pytest.skip.Exception):
            need_browser(None, env)
    need_browser("/usr/bin/chromium", {"CI": "1"}, playwright=True)  # everything there: runs


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    need_browser()
    tmp = tmp_path_factory.mktemp("lab")
    port, token = _free_port(), secrets.token_hex(16)
    env = dict(os.environ, DEXAVATAR_RESULTS=str(tmp / "results"), JUPYTER_CONFIG_DIR=str(tmp / "config"),
               JUPYTER_RUNTIME_DIR=str(tmp / "runtime"), JUPYTER_DATA_DIR=str(tmp / "data"),
               JUPYTERLAB_WORKSPACES_DIR=str(tmp / "workspaces"))
    cmd = [sys.executable, "-m", "jupyter", "lab", "--no-browser", f"--port={port}", "--ip=127.0.0.1",
           f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={paths.REPO_ROOT}",
           "--ServerApp.allow_root=True", "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
    # every cell in the DOM (Lab 4 renders only the visible ones by default), no news pop-up, no
    # autosave (the run's outputs must not land in the committed sources)
    settings = tmp / "config" / "lab" / "user-settings" / "@jupyterlab"
    for ext, name, value in (("notebook-extension", "tracker", {"windowingMode": "none"}),
                             ("apputils-extension", "notification", {"fetchNews": "false", "checkForUpdates": False}),
                             ("docmanager-extension", "plugin", {"autosave": False})):  # never write into notebooks/
        (settings / ext).mkdir(parents=True, exist_ok=True)
        (settings / ext / f"{name}.jupyterlab-settings").write_text(json.dumps(value))
    log = open(tmp / "lab.log", "w")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=paths.REPO_ROOT)
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            time.sleep(0.5)
    else:
        proc.terminate()
        pytest.fail("JupyterLab did not start: " + (tmp / "lab.log").read_text()[-2000:])
    yield f"http://127.0.0.1:{port}", token, tmp
    proc.terminate()
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
    log.close()


@pytest.fixture(scope="module")
def browser(lab):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run", "--disable-dev-shm-usage"])
        yield b
        b.close()


def _run_all(browser, lab, name: str, timeout_s: float = 420):
    url, token, tmp = lab
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = ctx.new_page()
    page.goto(f"{url}/lab/tree/notebooks/{name}.ipynb?token={token}&reset")
    page.wait_for_selector(".jp-NotebookPanel .jp-Cell", timeout=120_000)
    page.wait_for_selector(".jp-NotebookPanel .jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=120_000)
    page.wait_for_selector(".jp-StatusBar-TextItem:has-text('Idle')", timeout=120_000)  # kernel ready
    page.wait_for_timeout(3000)
    code = page.locator(".jp-NotebookPanel .jp-CodeCell")
    n = code.count()
    for _ in range(3):  # a click that lands before Lab is ready does nothing: retry
        page.locator(".jp-NotebookPanel .jp-Cell").first.click()
        page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
        page.locator(".lm-Menu-itemLabel", has_text="Run All Cells").first.click()
        started = time.time()
        while time.time() - started < 20 and not any(
                re.search(r"\[(\d+|\*)\]", t) for t in page.locator(".jp-NotebookPanel .jp-CodeCell .jp-InputArea-prompt").all_inner_texts()):
            time.sleep(1)
        if time.time() - started < 20:
            break
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        prompts = page.locator(".jp-NotebookPanel .jp-CodeCell .jp-InputArea-prompt").all_inner_texts()
        done = [p for p in prompts if re.fullmatch(r"\[\d+\]:", p.strip())]
        if n and len(done) == n:
            break
        time.sleep(2)
    else:
        page.screenshot(path=str(tmp / f"{name}_timeout.png"))
        pytest.fail(f"{name}: not every cell finished within {timeout_s} s")
    page.wait_for_timeout(1500)  # let widget views render
    return ctx, page, n


def _check(page, name: str, min_images: int):
    errors = page.locator(".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr']")
    assert errors.count() == 0, f"{name}: error / warning outputs: {errors.all_inner_texts()[:3]}"
    assert page.locator(".jp-RenderedImage img").count() >= min_images, f"{name}: figures missing"
    assert page.locator(".jupyter-widgets.widget-slider, .widget-slider").count() >= 1, f"{name}: no slider widget"
    assert page.locator(".dexavatar-panel img").count() >= 1, f"{name}: the widget panel has no picture"


def test_00_body_model_in_jupyterlab(browser, lab):
    ctx, page, n = _run_all(browser, lab, "00_body_model")
    try:
        _check(page, "00_body_model", min_images=6)
        page.wait_for_selector(".js-plotly-plot .gl-container, .js-plotly-plot canvas, .js-plotly-plot", timeout=30_000)
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.locator(".dexavatar-panel").first.scroll_into_view_if_needed()
        page.screenshot(path=str(ARTIFACTS / "browser_00_body_model.png"))
    finally:
        ctx.close()


def test_10_explore_priors_slider_changes_the_view(browser, lab):
    ctx, page, n = _run_all(browser, lab, "10_explore_priors")
    try:
        _check(page, "10_explore_priors", min_images=6)
        assert page.locator(".dexavatar-warning").count() == 1  # tiny priors here: the warning is shown
        panel = page.locator(".dexavatar-panel").first
        panel.scroll_into_view_if_needed()
        img = panel.locator("img").first
        before = img.get_attribute("src")
        handle = panel.locator(".noUi-handle").first
        handle.focus()
        for _ in range(8):
            handle.press("ArrowRight")
        handle.press("Enter")
        deadline = time.time() + 60
        while time.time() < deadline and img.get_attribute("src") == before:
            time.sleep(0.5)
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "browser_10_explore_priors.png"))
        assert img.get_attribute("src") != before, "moving the latent slider did not change the picture"
    finally:
        ctx.close()


def test_sources_were_not_modified_by_the_browser_runs():
    """Lab's autosave is off: the notebooks run in the browser keep their committed (output-free) sources."""
    import json as _json

    for name in ("00_body_model", "10_explore_priors"):
        nb = _json.loads(paths.notebook_path(name).read_text(encoding="utf-8"))
        assert all(not c.get("outputs") for c in nb["cells"] if c["cell_type"] == "code"), name
