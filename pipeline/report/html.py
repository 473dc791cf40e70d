"""A self-contained HTML report page: no external resources, every text escaped.

Building blocks return HTML fragments (``str``); :func:`page` wraps them in
one document with inline CSS and a tiny inline script that, once the page has
loaded, sets ``document.body.dataset.imagesLoaded`` (images with
``complete && naturalWidth > 0``) and ``data-images-total`` so that a headless
browser test can read back from the dumped DOM whether every figure loaded.
Figures are embedded as ``data:image/png;base64`` URIs.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MAX_CELL = 160  # characters of a text cell shown; the whole text is in its title (tooltip)

CSS = """
*{box-sizing:border-box}
html{overflow-x:hidden}
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;margin:0 auto;max-width:1200px;
padding:0 1.2em 3em;color:#1b1b1b;line-height:1.45}
h1{margin:.5em 0 .3em;font-size:1.7em}h2{border-bottom:2px solid #ddd;padding-bottom:.2em;margin-top:1.6em}
.banner{background:#b00020;color:#fff;padding:.6em 1em;font-size:1.1em;font-weight:700;border-radius:4px;
margin:.6em 0;letter-spacing:.02em}
.banner small{display:block;font-weight:400;font-size:.75em;margin-top:.2em}
.failed{border:2px solid #b00020;background:#fff4f4;padding:.6em 1em;margin:1em 0;border-radius:4px}
.note{background:#fff8e1;border-left:4px solid #f0b400;padding:.5em .9em;margin:.8em 0}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.85em}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:left;vertical-align:top}
td{min-width:3em;max-width:36em;overflow-wrap:anywhere}td.num{white-space:nowrap}td.long{min-width:22em}
th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.flag td{background:#fff0f0}
figure{margin:1em 0;padding:.5em;border:1px solid #e3e3e3;border-radius:4px;break-inside:avoid}
figure img{max-width:100%;height:auto;display:block}
figcaption{font-size:.88em;color:#333;margin-top:.4em}
.scroll{overflow-x:auto;max-width:100%}
details>.scroll{max-height:32em;overflow-y:auto}
details{margin:.6em 0 1em}details>summary{cursor:pointer;color:#0b4f8a}
nav ul{display:flex;flex-wrap:wrap;gap:.2em 1.2em;list-style:none;padding:0;margin:.4em 0;font-size:.88em}
code{background:#f4f4f4;padding:0 .2em}
.findings td,.findings th{font-size:1.05em}.findings .sub{color:#555;font-size:.9em}
a.finding{color:#0b4f8a;text-decoration:none;border-bottom:1px dotted #0b4f8a;font-weight:600}
.verdict,.counts{margin:.5em 0}
.figure-grid{display:grid;grid-template-columns:repeat(auto-fit,minmax(360px,1fr));gap:.8em}
.figure-grid figure{margin:0}
@page{margin:1.8cm 1.2cm 1.4cm}
@media print{
  body{max-width:none;padding:0}
  nav{display:none}
  section{break-before:page}section#findings{break-before:auto}
  h2,h3,caption,figcaption{break-after:avoid}
  thead{display:table-header-group}tr,img{break-inside:avoid}
  table{width:100%;table-layout:fixed;font-size:.72em}th,td{overflow-wrap:anywhere;min-width:0!important;max-width:none}
  details>.scroll{max-height:none;overflow:visible}
  .scroll{overflow:visible}
  a.finding{border-bottom:none;color:inherit}
}
"""

SCRIPT = """
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  var d = document.body.dataset;
  d.imagesLoaded = String(ok);
  d.imagesTotal = String(imgs.length);
  // for a headless browser test: sideways scroll, broken internal links, where the Findings start
  d.scrollWidth = String(document.documentElement.scrollWidth);
  d.viewportWidth = String(window.innerWidth);
  d.viewportHeight = String(window.innerHeight);
  var broken = Array.prototype.slice.call(document.querySelectorAll('a[href^="#"]')).filter(function (a) {
    return !document.getElementById(decodeURIComponent(a.getAttribute('href').slice(1)));
  });
  d.brokenLinks = String(broken.length);
  var f = document.getElementById('findings');
  if (f) { d.findingsTop = String(Math.round(f.getBoundingClientRect().top + window.scrollY)); }
});
"""


def esc(text) -> str:
    """HTML-escaped ``str(text)`` (quotes too)."""
    return html.escape("" if text is None else str(text), quote=True)


def data_uri(png: bytes) -> str:
    """``data:image/png;base64,...`` of PNG bytes; raises ValueError if they are not a PNG."""
    if not png.startswith(PNG_MAGIC):
        raise ValueError("not a PNG (bad signature)")
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _fmt(v, digits: int = 3) -> tuple[str, bool]:
    """(text, is_number)."""
    if v is None or (isinstance(v, float) and math.isnan(v)) or v is pd.NA or v is pd.NaT:
        return "", False
    if isinstance(v, (bool, np.bool_)):
        return ("yes" if v else "no"), False
    if isinstance(v, (int, np.integer)):
        return str(int(v)), True
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return str(v), True
        a = abs(float(v))
        if a != 0 and (a < 1e-3 or a >= 1e6):
            return f"{v:.{digits}g}", True
        return f"{v:.{digits}g}" if a >= 1000 else f"{round(float(v), digits):g}", True
    if isinstance(v, (dict, list, tuple)):
        return json.dumps(v, default=str, sort_keys=True), False
    return str(v), False


def table(df: pd.DataFrame, *, max_rows: int | None = None, digits: int = 3, flag: str | None = None,
          caption: str | None = None) -> str:
    """An escaped HTML table of ``df`` (index dropped). ``flag``: a boolean column whose true rows are highlighted."""
    if df is None or not len(df.columns):
        return '<p class="note">(no table)</p>'
    shown = df if max_rows is None else df.head(max_rows)
    head = "".join(f"<th>{esc(c)}</th>" for c in shown.columns)
    body = []
    for _, row in shown.iterrows():
        cls = ' class="flag"' if flag and flag in row and bool(row[flag]) is True else ""
        cells = []
        for c in shown.columns:
            text, num = _fmt(row[c], digits)
            if num:
                cells.append(f'<td class="num">{esc(text)}</td>')
            elif len(text) > MAX_CELL:
                cells.append(f'<td class="long" title="{esc(text)}">{esc(text[:MAX_CELL])}&hellip;</td>')
            elif len(text) > 40:
                cells.append(f'<td class="long">{esc(text)}</td>')
            else:
                cells.append(f"<td>{esc(text)}</td>")
        body.append(f"<tr{cls}>{''.join(cells)}</tr>")
    more = ""
    if max_rows is not None and len(df) > max_rows:
        more = f'<p class="note">first {max_rows} of {len(df)} rows shown</p>'
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    if not len(shown):
        body.append(f'<tr><td colspan="{len(shown.columns)}">(no rows)</td></tr>')
    return f'<div class="scroll"><table>{cap}<thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table></div>{more}'


def slugify(text) -> str:
    """``"runs: exposure"`` -> ``"runs-exposure"`` (ids of :func:`key_values` cells)."""
    return re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-")


def key_values(items: Mapping | Sequence[tuple], *, id_prefix: str | None = None) -> str:
    """A two-column table of label -> value; with ``id_prefix`` each value cell gets ``id=prefix-label``
    (``data-count`` holds the raw value) so that tests can read counts back."""
    pairs = list(items.items()) if isinstance(items, Mapping) else list(items)
    rows = []
    for k, v in pairs:
        text, num = _fmt(v)
        attrs = ' class="num"' if num else ""
        if id_prefix:
            slug = slugify(k)
            attrs += f' id="{esc(id_prefix)}-{esc(slug)}" data-count="{esc(text)}"'
        rows.append(f"<tr><th>{esc(k)}</th><td{attrs}>{esc(text)}</td></tr>")
    return f"<table><tbody>{''.join(rows)}</tbody></table>"


def paragraph(text: str, cls: str | None = None) -> str:
    c = f' class="{esc(cls)}"' if cls else ""
    return f"<p{c}>{esc(text)}</p>"


def bullets(items: Iterable[str]) -> str:
    return "<ul>" + "".join(f"<li>{esc(i)}</li>" for i in items) + "</ul>"


def figure(png: bytes, caption: str, *, name: str, alt: str | None = None, file: str | None = None) -> str:
    """A figure with the PNG embedded as a data URI; ``file`` (default ``figures/<name>``) is where it was
    written, relative to the report's folder."""
    file = file or f"figures/{name}"
    return (f'<figure id="fig-{esc(name)}"><img src="{data_uri(png)}" alt="{esc(alt or caption)}" '
            f'data-file="{esc(file)}"><figcaption>{esc(caption)} '
            f'<span style="color:#777">({esc(file)})</span></figcaption></figure>')


def section(title: str, *parts: str, anchor: str | None = None) -> str:
    a = anchor or "".join(ch if ch.isalnum() else "-" for ch in title.lower()).strip("-")
    return f'<section id="{esc(a)}"><h2>{esc(title)}</h2>{"".join(parts)}</section>'


def banner(text: str, detail: str = "") -> str:
    """The SIMULATED DATA banner; printed, it stands at the top of every page (``position: fixed``)."""
    d = f"<small>{esc(detail)}</small>" if detail else ""
    return f'<div class="banner simulated" id="simulated-banner" role="alert">{esc(text)}{d}</div>'


def collapsed(summary: str, inner: str, *, open_: bool = False, anchor: str | None = None) -> str:
    """``inner`` (a table) folded under a one-line ``summary`` (``<details>``), in its own scroll box."""
    a = f' id="{esc(anchor)}"' if anchor else ""
    boxed = inner if inner.startswith('<div class="scroll">') else f'<div class="scroll">{inner}</div>'
    return f'<details{a}{" open" if open_ else ""}><summary>{esc(summary)}</summary>{boxed}</details>'


def page(title: str, body_parts: Sequence[str], *, meta: Mapping[str, str] | None = None,
         toc: Sequence[tuple[str, str]] = (), top: str = "", body_class: str = "", print_header: str = "") -> str:
    """The whole document. ``toc``: (anchor, title) pairs for a table of contents; ``top``: HTML
    placed right under the title, above the contents (the simulated-data banner); ``print_header``: a
    line printed at the top of every page (a CSS page margin box), e.g. SIMULATED DATA."""
    metas = "".join(f'<meta name="{esc(k)}" content="{esc(v)}">' for k, v in (meta or {}).items())
    body_attr = f' class="{esc(body_class)}"' if body_class else ""
    header = ""
    if print_header:
        quoted = print_header.replace("\\", "").replace('"', "'").replace("<", "").replace("\n", " ")
        header = (f'<style>@page{{@top-center{{content:"{quoted}";color:#b00020;font-weight:700;'
                  'font-family:system-ui,sans-serif;font-size:11pt}}}}</style>')
    nav = ""
    if toc:
        nav = "<nav><ul>" + "".join(f'<li><a href="#{esc(a)}">{esc(t)}</a></li>' for a, t in toc) + "</ul></nav>"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">{metas}"
            f"<title>{esc(title)}</title><style>{CSS}</style>{header}</head>\n"
            f"<body{body_attr}>"
            f"<h1>{esc(title)}</h1>{top}{nav}{''.join(body_parts)}"
            f"<script>{SCRIPT}</script></body></html>\n")
