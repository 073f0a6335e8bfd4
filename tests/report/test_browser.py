"""A person's check of report.html: a real headless Chromium opens it (no console error, no
resource fetched from outside the file, every embedded image decoded), and a screenshot shows
its tables and plots. Needs Chromium (Debian: ``apt-get install chromium``; or OSIMCAL_CHROMIUM);
skipped with the reason when absent. OSIMCAL_KEEP_SCREENSHOT=<file.png> keeps the picture.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import tempfile

import numpy as np
import pytest

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run"]
# appended to a copy of the page (the report itself has no script): what the browser made of it
PROBE = """<script>window.addEventListener('load', () => {
  const images = [...document.images];
  const external = performance.getEntriesByType('resource').map(e => e.name).filter(n => !n.startsWith('data:'));
  document.body.setAttribute('data-probe', JSON.stringify({images: images.length,
    decoded: images.filter(i => i.complete && i.naturalWidth > 100).length,
    tables: [...document.querySelectorAll('table')].map(t => [t.id, t.rows.length]), external}));
});</script></body>"""


def _chromium() -> str:
    for name in (os.environ.get("OSIMCAL_CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    pytest.skip("no headless Chromium found (Debian: apt-get install chromium; or set OSIMCAL_CHROMIUM)")


def _run(chromium, *args) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([chromium, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True, text=True, timeout=120)


def _probe(chromium, page, tmp_path) -> tuple[dict, str]:
    probed = tmp_path / f"probe_{page.name}"
    probed.write_text(page.read_text(encoding="utf-8").replace("</body>", PROBE), encoding="utf-8")
    done = _run(chromium, "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000", "--dump-dom", probed.as_uri())
    match = re.search(r"data-probe=\"([^\"]*)\"", done.stdout)
    assert match, f"the page did not load: {done.stderr[-800:]}"
    console = [line for line in done.stderr.splitlines() if "CONSOLE" in line]
    return json.loads(match.group(1).replace("&quot;", '"')), "\n".join(console)


def test_report_html_is_self_contained(cross_outdir):
    text = (cross_outdir / "report.html").read_text(encoding="utf-8")
    sources = re.findall(r'\b(?:src|href)="([^"]*)"', text)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources), [s[:40] for s in sources]
    embedded = [base64.b64decode(s.split(",", 1)[1]) for s in sources]
    files = sorted(cross_outdir.glob("report_*.png"))
    assert len(files) == 6 and sorted(embedded) == sorted(f.read_bytes() for f in files)
    assert "<script" not in text and "url(" not in text and "@import" not in text


def test_report_opens_in_a_headless_browser(cross_outdir, tmp_path):
    chromium = _chromium()
    found, console = _probe(chromium, cross_outdir / "report.html", tmp_path)
    assert console == "", f"console messages: {console}"
    assert found["external"] == [] and found["images"] == found["decoded"] == 6, found
    tables = dict(found["tables"])
    assert tables["table-lengths"] == 31 and tables["table-cross_matrix"] == 4 and tables["table-trial_errors"] == 10, tables
    # the probe can fail: a page with a broken image is caught
    broken = tmp_path / "broken.html"
    broken.write_text((cross_outdir / "report.html").read_text(encoding="utf-8").replace("base64,iVBOR", "base64,AAAA", 1))
    assert _probe(chromium, broken, tmp_path)[0]["decoded"] == 5


def _coloured_pixels(chromium, page, shot) -> tuple[np.ndarray, np.ndarray]:
    done = _run(chromium, f"--screenshot={shot}", "--window-size=1200,3000", "--hide-scrollbars", page.as_uri())
    assert shot.is_file(), f"no screenshot: {done.stderr[-500:]}"
    from matplotlib.image import imread

    pixels = (imread(shot)[..., :3] * 255).astype(int)
    return pixels, pixels.max(axis=2) - pixels.min(axis=2) > 80


def test_screenshot_shows_tables_and_plots(cross_outdir, tmp_path):
    chromium = _chromium()
    shot = tmp_path / "report.png"
    pixels, coloured = _coloured_pixels(chromium, cross_outdir / "report.html", shot)
    if os.environ.get("OSIMCAL_KEEP_SCREENSHOT"):
        shutil.copy(shot, os.environ["OSIMCAL_KEEP_SCREENSHOT"])
    assert pixels.shape[:2] == (3000, 1200)
    dark = pixels.max(axis=2) < 100  # text and table rules
    rows_with_text = np.flatnonzero(dark.sum(axis=1) > 20)
    assert dark.mean() > 0.01 and rows_with_text.size > 300, f"little text drawn: {dark.mean():.4f}"
    assert coloured.sum() > 50_000, f"plots not visible: {coloured.sum()} coloured pixels"
    grid = (np.abs(pixels - [0xE6, 0xE6, 0xE6]).max(axis=2) < 4).sum(axis=1)
    assert (grid > 300).sum() >= 3, "table header rows (grey) not rendered"
    # without its images the same page has (almost) no colour: the check above is about the plots
    bare = tmp_path / "bare.html"
    bare.write_text(re.sub(r'<img src="[^"]*"', '<img src=""', (cross_outdir / "report.html").read_text(encoding="utf-8")))
    assert _coloured_pixels(chromium, bare, tmp_path / "bare.png")[1].sum() < 5_000
