"""Where and when a benchmark ran: date, machine, load and the code's commit, for its JSON and its printout.

A figure without its machine, date and code cannot be compared with another one
(the project's machines differ by 2-3x in speed, and the code changes daily).
"""

from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path

_REPO = Path(__file__).resolve().parent.parent


def run_context() -> dict:
    """``{"date_utc", "host", "machine", "python", "cpu_count", "load_average", "commit", "dirty"}``.

    ``commit`` is the checkout's ``git rev-parse HEAD`` (None outside a git checkout or without
    git); ``dirty`` whether tracked files differ from it (None when unknown).
    """
    commit, dirty = _git_state()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:            # not on every platform
        load = None
    return {"date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()), "host": platform.node(),
            "machine": f"{platform.machine()}, {platform.system()} {platform.release()}",
            "python": platform.python_version(), "cpu_count": os.cpu_count(), "load_average": load,
            "commit": commit, "dirty": dirty}


def describe(ctx: dict) -> str:
    """One line for a printout: date, host, cores, load, commit."""
    code = "unknown code" if ctx["commit"] is None else ctx["commit"][:10] + (" + changes" if ctx["dirty"] else "")
    return (f"{ctx['date_utc']} UTC on {ctx['host']} ({ctx['machine']}, {ctx['cpu_count']} cores, load average "
            f"{ctx['load_average']}), Python {ctx['python']}, {code}")


def _git_state() -> tuple[str | None, bool | None]:
    if not (_REPO / ".git").exists():
        return None, None
    try:
        head = subprocess.run(["git", "-C", str(_REPO), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=5)
        if head.returncode != 0:
            return None, None
        diff = subprocess.run(["git", "-C", str(_REPO), "diff", "--quiet", "HEAD", "--"], capture_output=True,
                              timeout=10)
        return head.stdout.strip(), diff.returncode == 1 if diff.returncode in (0, 1) else None
    except (OSError, subprocess.TimeoutExpired):
        return None, None


__all__ = ["describe", "run_context"]
