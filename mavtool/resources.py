"""What the machine can hold: checks of sizes derived from parameters before allocating.

A size that a parameter implies (samples of a duration, bins of a range) is compared with
the memory of the machine (:func:`available_memory`) or the free space of an output folder;
too large is a usage error naming the parameter.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

from mavtool.errors import ParamError

#: share of the available memory one allocation may take
MEMORY_SHARE = 0.5


def human_bytes(n: float) -> str:
    """``n`` bytes as B, kB, MB, GB, TB, PB or EB (decimal prefixes, 3 significant digits)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000:
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} EB"


def available_memory() -> int:
    """Bytes of memory this machine can give a process: its physical memory (MemTotal), or its
    cgroup's limit when lower. Not the momentary MemAvailable: a check on that would refuse a
    default run while another program briefly fills the memory."""
    total = 0
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    total = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if not total:
        try:
            total = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
        except (ValueError, OSError, AttributeError):
            total = 1 << 34  # unknown: assume 16 GiB
    for limit_file in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            raw = Path(limit_file).read_text(encoding="ascii").strip()
        except OSError:
            continue
        if raw.isdigit() and 0 < int(raw) < total:
            total = int(raw)
        break
    return total


def require_memory(nbytes: float, key: str, value: Any, what: str, available: int | None = None) -> None:
    """ParamError on ``key`` unless ``nbytes`` (for ``what``) fits in a share of the available memory."""
    have = available_memory() if available is None else available
    if not nbytes <= MEMORY_SHARE * have:
        raise ParamError(key, value, f"needs {human_bytes(nbytes)} of memory for {what}; "
                                     f"this machine has {human_bytes(have)} available")


def require_disk(nbytes: float, folder: str | os.PathLike[str], key: str, value: Any, what: str) -> None:
    """ParamError on ``key`` unless ``nbytes`` fit in the free space of ``folder`` (or its nearest existing parent)."""
    p = Path(folder)
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        free = shutil.disk_usage(p).free
    except OSError:
        return
    if not nbytes <= free:
        raise ParamError(key, value, f"writes about {human_bytes(nbytes)} for {what}; {p} has {human_bytes(free)} free")
