"""A person's check of report.html: a real headless Chromium opens it (no console message, nothing
fetched from outside the file, every embedded image decoded, the 3D view drawn by our own WebGL
viewer), and full-page screenshots of the SideStep and gait2392 reports show the joint angles,
the marker-error heat maps, the offsets table and a drawn 3D view. Needs Chromium (Debian:
``apt-get install chromium``; or OSIMCAL_CHROMIUM); skipped with the reason when absent.
OSIMCAL_KEEP_SCREENSHOT=<folder> keeps the pictures.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from ..conftest import chromium_path

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars"]
# appended to a copy of the page: what the browser made of it, written into the DOM
PROBE = """<script>window.addEventListener('load', () => {
  const images = [...document.images];
  const external = performance.getEntriesByType('resource').map(e => e.name).filter(n => !n.startsWith('data:'));
  const box = (el) => { const r = el.getBoundingClientRect(); return [r.left + scrollX, r.top + scrollY, r.width, r.height]; };
  const canvas = document.querySelector('#osimcal-viewer canvas');
  let drawn = null;
  if (canvas) {
    const copy = document.createElement('canvas'); copy.width = canvas.width; copy.height = canvas.height;
    const ctx = copy.getContext('2d'); ctx.drawImage(canvas, 0, 0);
    const px = ctx.getImageData(0, 0, copy.width, copy.height).data;
    drawn = {pixels: 0, pink: 0, blue: 0, bone: 0, mesh: 0, size: [copy.width, copy.height]};
    for (let i = 0; i < px.length; i += 4) {
      const r = px[i], g = px[i + 1], b = px[i + 2], a = px[i + 3];
      if (a > 0 && Math.abs(r - 30) + Math.abs(g - 42) + Math.abs(b - 56) > 60) drawn.pixels++;
      if (r > 200 && g < 140 && b > 120) drawn.pink++;
      if (b > 200 && r < 90 && g < 160) drawn.blue++;
      if (r > 150 && g > 130 && b < 130 && r - b > 60) drawn.bone++;
      if (Math.min(r, g, b) > 120) drawn.mesh++;
    }
  }
  const slider = document.querySelector('#osimcal-viewer input[type=range]');
  const clock = document.querySelector('#osimcal-viewer .time');
  const clocks = clock ? [clock.textContent] : [];
  if (slider && clock) { slider.value = '5'; slider.dispatchEvent(new Event('input')); clocks.push(clock.textContent); }
  document.body.setAttribute('data-probe', JSON.stringify({
    clocks,
    images: images.map(i => ({alt: i.alt, decoded: i.complete && i.naturalWidth > 100, box: box(i)})),
    tables: Object.fromEntries([...document.querySelectorAll('table')].map(t => [t.id, t.rows.length])),
    canvas: canvas ? box(canvas) : null, drawn, height: document.documentElement.scrollHeight, external,
    options: [...document.querySelectorAll('#osimcal-viewer select option')].map(o => o.textContent)}));
});</script></body>"""


def _chromium() -> str:
    return chromium_path()


def _run(chromium, *args) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([chromium, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True, text=True, timeout=180)


def _probed(page: Path, tmp_path: Path, text: str | None = None) -> Path:
    probed = tmp_path / f"probe_{page.parent.name}_{page.name}"
    probed.write_text((text or page.read_text(encoding="utf-8")).replace("</body>", PROBE), encoding="utf-8")
    return probed


def _probe(chromium, page, tmp_path, text=None) -> tuple[dict, str]:
    probed = _probed(page, tmp_path, text)
    done = _run(chromium, "--enable-logging=stderr", "--v=0", "--window-size=1200,1000", "--virtual-time-budget=10000",
                "--dump-dom", probed.as_uri())
    match = re.search(r"data-probe=\"([^\"]*)\"", done.stdout)
    assert match, f"the page did not load: {done.stderr[-800:]}"
    # (the probe's own read of the WebGL canvas makes SwiftShader say "GPU stall due to ReadPixels")
    console = [line for line in done.stderr.splitlines() if "CONSOLE" in line and "GPU stall due to ReadPixels" not in line]
    return json.loads(match.group(1).replace("&quot;", '"').replace("&amp;", "&")), "\n".join(console)


def _screenshot(chromium, page, tmp_path, height: int, name: str) -> np.ndarray:
    shot = tmp_path / f"report_{name}.png"
    done = _run(chromium, f"--screenshot={shot}", f"--window-size=1200,{height}", "--virtual-time-budget=10000", page.as_uri())
    assert shot.is_file(), f"no screenshot: {done.stderr[-500:]}"
    if os.environ.get("OSIMCAL_KEEP_SCREENSHOT"):
        Path(os.environ["OSIMCAL_KEEP_SCREENSHOT"]).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(os.environ["OSIMCAL_KEEP_SCREENSHOT"]) / shot.name)
    from matplotlib.image import imread

    return (imread(shot)[..., :3] * 255).astype(int)


def _region(pixels, box) -> np.ndarray:
    x, y, w, h = (int(round(v)) for v in box)
    return pixels[y:y + h, x:x + w]


def test_report_html_is_self_contained(cross_outdir):
    text = (cross_outdir / "report.html").read_text(encoding="utf-8")
    sources = re.findall(r'\b(?:src|href)="([^"]*)"', text)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources), [s[:40] for s in sources]
    embedded = [base64.b64decode(s.split(",", 1)[1]) for s in sources]
    files = sorted(cross_outdir.glob("report_*.png"))
    assert len(files) == 6 + 3 + 3 and sorted(embedded) == sorted(f.read_bytes() for f in files)  # plots, angles, heat maps
    scripts = re.findall(r"<script([^>]*)>", text)
    assert scripts == [' type="application/json" id="osimcal-scene"', ""], "our data and our viewer, inlined, nothing else"
    assert "url(" not in text and "@import" not in text and "http://" not in text and "https://" not in text


def test_report_opens_in_a_headless_browser(cross_outdir, tmp_path):
    chromium = _chromium()
    found, console = _probe(chromium, cross_outdir / "report.html", tmp_path)
    assert console == "", f"console messages: {console}"
    assert found["external"] == [] and all(i["decoded"] for i in found["images"]) and len(found["images"]) == 12, found["images"]
    tables = found["tables"]
    assert tables["table-lengths"] == 24 and tables["table-cross_matrix"] == 4 and tables["table-trial_errors"] == 10, tables
    assert tables["table-offsets"] == 1 + 3 * 28 and tables["table-factors"] == 1 + 3 * 21, tables
    assert found["options"] == ["part1: part1", "part2: part2", "part3: part3"]
    drawn = found["drawn"]
    assert drawn["size"][0] >= 1000 and drawn["pixels"] > 0.03 * drawn["size"][0] * drawn["size"][1], drawn
    # markers of both kinds, the skeleton (yellow) and the meshes (light)
    assert drawn["pink"] > 100 and drawn["blue"] > 50 and drawn["bone"] > 100 and drawn["mesh"] > 5000, drawn
    # the probe can fail: without the viewer the canvas stays blank, with a broken image one is not decoded
    page = (cross_outdir / "report.html").read_text(encoding="utf-8")
    bare, _ = _probe(chromium, cross_outdir / "report.html", tmp_path, re.sub(r"<script>.*?</script>", "", page, flags=re.S))
    assert bare["drawn"]["pixels"] == 0, bare["drawn"]
    broken, _ = _probe(chromium, cross_outdir / "report.html", tmp_path, page.replace("base64,iVBOR", "base64,AAAA", 1))
    assert sum(i["decoded"] for i in broken["images"]) == 11


@pytest.mark.parametrize("which", ["sidestep", "gait2392"])
def test_screenshot_shows_angles_heat_maps_offsets_and_the_3d_view(which, cross_outdir, gait_outdir, tmp_path):
    chromium = _chromium()
    outdir = cross_outdir if which == "sidestep" else gait_outdir
    found, console = _probe(chromium, outdir / "report.html", tmp_path)
    assert console == "", console
    pixels = _screenshot(chromium, outdir / "report.html", tmp_path, found["height"], which)
    assert pixels.shape[0] >= found["height"] - 2, "the whole page"
    coloured = pixels.max(axis=2) - pixels.min(axis=2) > 80
    # the 3D view: the model's markers (pink), the measured ones (blue), the skeleton (yellow) and,
    # for the whole-body model whose meshes travel with it, the meshes (light); gait2392's meshes
    # are not beside its model (../shared keeps them apart), so its view has the skeleton only
    view = _region(pixels, found["canvas"])
    r, g, b = view[..., 0], view[..., 1], view[..., 2]
    pink, blue = ((r > 200) & (g < 140) & (b > 120)).sum(), ((b > 200) & (r < 90) & (g < 160)).sum()
    bone, mesh = ((r > 150) & (g > 130) & (b < 130) & (r - b > 60)).sum(), (view.min(axis=2) > 120).sum()
    assert view.shape[1] >= 1000 and pink > 200 and blue > 50 and bone > 100, (pink, blue, bone)
    assert mesh > 5000 if which == "sidestep" else mesh < 500, mesh
    # joint angles and marker-error heat maps: each a picture with colour in it
    for kind in ("joint angles: ", "marker error over time: "):
        images = [i for i in found["images"] if i["alt"].startswith(kind)]
        assert images and all(i["decoded"] for i in images), (kind, found["images"])
        for image in images:
            assert _region(coloured, image["box"]).mean() > 0.003, (image["alt"], _region(coloured, image["box"]).mean())
    # the offsets table, drawn with its rows
    assert found["tables"]["table-offsets"] > 10, found["tables"]
    grid = (np.abs(pixels - [0xE6, 0xE6, 0xE6]).max(axis=2) < 4).sum(axis=1)
    assert (grid > 300).sum() >= 10, "table header rows (grey) not rendered"


def test_the_3d_view_clock_numbers_the_motion_rows(gait_outdir, tmp_path, monkeypatch):
    """qa27 F3: with a trial subsampled for the view, the clock said "frame 1 of 120" of a 180-frame
    trial: its frame number is now the row of the .mot (and it says how many are shown)."""
    from osimcal.mocap import read_motion
    from osimcal.report import scene
    from osimcal.report.write import write_report

    outdir = tmp_path / "out"
    shutil.copytree(gait_outdir, outdir)
    monkeypatch.setattr(scene, "MAX_FRAMES", 20)
    write_report(outdir)
    motion = read_motion(outdir / "walk1_ik.mot")
    rows = np.unique(np.linspace(0, len(motion.times) - 1, 20).round().astype(int))
    found, console = _probe(_chromium(), outdir / "report.html", tmp_path)
    assert console == "", console
    first, sixth = found["clocks"]
    assert first.startswith(f"t = {motion.times[0]:.3f} s") and f"(frame 1 of {len(motion.times)}; 20 of them shown)" in first, first
    assert sixth == f"t = {motion.times[rows[5]]:.3f} s (frame {rows[5] + 1} of {len(motion.times)}; 20 of them shown)", sixth
