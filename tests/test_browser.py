"""The classroom notebooks in a real browser: JupyterLab on localhost, driven by playwright with the
system chromium (``make test`` installs it as root). Opens 00_body_model, 05_fit_sign,
10_explore_priors and 11_fit_your_video as a lesson would on a fresh clone, runs all cells through
Lab's Run menu (each within its classroom budget: 05 in 5 minutes, the others in 2, times
``$DEXAVATAR_BROWSER_SLACK`` for a slower machine) and checks that every cell finished without an
error or a warning box, that the figures, the widgets and the 3D views are there, that moving a
slider changes the picture, and that plotly's "reset camera" comes back to the notebook's view.
Each notebook is then saved from Lab (Ctrl+S); at the end ``git status --porcelain`` is what it
was before (empty on a fresh clone): the runs wrote to the ignored ``results/lab/`` and the saved
notebooks kept their committed bytes (``make setup``'s save hook, dexavatar/experiments/lab.py).
Nothing trains: the priors are the shipped ones. Screenshots (the 3D views of 00 and 11, 05's
turntable, each notebook after the slider move) go to ``test-artifacts/`` (or
``$DEXAVATAR_TEST_ARTIFACTS``); the wall times to ``test-artifacts/browser_times.json``.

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


#: the classroom notebooks: Run All budget (s, on a 2-core laptop) and the least number of figures
CLASSROOM = {"00_body_model": (120, 6), "05_fit_sign": (300, 4), "10_explore_priors": (120, 6),
             "11_fit_your_video": (120, 4)}
TIMES: dict = {}


def _slack() -> float:
    return float(os.environ.get("DEXAVATAR_BROWSER_SLACK", "1") or 1)


def _git_status() -> list[str] | None:
    """``git status --porcelain`` of the repository (None outside a git checkout)."""
    if not (paths.REPO_ROOT / ".git").exists():
        return None
    out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=paths.REPO_ROOT,
                         capture_output=True, text=True, check=True).stdout
    return sorted(line for line in out.splitlines() if line.strip())


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """JupyterLab of the kit's environment on the repository, as a student starts it: results go
    to the repository's (ignored) ``results/lab/``; only Jupyter's own state is kept aside."""
    need_browser()
    from dexavatar.experiments.lab import lab_settings_files

    missing = [str(f) for f in lab_settings_files() if not f.is_file()]
    assert not missing, f"the kit's Jupyter settings are not installed ({missing}): run `make setup`"
    tmp = tmp_path_factory.mktemp("lab")
    port, token = _free_port(), secrets.token_hex(16)
    env = {k: v for k, v in os.environ.items() if k != "DEXAVATAR_RESULTS"}
    env.update(JUPYTER_CONFIG_DIR=str(tmp / "config"), JUPYTER_RUNTIME_DIR=str(tmp / "runtime"),
               JUPYTER_DATA_DIR=str(tmp / "data"), JUPYTERLAB_WORKSPACES_DIR=str(tmp / "workspaces"))
    cmd = [sys.executable, "-m", "jupyter", "lab", "--no-browser", f"--port={port}", "--ip=127.0.0.1",
           f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={paths.REPO_ROOT}",
           "--ServerApp.allow_root=True", "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
    # every cell in the DOM (Lab 4 renders only the visible ones by default), no news pop-up, no
    # autosave (the test saves each notebook itself, once it ran)
    settings = tmp / "config" / "lab" / "user-settings" / "@jupyterlab"
    for ext, name, value in (("notebook-extension", "tracker", {"windowingMode": "none"}),
                             ("apputils-extension", "notification", {"fetchNews": "false", "checkForUpdates": False}),
                             ("docmanager-extension", "plugin", {"autosave": False})):
        (settings / ext).mkdir(parents=True, exist_ok=True)
        (settings / ext / f"{name}.jupyterlab-settings").write_text(json.dumps(value))
    status_before = _git_status()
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
    yield {"url": f"http://127.0.0.1:{port}", "token": token, "tmp": tmp, "git_status": status_before}
    proc.terminate()
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
    log.close()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "browser_times.json").write_text(json.dumps(TIMES, indent=1))


@pytest.fixture(scope="module")
def browser(lab):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run", "--disable-dev-shm-usage"])
        yield b
        b.close()


def _api(lab, method: str, path: str):
    import urllib.request

    req = urllib.request.Request(f"{lab['url']}{path}", method=method, headers={"Authorization": f"token {lab['token']}"})
    with urllib.request.urlopen(req, timeout=30) as r:
        body = r.read()
    return json.loads(body) if body else None


def _shutdown_kernel(lab, name: str) -> None:
    """Shut the notebook's kernel down (closing the page leaves it running, with 05's Dask cluster)."""
    for session in _api(lab, "GET", "/api/sessions") or []:
        if session.get("path", "").endswith(f"{name}.ipynb"):
            _api(lab, "DELETE", f"/api/sessions/{session['id']}")


def _prompts(page) -> list[str]:
    return page.locator(".jp-NotebookPanel .jp-CodeCell .jp-InputArea-prompt").all_inner_texts()


def _run_all(browser, lab, name: str):
    """Open ``notebooks/NAME.ipynb`` in Lab and Run All; ``(context, page, wall seconds)``, the
    seconds from the click to the last cell's end, failing past the notebook's budget."""
    budget = CLASSROOM[name][0] * _slack()
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = ctx.new_page()
    page.goto(f"{lab['url']}/lab/tree/notebooks/{name}.ipynb?token={lab['token']}&reset")
    page.wait_for_selector(".jp-NotebookPanel .jp-Cell", timeout=120_000)
    page.wait_for_selector(".jp-NotebookPanel .jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=120_000)
    page.wait_for_selector(".jp-StatusBar-TextItem:has-text('Idle')", timeout=120_000)  # kernel ready
    page.wait_for_timeout(3000)
    n = page.locator(".jp-NotebookPanel .jp-CodeCell").count()
    started = time.time()
    for _ in range(3):  # a click that lands before Lab is ready does nothing: retry
        page.locator(".jp-NotebookPanel .jp-Cell").first.click()
        page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
        page.locator(".lm-Menu-itemLabel", has_text="Run All Cells").first.click()
        started = time.time()
        while time.time() - started < 20 and not any(re.search(r"\[(\d+|\*)\]", t) for t in _prompts(page)):
            time.sleep(1)
        if time.time() - started < 20:
            break
    while time.time() - started < budget:
        done = [p for p in _prompts(page) if re.fullmatch(r"\[\d+\]:", p.strip())]
        if n and len(done) == n:
            break
        time.sleep(1)
    else:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / f"browser_{name}_timeout.png"))
        TIMES[name] = {"wall_s": None, "budget_s": budget}
        pytest.fail(f"{name}: not every cell finished within its classroom budget of {budget:.0f} s")
    wall = time.time() - started
    TIMES[name] = {"wall_s": round(wall, 1), "budget_s": budget, "cpus": os.cpu_count()}
    page.wait_for_timeout(1500)  # let widget views render
    return ctx, page, wall


def _check(page, name: str):
    errors = page.locator(".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr']")
    assert errors.count() == 0, f"{name}: error / warning outputs: {errors.all_inner_texts()[:3]}"
    assert page.locator(".jp-RenderedImage img").count() >= CLASSROOM[name][1], f"{name}: figures missing"
    assert page.locator(".jupyter-widgets.widget-slider, .widget-slider").count() >= 1, f"{name}: no slider widget"
    assert page.locator(".dexavatar-panel img").count() >= 1, f"{name}: the widget panel has no picture"
    text = page.locator(".jp-NotebookPanel").inner_text()
    assert str(paths.REPO_ROOT) not in text, f"{name}: an absolute path of the repository is shown"


def _move_slider(page, panel, presses: int = 3) -> None:
    """Move the panel's first slider ``presses`` steps to the right; waits until its picture changes."""
    panel.scroll_into_view_if_needed()
    img = panel.locator("img").first
    before = img.get_attribute("src")
    handle = panel.locator(".noUi-handle").first
    handle.focus()
    for _ in range(presses):
        handle.press("ArrowRight")
    handle.press("Enter")
    deadline = time.time() + 60
    while time.time() < deadline and img.get_attribute("src") == before:
        time.sleep(0.5)
    assert img.get_attribute("src") != before, "moving the slider did not change the picture"


