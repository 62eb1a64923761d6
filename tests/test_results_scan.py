"""What is committed under results/ is machine-independent, and REPORT.md shows only committed images."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from dexavatar import paths
from dexavatar.experiments import scan

ROOT = paths.REPO_ROOT


def _committed():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    return scan.committed_files("results", ROOT)


def test_committed_results_hold_no_absolute_paths():
    files = [f for f in _committed() if f.suffix in scan.TEXT_SUFFIXES]
    assert files, "no committed md / json / csv under results/"
    problems = scan.scan_files(files, ROOT)
    assert not problems, "absolute paths in committed results:\n" + "\n".join(
        f"{f}: {hits[:3]}" for f, hits in sorted(problems.items()))


def test_every_image_report_md_links_is_committed():
    committed = {f.relative_to(ROOT).as_posix() for f in _committed()}
    report = ROOT / "results" / "REPORT.md"
    links = scan.report_image_links(report.read_text(encoding="utf-8"))
    assert links, "REPORT.md links no images"
    missing = [l for l in links if f"results/{l}" not in committed]
    assert not missing, f"REPORT.md links images that are not committed: {missing}"


@pytest.mark.parametrize("text,found", [
    ('{"checkpoint": "/home/ann/kit/results/checkpoints/a.pt"}', True),
    ("| run | /root/.cache/dexavatar/corpora/body_quick |", True),
    ('"C:\\\\Users\\\\ann\\\\kit"', True),
    ('{"checkpoint": "results/checkpoints/a.pt", "cache": "~/.cache/dexavatar"}', False),
    ("see https://smpl-x.is.tue.mpg.de/home/x and results/00_body_model/figures/a.png", False),
])
def test_absolute_path_finder(text, found):
    assert bool(scan.absolute_paths(text)) is found


def test_report_image_links():
    md = "![a](00_x/figures/a.png)\n[b](09_r/figures/b.png), [t](00_x/tables/t.md)\n<img src=\"c.gif\">\n![u](https://x/y.png)"
    assert scan.report_image_links(md) == ["00_x/figures/a.png", "c.gif", "09_r/figures/b.png"]


def test_report_links_only_committed_figures(tmp_path, monkeypatch):
    """build_report lists a figure git would not commit by name only (no link)."""
    from dexavatar.experiments import report as report_mod

    big = tmp_path / "09_robustness" / "figures"
    big.mkdir(parents=True)
    (big / "panel_noise.png").write_bytes(b"\x89PNG" + b"0" * (report_mod.MAX_FIGURE_BYTES + 10))
    (big / "panel_blur.png").write_bytes(b"\x89PNG" + b"0" * (report_mod.MAX_FIGURE_BYTES + 10))
    monkeypatch.setattr(report_mod, "git_ignored", lambda files: {Path(f).resolve() for f in files if "noise" in Path(f).name})
    (tmp_path / "09_robustness" / "metrics.json").write_text("{}")
    text = report_mod.build_report(tmp_path, "quick").read_text(encoding="utf-8")
    links = scan.report_image_links(text)
    assert "09_robustness/figures/panel_blur.png" in links
    assert not any("panel_noise" in l for l in links) and "panel_noise.png" in text
    # a small ignored figure is not shown either (the report once embedded one git did not commit)
    (big / "panel_noise.png").write_bytes(b"\x89PNG" + b"0" * 100)
    text = report_mod.build_report(tmp_path, "quick").read_text(encoding="utf-8")
    assert not any("panel_noise" in l for l in scan.report_image_links(text)) and "panel_noise.png" in text
