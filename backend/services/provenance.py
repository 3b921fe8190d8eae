"""Where and on what a session ran, beside its executor, node and process: the host's CPU and cores, its
operating system's kernel, Python, the lab's version and the git commit of the code (when the lab runs
from a git checkout). Read once per process; the learner's compute kernels are added by the process that
runs the session (``learners.kernels``)."""

from __future__ import annotations

import contextlib
import functools
import os
import platform
import socket
import subprocess
from pathlib import Path
from typing import Any

from backend import __version__

REPO = Path(__file__).resolve().parents[2]


def _cpu() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux; the platform's word elsewhere)."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            name, _, value = line.partition(":")
            if name.strip() == "model name":
                return value.strip()
    return platform.processor() or platform.machine()


def _commit() -> str | None:
    """The checkout's commit, with "+changes" when files differ from it; None outside a git checkout."""
    if not (REPO / ".git").exists():
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+changes" if changed else "")


@functools.cache
def here() -> dict[str, Any]:
    return {
        "host": socket.gethostname(),
        "cpu": _cpu(),
        "cores": os.cpu_count(),
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "lab_version": __version__,
        "commit": _commit(),
    }
