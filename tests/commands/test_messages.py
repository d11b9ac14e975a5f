"""Warnings name their remedies as the running command's options, or as the bare parameter."""

from __future__ import annotations

import json
from pathlib import Path

import click
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.commands.messages import spelt, spelt_warnings
from mavtool.errors import spell_names

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "data" / "sample" / "vio_lab.mcap"


def test_spell_names_leaves_other_braces() -> None:
    spell = {"rpe_delta": "--rpe-delta"}.get
    assert spell_names("a shorter {rpe_delta} or {all_pairs}; {not a name}", spell) == \
        "a shorter --rpe-delta or all_pairs; {not a name}"


def test_spelt_inside_a_command() -> None:
    seen = {}

    @click.command()
    @click.option("--rpe-delta", type=float)
    def cmd(rpe_delta: float | None) -> None:
        seen["text"] = spelt("a shorter {rpe_delta} or {all_pairs} gives more")
        seen["doc"] = spelt_warnings({"x": {"warnings": ["{rpe_delta}"]}, "warnings": ["{all_pairs}"], "k": "{rpe_delta}"})

    assert CliRunner().invoke(cmd, []).exit_code == 0
    assert seen["text"] == "a shorter --rpe-delta or all_pairs gives more"
    assert seen["doc"] == {"x": {"warnings": ["--rpe-delta"]}, "warnings": ["all_pairs"], "k": "{rpe_delta}"}


def test_each_command_names_its_own_options(tmp_path: Path) -> None:
    """The sample's 4 RPE pairs: vio-eval names --rpe-delta; mavtool vio (no such option; the
    value lives in --eval-config) names the parameter, in stderr and in the JSON alike."""
    ev = CliRunner().invoke(cli, ["vio-eval", f"{SAMPLE}:/vrpn_client_node/mav/pose", f"{SAMPLE}:/truth/camera_pose",
                                  "--gt-extrinsic", f"{SAMPLE}.truth.json", "--json", str(tmp_path / "e.json")])
    assert ev.exit_code == 0, ev.output
    assert "a shorter --rpe-delta or --all-pairs gives more" in ev.output
    doc = json.loads((tmp_path / "e.json").read_text())
    assert any("--rpe-delta" in w for w in doc["estimates"][0]["warnings"])
    vio = CliRunner().invoke(cli, ["vio", str(SAMPLE), "--calib", "truth", "--quiet", "--eval", f"{SAMPLE}:/truth/imu_state",
                                   "--json", str(tmp_path / "v.json")])
    assert vio.exit_code == 0, vio.output
    assert "a shorter rpe_delta or all_pairs gives more" in vio.output and "--rpe-delta" not in vio.output
    doc = json.loads((tmp_path / "v.json").read_text())
    assert any("a shorter rpe_delta or all_pairs" in w for w in doc["eval"]["estimates"][0]["warnings"])
