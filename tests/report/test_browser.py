"""report.html in Debian's headless Chromium: no console errors, every image loaded, tables rendered.

Each check runs beside a planted copy of the page that must fail it (a script error, a broken
image, the tables hidden), so a check that cannot see anything fails here too. Skipped when
Chromium is absent, unless CI is set (then it fails).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pytest

from mavtool.report.html import render_html
from mavtool.report.plots import report_plots
from tests.report.test_html import small_summary

WINDOW = (1200, 2000)  # width, height [CSS px] (device scale factor 1)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--force-device-scale-factor=1", f"--window-size={WINDOW[0]},{WINDOW[1]}"]
# Chromium logs every console message (console.*, uncaught exceptions) as ...:CONSOLE:<line>] or CONSOLE(<line>)
CONSOLE = re.compile(r":CONSOLE[:(]|Uncaught")

# the probe: after load, count images that decoded, and the boxes of the tables shown [CSS px]
PROBE = """<script>addEventListener('load', function () {
  var im = document.images, ok = 0, t = document.querySelectorAll('table'), boxes = [];
  for (var i = 0; i < im.length; i++) { if (im[i].complete && im[i].naturalWidth > 0) ok++; }
  for (var j = 0; j < t.length; j++) { var r = t[j].getBoundingClientRect();
    var shown = t[j].checkVisibility ? t[j].checkVisibility() : true;
    if (shown) boxes.push([r.left, r.top, r.right, r.bottom, t[j].rows.length]); }
  document.body.setAttribute('data-images-ok', ok + '/' + im.length);
  document.body.setAttribute('data-tables', JSON.stringify(boxes));
});</script>"""
PLANT_ERROR = "<script>window.notAFunction();</script>"
PLANT_BROKEN_IMAGE = '<img alt="broken" src="data:image/png;base64,iVBORw0KGgoAAAANSUhEUg==">'
HIDE_TABLES = "<style>table{visibility:hidden}</style>"


def chromium_path() -> str:
    path = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set but chromium is not installed (Debian: apt-get install chromium)")
        pytest.skip("chromium is not installed (Debian: apt-get install chromium); CI not set")
    return path


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Any:
    exe = chromium_path()
    root = tmp_path_factory.mktemp("browser")
    runs = iter(range(1000))

    def run(page: Path, *args: str) -> subprocess.CompletedProcess[str]:
        profile = root / f"profile{next(runs)}"  # a fresh profile per run
        cmd = [exe, *FLAGS, f"--user-data-dir={profile}", *args, page.as_uri()]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False,
                              env={**os.environ, "HOME": str(root)})

    return run


@pytest.fixture(scope="module")
def page() -> str:
    summary = small_summary()
    return render_html(summary, report_plots(summary))


def write(tmp: Path, name: str, text: str, before_body_end: str = "", head: str = "") -> Path:
    if before_body_end:
        text = text.replace("</body>", before_body_end + "</body>", 1)
    if head:
        text = text.replace("</head>", head + "</head>", 1)
    path = tmp / name
    path.write_text(text, encoding="utf-8")
    return path


def load(browser: Any, path: Path) -> tuple[list[str], dict[str, str]]:
    """Console lines of stderr and the probed attributes of <body> after load."""
    res = browser(path, "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000", "--dump-dom")
    assert res.returncode == 0, res.stderr[-2000:]
    console = [line for line in res.stderr.splitlines() if CONSOLE.search(line)]
    body = re.search(r"<body([^>]*)>", res.stdout)
    assert body, res.stdout[:500]
    attrs = dict(re.findall(r'(data-[\w-]+)="([^"]*)"', body.group(1)))
    return console, {k: v.replace("&quot;", '"') for k, v in attrs.items()}


def test_no_console_errors_and_every_image_loads(browser, page, tmp_path):
    n_img = page.count("<img ")
    assert n_img == 2
    console, attrs = load(browser, write(tmp_path, "report.html", page, PROBE))
    assert console == []
    assert attrs["data-images-ok"] == f"{n_img}/{n_img}"
    # the planted page: a script error and a broken image, both seen by the same checks
    console, attrs = load(browser, write(tmp_path, "planted.html", page, PLANT_ERROR + PLANT_BROKEN_IMAGE + PROBE))
    assert any("notAFunction" in line for line in console), console
    assert attrs["data-images-ok"] == f"{n_img}/{n_img + 1}"


def screenshot(browser: Any, path: Path, out: Path) -> np.ndarray:
    res = browser(path, "--virtual-time-budget=5000", f"--screenshot={out}")
    assert res.returncode == 0 and out.exists(), res.stderr[-2000:]
    img = mpimg.imread(out)[..., :3].astype(np.float64)
    assert img.shape[:2] == (WINDOW[1], WINDOW[0])
    return img


def test_screenshot_renders_the_tables(browser, page, tmp_path):
    _, attrs = load(browser, write(tmp_path, "probe.html", page, PROBE))
    # the tables shown (not inside a closed <details>) and inside the window
    boxes = [b for b in json.loads(attrs["data-tables"]) if b[3] <= WINDOW[1] and b[2] <= WINDOW[0]]
    assert len(boxes) >= 5  # protocol, gates and the aggregate tables fit in the window
    shown = screenshot(browser, write(tmp_path, "report.html", page), tmp_path / "shown.png")
    hidden = screenshot(browser, write(tmp_path, "hidden.html", page, head=HIDE_TABLES), tmp_path / "hidden.png")
    assert shown.std() > 0.05  # not blank
    diff = np.abs(shown - hidden).max(axis=2) > 0.1
    inside = np.zeros_like(diff)
    for left, top, right, bottom, _ in boxes:
        inside[max(int(top) - 1, 0):int(bottom) + 2, max(int(left) - 1, 0):int(right) + 2] = True
    # hiding the tables changes pixels, and only where the tables are (nothing else moved)
    assert diff.sum() > 1000
    assert not (diff & ~inside).any(), np.argwhere(diff & ~inside)[:5]
    lum = shown @ np.array([0.299, 0.587, 0.114])
    for left, top, right, bottom, n_rows in boxes:
        y0, y1, x0, x1 = int(top), int(np.ceil(bottom)) + 1, int(np.ceil(left)), int(right)
        cell = lum[y0:y1, x0:x1]
        assert diff[y0:y1, x0:x1].mean() > 0.02  # the table is drawn
        # a horizontal rule under every row: pixel rows dark across (nearly) the whole table width
        is_rule = (cell < 0.6).mean(axis=1) > 0.9
        rules = np.flatnonzero(is_rule)
        n_rules = 1 + int(np.count_nonzero(np.diff(rules) > 1)) if rules.size else 0
        assert n_rules >= n_rows, (top, n_rows, n_rules)
        # dark text between the rules (at least ~4 glyphs per row)
        assert (cell[~is_rule] < 0.3).sum() > 40 * n_rows, top
