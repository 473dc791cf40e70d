"""The report in a real browser: headless Chromium (Debian package ``chromium``) loads every figure.

Without Chromium the test fails when ``CI`` is set (CI must install it:
``apt-get install -y chromium``) and is skipped otherwise, saying why.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest

from pipeline.stages import report

CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")


def chromium() -> str | None:
    for c in CANDIDATES:
        path = c if os.path.isabs(c) and os.access(c, os.X_OK) else shutil.which(c)
        if path:
            return path
    return None


def require_tool(path: str | None, what: str, package: str) -> str:
    """``path``; when it is None, fails if CI is set (CI must install ``package``) and skips otherwise."""
    if path is None:
        msg = f"{what} not found (install the Debian package: apt-get install -y {package})"
        if os.environ.get("CI"):
            pytest.fail(msg + " - required when CI is set")
        pytest.skip(msg)
    return path


def require_browser() -> str:
    """Chromium's path; fails when CI is set and it is missing, skips otherwise."""
    return require_tool(chromium(), "headless Chromium", "chromium")


@pytest.fixture(scope="module")
def browser():
    return require_browser()


def test_missing_browser_fails_in_ci_and_skips_elsewhere(monkeypatch):
    monkeypatch.setitem(globals(), "CANDIDATES", ("/nonexistent/chromium",))
    monkeypatch.setenv("CI", "1")
    with pytest.raises(pytest.fail.Exception, match="required when CI is set"):
        require_browser()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="apt-get install -y chromium"):
        require_browser()


def _run(browser, tmp_path, *args, timeout=120) -> subprocess.CompletedProcess:
    profile = tmp_path / "chromium-profile"
    profile.mkdir(exist_ok=True)
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
           f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def page(processed):
    raw, out, rep = processed
    res = report.run(raw, out, rep, None, force=True)
    assert not res["failed"]
    return res


def test_every_figure_loads_in_chromium(browser, page, tmp_path):
    index = page["index"]
    n = index.read_text(encoding="utf-8").count("<img")
    assert n == len(page["figures"]) > 0
    proc = _run(browser, tmp_path, "--virtual-time-budget=5000", "--dump-dom", index.resolve().as_uri())
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = re.search(r'<body[^>]*data-images-loaded="(\d+)"[^>]*data-images-total="(\d+)"', proc.stdout)
    assert m, "the page's load script did not run: " + proc.stdout[:500]
    loaded, total = int(m.group(1)), int(m.group(2))
    assert total == n and loaded == n, f"{loaded} of {total} images loaded"
    assert 'id="simulated-banner"' in proc.stdout


def test_screenshot(browser, page, tmp_path):
    shot = tmp_path / "page.png"
    proc = _run(browser, tmp_path, "--window-size=1280,2000", f"--screenshot={shot}",
                page["index"].resolve().as_uri())
    assert proc.returncode == 0 and shot.exists(), proc.stderr[-2000:]
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[:2] == (2000, 1280)
    # the red simulated-data banner is near the top: some strongly red pixels in the first 600 rows
    top = img[:600, :, :3]
    assert ((top[..., 0] > 0.6) & (top[..., 1] < 0.1) & (top[..., 2] < 0.2)).sum() > 1000


def _dom_value(dom: str, name: str) -> int:
    m = re.search(rf'<body[^>]*\bdata-{name}="(\d+)"', dom)
    assert m, f"data-{name} not set by the page's load script: {dom[:300]}"
    return int(m.group(1))


def test_first_screen_at_1280_px(browser, page, tmp_path):
    """At 1280 x 800: no sideways scroll, every image loaded, every internal link resolves, the Findings
    start within the first screen and name each mode; the first screen is saved as a screenshot."""
    index = page["index"]
    proc = _run(browser, tmp_path, "--window-size=1280,800", "--virtual-time-budget=5000", "--dump-dom",
                index.resolve().as_uri())
    assert proc.returncode == 0, proc.stderr[-2000:]
    dom = proc.stdout
    assert _dom_value(dom, "viewport-width") == 1280
    assert _dom_value(dom, "scroll-width") <= 1280, "the page scrolls sideways"
    assert _dom_value(dom, "images-loaded") == _dom_value(dom, "images-total") > 0
    assert _dom_value(dom, "broken-links") == 0, "an internal #link has no target"
    assert _dom_value(dom, "findings-top") < _dom_value(dom, "viewport-height"), "the Findings are below the first screen"
    findings = re.search(r'<section id="findings">(.*?)</section>', dom, re.S).group(1)
    for mode in ("heave", "pitch", "roll"):
        assert f'<th scope="row">{mode}</th>' in findings
    # links to files (tables, figures) resolve relative to the page
    text = index.read_text(encoding="utf-8")
    for href in re.findall(r'<a href="([^"#][^"]*)"', text):
        assert (index.parent / href).exists(), href
    shot = tmp_path / "first-screen.png"
    proc = _run(browser, tmp_path, "--window-size=1280,800", "--hide-scrollbars", f"--screenshot={shot}",
                index.resolve().as_uri())
    assert proc.returncode == 0 and shot.exists(), proc.stderr[-2000:]
    import matplotlib.image as mpimg
    assert mpimg.imread(shot).shape[:2] == (800, 1280)


def require_pdftotext() -> str:
    return require_tool(shutil.which("pdftotext"), "pdftotext", "poppler-utils")


def test_printed_to_pdf_each_section_starts_a_page_under_the_banner(browser, page, tmp_path):
    """--print-to-pdf: each section begins a page (so none is cut mid-table header: table headers repeat on
    every page they run onto), and the SIMULATED DATA banner is on every page."""
    tool = require_pdftotext()
    pdf = tmp_path / "report.pdf"
    proc = _run(browser, tmp_path, "--no-pdf-header-footer", f"--print-to-pdf={pdf}", "--virtual-time-budget=5000",
                page["index"].resolve().as_uri())
    assert proc.returncode == 0 and pdf.exists() and pdf.stat().st_size > 10_000, proc.stderr[-2000:]
    out = subprocess.run([tool, "-layout", str(pdf), "-"], capture_output=True, text=True, timeout=60)
    pages = [p for p in out.stdout.split("\f") if p.strip()]
    titles = re.findall(r'<section id="[^"]+"><h2>([^<]+)</h2>', page["index"].read_text(encoding="utf-8"))
    assert len(pages) > len(titles) >= 6
    for pg in pages:
        assert "SIMULATED DATA" in "\n".join(pg.strip().splitlines()[:3]), pg[:300]
    starts = ["\n".join(line.strip() for line in pg.strip().splitlines()[:8]) for pg in pages]
    for title in titles[1:]:  # Findings follows the title on page 1
        t = title.replace("&#x27;", "'").split(":")[0][:40]
        assert any(t in s for s in starts), f"section {title!r} does not start a page"
