"""report.plots: one figure per vio-eval dataset, PNG bytes that repeat for the same summary."""

from __future__ import annotations

import copy
import io
import re
import struct
import zlib

import matplotlib
import matplotlib.image as mpimg
import pytest

from mavtool.report.plots import DPI, PANEL_SIZE_IN, plot_name, report_plots, trial_values
from tests.report.test_html import small_summary

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    """(type, payload) of every chunk, read by the PNG layout (length, type, data, crc)."""
    assert data[:8] == PNG_SIGNATURE
    out, i = [], 8
    while i < len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        kind, payload = data[i + 4:i + 8], data[i + 8:i + 8 + n]
        (crc,) = struct.unpack(">I", data[i + 8 + n:i + 12 + n])
        assert crc == zlib.crc32(kind + payload)
        out.append((kind, payload))
        i += 12 + n
    return out


@pytest.fixture(scope="module")
def base() -> dict[str, bytes]:
    return report_plots(small_summary())


def test_one_png_per_vio_eval_dataset_with_its_trials(base):
    s = small_summary()
    plots = base
    # the datasets of vio-eval with an ok trial; "allan" has no plot, the failed task adds none
    assert list(plots) == ["vio-eval_MH_04.png", "vio-eval_V1_02.png"]
    for data in plots.values():
        img = mpimg.imread(io.BytesIO(data), format="png")
        # three metric panels side by side at the fixed size and dpi
        assert img.shape[:2] == (round(PANEL_SIZE_IN[1] * DPI), round(3 * PANEL_SIZE_IN[0] * DPI))
        assert img[..., :3].std() > 0.05  # not blank
    # the values plotted: the ok trials of each estimator, as written in the summary
    vals = trial_values(s["tasks"], "vio-eval", "V1_02", "ate.trans.rmse")
    assert vals == {"S<b>&x": [0.21, 0.25], "okvis": [0.11, 0.16, 0.12]}


def test_same_bytes_for_the_same_summary_whatever_the_user_style(base):
    s = small_summary()
    first = base
    with matplotlib.rc_context({"lines.linewidth": 7.0, "font.size": 20.0, "axes.facecolor": "red"}):
        again = report_plots(copy.deepcopy(s))
    assert again == first
    # no text chunk (Software, dates) that could differ between machines or runs
    for data in first.values():
        kinds = {k for k, _ in png_chunks(data)}
        assert not kinds & {b"tEXt", b"iTXt", b"zTXt", b"tIME"}, kinds


def test_a_changed_trial_changes_its_figure_only(base):
    s = small_summary()
    before = base
    t = next(t for t in s["tasks"] if t["dataset"] == "MH_04" and t["estimator"] == "okvis")
    t["result"]["ate"]["trans"]["rmse"] = 0.9
    after = report_plots(s)
    assert after["vio-eval_MH_04.png"] != before["vio-eval_MH_04.png"]
    assert after["vio-eval_V1_02.png"] == before["vio-eval_V1_02.png"]


def test_no_figure_without_ok_trials_and_names_are_file_safe():
    s = small_summary()
    for t in s["tasks"]:
        if t["dataset"] == "MH_04":
            t["status"], t["result"] = "failed", None
    assert list(report_plots(s)) == ["vio-eval_V1_02.png"]
    name = plot_name("vio-eval", "../a b/c")
    assert re.fullmatch(r"vio-eval_[A-Za-z0-9._-]+\.png", name) and "/" not in name


def test_names_are_text_not_mathtext():
    s = small_summary()
    s["tasks"] = [t for t in s["tasks"] if t["dataset"] == "V1_02"]
    for t in s["tasks"]:
        if t["estimator"] == "okvis":
            t["estimator"] = "$\\notacommand$ a_$b$^c"  # a mathtext parse error if parsed
    assert list(report_plots(s)) == ["vio-eval_V1_02.png"]


def test_the_vio_evaluation_is_plotted_like_vio_eval():
    s = small_summary()
    for t in s["tasks"]:
        if t["evaluation"] == "vio-eval" and t["dataset"] == "MH_04":
            t["evaluation"] = "vio"
    assert list(report_plots(s)) == ["vio-eval_V1_02.png", "vio_MH_04.png"]
