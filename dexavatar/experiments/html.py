"""HTML exports of executed notebooks, and the index page ``results/index.html``.

:func:`export_html` prepares the executed notebook before nbconvert's HTML exporter sees it:

- every image output (PNG, JPEG and GIF: nbconvert has no GIF template, so turntables used to
  come out as ``<IPython.core.display.Image object>``) becomes an ``<img>`` with alt text (the
  output's ``alt`` metadata, else the section heading above it and the figure's number): a link
  to the run's own file when the image is one of ``figures/`` beside the HTML (the committed PNGs,
  so the committed HTML stays small and shows them in a fresh clone), else inline;
- absolute paths in the injected parameters cell and in text outputs (the ``results_dir`` the
  runner injects, the user's cache) are written relative to the repository (``results/NAME``) or
  the home folder (``~/...``);
- widget outputs (they need a running kernel) are replaced by a short note;
- the injected parameters cell gets a fixed cell id (papermill draws a random one a run), so a
  rerun exports the same HTML.

:func:`write_index` writes ``results/index.html``: every notebook with its section of the report,
its HTML report and its files, and REPORT.md's sections (REPORT.md is rendered beside it as
``REPORT.html``, with anchors). The three are committed with the quick run's results.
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


def _img(mime: str, data, alt: str, files: dict | None = None) -> str:
    if isinstance(data, list):
        data = "".join(data)
    data = str(data).replace("\n", "")
    src = (files or {}).get(_digest(data)) or f"data:{mime};base64,{data}"
    return f'<img src="{_html.escape(src, quote=True)}" alt="{_html.escape(alt, quote=True)}" style="max-width:100%">'


def _digest(b64: str) -> str:
    import base64
    import hashlib

    try:
        return hashlib.sha256(base64.b64decode(b64)).hexdigest()
    except ValueError:
        return ""


def _figure_files(folder: Path | None) -> dict:
    """``{sha256: "figures/NAME.png"}`` of the PNG figures in ``folder/figures``."""
    import hashlib

    if folder is None or not (Path(folder) / "figures").is_dir():
        return {}
    return {hashlib.sha256(f.read_bytes()).hexdigest(): f"figures/{f.name}"
            for f in sorted((Path(folder) / "figures").glob("*.png"))}


def prepare_notebook(nb, title: str = "", figures: dict | None = None):
    """The HTML-ready copy of an executed notebook node (see the module docstring); ``nb`` is changed
    in place and returned. ``figures``: ``{sha256: relative path}`` of image files to link instead
    of embedding."""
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
            cell["id"] = "injected-parameters"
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
                out["data"] = {"text/html": _img(image, data[image], alt, figures), "text/plain": alt}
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
    """Export an executed notebook to HTML (images with alt text, linked when they are figures beside
    ``html_path``, else inline; no machine paths)."""
    import nbformat
    from nbconvert import HTMLExporter

    nb = nbformat.read(str(executed), as_version=4)
    nb.metadata.get("widgets", {}).clear() if isinstance(nb.metadata.get("widgets"), dict) else None
    prepare_notebook(nb, Path(executed).stem, _figure_files(Path(html_path).parent))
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


def _report_rows(report_md: Path) -> dict:
    """``{notebook: (status, wall time)}`` of REPORT.md's table of notebooks (for a fresh clone,
    whose results folders hold no provenance.json)."""
    rows = {}
    if report_md.is_file():
        for line in report_md.read_text(encoding="utf-8").splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) >= 3 and re.fullmatch(r"\d\d_\w+", cells[0]):
                rows.setdefault(cells[0], (cells[1], cells[2]))
    return rows


def write_index(results_root: str | Path | None = None, notebooks=None) -> Path:
    """``results/index.html``: every notebook (``notebooks``, default those of ``notebooks/`` and
    the results folders) with its section of the report (REPORT.md rendered as REPORT.html, with
    anchors), its HTML report (``NAME/NAME.html``, when there is one: the reproduce run writes
    and commits them), its source, status and wall time (REPORT.md's table, else ``provenance.json``),
    and each section of REPORT.md. Links only to files that exist, so the committed page
    works in a fresh clone."""
    root = Path(results_root) if results_root is not None else paths.results_root()
    report_md = root / "REPORT.md"
    sections = _render_report(report_md, root / "REPORT.html") if report_md.is_file() else []
    anchors = {sid for _, _, sid in sections}
    names = list(notebooks) if notebooks is not None else [p.stem for p in paths.notebooks_dir().glob("[0-9][0-9]_*.ipynb")]
    names += [p.name for p in sorted(root.iterdir()) if p.is_dir() and re.match(r"\d\d_", p.name) and p.name not in names]
    in_report = _report_rows(report_md)
    rows = []
    for name in sorted(dict.fromkeys(names)):
        folder = root / name
        prov_file = folder / "provenance.json"
        prov = json.loads(prov_file.read_text(encoding="utf-8")) if prov_file.is_file() else {}
        status, wall = in_report.get(name, ("not run", ""))
        if prov and name not in in_report:  # REPORT.md's run first: the committed page is that run's
            status = str(prov.get("status", status))
            dur = prov.get("duration_s")
            wall = "" if dur is None else f"{dur:.0f} s"
        report = folder / f"{name}.html"
        links = [f'<a href="{name}/{name}.html">HTML report</a>' if report.is_file() else "",
                 f'<a href="REPORT.html#{_slug(name)}">in the report</a>' if _slug(name) in anchors else "",
                 f'<a href="{name}/metrics.json">metrics</a>' if (folder / "metrics.json").is_file() else "",
                 f'<a href="../notebooks/{name}.ipynb">notebook</a>' if paths.notebook_path(name).is_file() else ""]
        title = f'<a href="{name}/{name}.html">{name}</a>' if report.is_file() else name
        rows.append(f"<tr><td>{title}</td><td>{' · '.join(x for x in links if x)}</td>"
                    f"<td>{_html.escape(status)}</td><td>{_html.escape(wall)}</td></tr>")
    parts = ["<h1>DexAvatar kit: results</h1>",
             "<p>The reference results of <code>make reproduce</code> (quick profile, embedded default). "
             "Notebooks run by hand in JupyterLab write to <code>results/lab/</code> instead.</p>",
             "<h2>Notebooks</h2>",
             "<table><tr><th>notebook</th><th>pages</th><th>status</th><th>wall time</th></tr>", *rows, "</table>"]
    if sections:
        parts += ['<h2>Report (<a href="REPORT.html">REPORT.html</a>, <a href="REPORT.md">REPORT.md</a>)</h2>', "<ul>"]
        parts += [f'<li style="margin-left:{(lvl - 2) * 1.5}em"><a href="REPORT.html#{sid}">{_html.escape(text)}</a></li>'
                  for lvl, text, sid in sections if lvl >= 2]
        parts.append("</ul>")
    out = root / "index.html"
    out.write_text(_page("DexAvatar kit: results", "\n".join(parts)), encoding="utf-8")
    return out
