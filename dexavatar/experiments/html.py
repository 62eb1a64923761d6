"""HTML exports of executed notebooks, and the index page ``results/index.html``.

:func:`export_html` prepares the executed notebook before nbconvert's HTML exporter sees it:

- every image output (PNG, JPEG and GIF: nbconvert has no GIF template, so turntables used to
  come out as ``<IPython.core.display.Image object>``) becomes an inline ``<img>`` with alt text
  (the output's ``alt`` metadata, else the section heading above it and the figure's number);
- absolute paths in the injected parameters cell and in text outputs (the ``results_dir`` the
  runner injects, the user's cache) are written relative to the repository (``results/NAME``) or
  the home folder (``~/...``);
- widget outputs (they need a running kernel) are replaced by a short note.

:func:`write_index` writes ``results/index.html``: every notebook's report and REPORT.md's
sections (REPORT.md is rendered beside it as ``REPORT.html``, with anchors).
"""
from __future__ import annotations

import html as _html
import json
import logging
import re
from pathlib import Path

from .. import paths

__all__ = ["prepare_notebook", "export_html", "write_index", "portable_text"]

_IMAGE_TYPES = ("image/gif", "image/png", "image/jpeg")
_WIDGET = "application/vnd.jupyter.widget-view+json"


def portable_text(text: str) -> str:
    """``text`` with the repository root (then the home folder) written relative: ``results/x``,
    ``~/.cache/...``."""
    root, home = str(paths.REPO_ROOT), str(Path.home())
    text = text.replace(root + "/", "").replace(root, ".")
    if len(home) > 1:
        text = re.sub(re.escape(home) + r"(?=/|\b)", "~", text)
    return text


def _heading(source: str) -> str | None:
    found = re.findall(r"^#{1,6}\s+(.+?)\s*$", source, flags=re.M)
    return found[-1].strip() if found else None


def _img(mime: str, data, alt: str) -> str:
    if isinstance(data, list):
        data = "".join(data)
    data = str(data).replace("\n", "")
    return (f'<img src="data:{mime};base64,{data}" alt="{_html.escape(alt, quote=True)}" '
            'style="max-width:100%">')


def prepare_notebook(nb, title: str = ""):
    """The HTML-ready copy of an executed notebook node (see the module docstring); ``nb`` is changed
    in place and returned."""
    section = title
    figure = 0
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            section = _heading(cell.source) or section
            continue
        if cell.cell_type != "code":
            continue
        if "injected-parameters" in cell.metadata.get("tags", []):
            cell.source = portable_text(cell.source)
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                out["text"] = portable_text("".join(out.get("text", "")))
                continue
            data = out.get("data")
            if not data:
                if out.get("output_type") == "error":
                    out["traceback"] = [portable_text(t) for t in out.get("traceback", [])]
                continue
            image = next((m for m in _IMAGE_TYPES if m in data), None)
            if image is not None:
                figure += 1
                alt = (out.get("metadata", {}).get(image, {}) or {}).get("alt") or out.get("metadata", {}).get("alt")
                alt = alt or f"{section or title}: figure {figure}"
                out["data"] = {"text/html": _img(image, data[image], alt), "text/plain": alt}
                out["metadata"] = {}
            elif _WIDGET in data:
                out["data"] = {"text/html": '<p class="dexavatar-widget-note"><i>(Interactive widget: open the '
                                            'notebook in JupyterLab and run it to use it.)</i></p>'}
            else:
                for mime in ("text/plain", "text/html", "text/markdown"):
                    if mime in data:
                        value = data[mime]
                        data[mime] = portable_text("".join(value) if isinstance(value, list) else str(value))
    return nb


def export_html(executed: Path, html_path: Path) -> Path:
    """Export an executed notebook to HTML (images inline with alt text, no machine paths)."""
    import nbformat
    from nbconvert import HTMLExporter

    nb = nbformat.read(str(executed), as_version=4)
    nb.metadata.get("widgets", {}).clear() if isinstance(nb.metadata.get("widgets"), dict) else None
    prepare_notebook(nb, Path(executed).stem)
    quiet = logging.getLogger("dexavatar.html_export")
    quiet.setLevel(logging.ERROR)
    body, _ = HTMLExporter(log=quiet).from_notebook_node(nb, resources={"metadata": {"name": Path(executed).stem}})
    Path(html_path).write_text(body, encoding="utf-8")
    return Path(html_path)


def _slug(text: str) -> str:
    text = re.sub(r"<[^>]+>", "", text).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _render_report(report_md: Path, out: Path) -> list[tuple[int, str, str]]:
    """REPORT.md as HTML (headings with ids); returns ``(level, text, id)`` of its headings."""
    import mistune

    body = mistune.create_markdown(plugins=["table"])(report_md.read_text(encoding="utf-8"))
    sections = []

    def anchor(m):
        level, inner = int(m.group(1)), m.group(2)
        sid = _slug(inner)
        sections.append((level, re.sub(r"<[^>]+>", "", inner), sid))
        return f'<h{level} id="{sid}">{inner}</h{level}>'

    body = re.sub(r"<h([1-6])>(.*?)</h\1>", anchor, body, flags=re.S)
    body = re.sub(r"<img ([^>]*?)/?>", lambda m: f"<img {m.group(1)} style=\"max-width:100%\">", body)
    out.write_text(_page("DexAvatar kit: report", body), encoding="utf-8")
    return sections


def _page(title: str, body: str) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_html.escape(title)}</title><style>body{{font-family:sans-serif;max-width:1100px;"
            "margin:2em auto;padding:0 1em}table{border-collapse:collapse}td,th{border:1px solid #ccc;"
            "padding:2px 6px}</style></head><body>\n" + body + "\n</body></html>\n")


def write_index(results_root: str | Path | None = None) -> Path:
    """``results/index.html``: a link to every notebook's HTML report (with its status and wall
    time from ``provenance.json``) and to each section of REPORT.md (rendered as REPORT.html)."""
    root = Path(results_root) if results_root is not None else paths.results_root()
    rows = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and re.match(r"\d\d_", p.name)):
        name = folder.name
        prov_file = folder / "provenance.json"
        prov = json.loads(prov_file.read_text(encoding="utf-8")) if prov_file.is_file() else {}
        report = folder / f"{name}.html"
        link = (f'<a href="{name}/{name}.html">{name}</a>' if report.is_file() else f"{name} (no HTML report)")
        dur = prov.get("duration_s")
        rows.append(f"<tr><td>{link}</td><td>{_html.escape(str(prov.get('status', 'not run')))}</td>"
                    f"<td>{'' if dur is None else f'{dur:.0f} s'}</td></tr>")
    parts = ["<h1>DexAvatar kit: results</h1>", "<h2>Notebook reports</h2>",
             "<table><tr><th>notebook</th><th>status</th><th>wall time</th></tr>", *rows, "</table>"]
    report_md = root / "REPORT.md"
    if report_md.is_file():
        sections = _render_report(report_md, root / "REPORT.html")
        parts += ['<h2>Report (<a href="REPORT.html">REPORT.html</a>, <a href="REPORT.md">REPORT.md</a>)</h2>', "<ul>"]
        parts += [f'<li style="margin-left:{(lvl - 2) * 1.5}em"><a href="REPORT.html#{sid}">{_html.escape(text)}</a></li>'
                  for lvl, text, sid in sections if lvl >= 2]
        parts.append("</ul>")
    out = root / "index.html"
    out.write_text(_page("DexAvatar kit: results", "\n".join(parts)), encoding="utf-8")
    return out
