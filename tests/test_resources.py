"""Sizes implied by parameters are checked against the machine before anything is allocated."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavtool.errors import ParamError
from mavtool.resources import available_memory, human_bytes, require_disk, require_memory


def test_available_memory_is_plausible() -> None:
    meminfo = Path("/proc/meminfo")
    n = available_memory()
    if meminfo.exists():
        kb = next(int(line.split()[1]) for line in meminfo.read_text().splitlines() if line.startswith("MemTotal:"))
        assert n <= kb * 1024
    assert n > 1 << 20


def test_require_memory_names_the_parameter() -> None:
    require_memory(1e6, "duration", 10.0, "the IMU samples", available=10**9)
    with pytest.raises(ParamError) as err:
        require_memory(1.8e12, "duration", 1e9, "the IMU samples", available=24 * 10**9)
    assert err.value.key == "duration" and "1.8 TB" in str(err.value) and "24 GB" in str(err.value)
    with pytest.raises(ParamError):
        require_memory(float("nan"), "duration", float("nan"), "x", available=10**9)


def test_require_disk(tmp_path: Path) -> None:
    require_disk(1, tmp_path / "not" / "yet", "duration", 1.0, "the log")
    with pytest.raises(ParamError, match="free"):
        require_disk(1e30, tmp_path, "duration", 1e9, "the log")


def test_human_bytes() -> None:
    assert [human_bytes(x) for x in (512, 1.5e3, 2.5e9, 1.8e12)] == ["512 B", "1.5 kB", "2.5 GB", "1.8 TB"]