def _camera(plot) -> dict:
    return plot.evaluate("gd => JSON.parse(JSON.stringify(gd._fullLayout.scene.camera))")


def _check_reset_camera(page, plot) -> None:
    """Rotate the 3D view by a drag, then plotly's "reset camera" buttons: back to the first view."""
    plot.scroll_into_view_if_needed()
    first = _camera(plot)
    box = plot.locator(".svg-container").first.bounding_box()  # the figure (the output is wider)
    page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.55)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.8, box["y"] + box["height"] * 0.35, steps=8)
    page.mouse.up()
    page.wait_for_timeout(500)
    turned = _camera(plot)
    assert turned["eye"] != first["eye"], "the drag did not turn the 3D view"
    for attr in ("resetDefault", "resetLastSave"):
        plot.hover()
        plot.evaluate(f"gd => gd.querySelector('.modebar-btn[data-attr=\"{attr}\"]').click()")
        page.wait_for_timeout(500)
        back = _camera(plot)
        for key in ("eye", "up", "center"):
            for axis in "xyz":
                assert abs(back[key][axis] - first[key][axis]) < 1e-6, (attr, key, back, first)
        if attr == "resetDefault":  # turn it again before the other button
            page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.55)
            page.mouse.down()
            page.mouse.move(box["x"] + box["width"] * 0.2, box["y"] + box["height"] * 0.6, steps=8)
            page.mouse.up()
            page.wait_for_timeout(500)


def _cell(page, source_part: str):
    """The code cell whose source contains ``source_part``."""
    cells = page.locator(".jp-NotebookPanel .jp-CodeCell")
    for i in range(cells.count()):
        if source_part in cells.nth(i).locator(".jp-InputArea-editor").inner_text():
            return cells.nth(i)
    raise AssertionError(f"no cell with {source_part!r}")


def _save(page, name: str) -> None:
    """Save from Lab (Ctrl+S) and wait until the file was written (the save hook keeps its bytes)."""
    nb = paths.notebook_path(name)
    written = nb.stat().st_mtime_ns
    page.locator(".jp-NotebookPanel .jp-Cell").first.click()
    page.keyboard.press("Escape")
    page.keyboard.press("Control+s")
    deadline = time.time() + 30
    while time.time() < deadline and nb.stat().st_mtime_ns == written:
        time.sleep(0.5)
    assert nb.stat().st_mtime_ns != written, f"{name}: Ctrl+S did not save the notebook"
    kept = paths.lab_results_root() / name / f"{name}.ipynb"
    assert kept.is_file() and any(c.get("outputs") for c in json.loads(kept.read_text())["cells"]), \
        f"{name}: the run's outputs were not kept in {kept}"


def _shot(target, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"browser_{name}.png"
    target.screenshot(path=str(path))
    return path


def test_00_body_model_in_jupyterlab(browser, lab):
    ctx, page, wall = _run_all(browser, lab, "00_body_model")
    try:
        _check(page, "00_body_model")
        plot = page.locator(".js-plotly-plot").last
        plot.wait_for(timeout=30_000)
        page.wait_for_timeout(1500)
        _shot(plot, "00_body_model_3d")
        _check_reset_camera(page, plot)
        panel = page.locator(".dexavatar-panel").first
        _move_slider(page, panel, presses=8)
        _shot(page, "00_body_model")
        _save(page, "00_body_model")
    finally:
        _shutdown_kernel(lab, "00_body_model")
        ctx.close()


def test_05_fit_sign_in_jupyterlab(browser, lab):
    ctx, page, wall = _run_all(browser, lab, "05_fit_sign")
    try:
        _check(page, "05_fit_sign")
        note = page.locator(".dexavatar-priors").first.inner_text()
        # EVA*-like's generic prior, DexAvatar's two: shipped (a fresh clone) or a reproduce run's, never trained here
        assert note.count("shipped with the kit") + note.count("from results/checkpoints") == 3, note
        assert page.locator(".dexavatar-warning").count() == 0
        turntable = _cell(page, "views = result_turntable(").locator(".jp-OutputArea-output img").first
        turntable.scroll_into_view_if_needed()
        _shot(turntable, "05_fit_sign_turntable")
        panel = page.locator(".dexavatar-panel").first
        _move_slider(page, panel)
        _shot(panel, "05_fit_sign_frames")
        _save(page, "05_fit_sign")
    finally:
        _shutdown_kernel(lab, "05_fit_sign")
        ctx.close()


def test_10_explore_priors_slider_changes_the_view(browser, lab):
    ctx, page, wall = _run_all(browser, lab, "10_explore_priors")
    try:
        _check(page, "10_explore_priors")
        note = page.locator(".dexavatar-priors").first.inner_text()
        assert note.count("shipped with the kit") + note.count("from results/checkpoints") == 2, note
        assert page.locator(".dexavatar-warning").count() == 0  # never tiny priors
        _move_slider(page, page.locator(".dexavatar-panel").first, presses=8)
        _shot(page, "10_explore_priors")
        _save(page, "10_explore_priors")
    finally:
        _shutdown_kernel(lab, "10_explore_priors")
        ctx.close()


def test_11_fit_your_video_in_jupyterlab(browser, lab):
    ctx, page, wall = _run_all(browser, lab, "11_fit_your_video")
    try:
        _check(page, "11_fit_your_video")
        assert page.locator(".jp-OutputArea-output video").count() >= 1, "the overlay video is not shown"
        note = page.locator(".dexavatar-priors").first.inner_text()
        assert "results/checkpoints" in note or note.count("shipped with the kit") == 2, note
        panel = page.locator(".dexavatar-panel").first
        plot = panel.locator(".js-plotly-plot").first
        plot.wait_for(timeout=30_000)
        page.wait_for_timeout(1500)
        _shot(plot, "11_fit_your_video_3d")
        _check_reset_camera(page, plot)
        _move_slider(page, panel)
        _shot(panel, "11_fit_your_video_frames")
        _save(page, "11_fit_your_video")
    finally:
        _shutdown_kernel(lab, "11_fit_your_video")
        ctx.close()


def test_report_opens_rendered(browser, lab):
    """results/REPORT.md opens in Lab's Markdown preview (the kit's overrides.json), not as text."""
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    try:
        page = ctx.new_page()
        page.goto(f"{lab['url']}/lab/tree/results/REPORT.md?token={lab['token']}&reset")
        page.wait_for_selector(".jp-RenderedMarkdown h1", timeout=120_000)
        assert "reproducibility kit" in page.locator(".jp-RenderedMarkdown h1").first.inner_text()
    finally:
        ctx.close()


def test_lab_runs_left_every_tracked_file_as_it_was(lab):
    """After the runs and the saves: no tracked file changed and nothing new outside ignored
    folders (results/lab/, results/checkpoints/, results/fits/, .ipynb_checkpoints/)."""
    before, after = lab["git_status"], _git_status()
    if after is None:
        pytest.skip("not a git checkout")
    assert after == before, f"git status changed: {sorted(set(after) ^ set(before))}"
    if browser_required():  # CI: a fresh clone
        assert after == [], after
    for name in CLASSROOM:
        nb = json.loads(paths.notebook_path(name).read_text(encoding="utf-8"))
        assert all(not c.get("outputs") for c in nb["cells"] if c["cell_type"] == "code"), name
