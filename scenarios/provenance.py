"""Where a result came from: versions, the source revision, the date (recorded in every summary)."""

from __future__ import annotations

import datetime as _dt
import platform
import subprocess
from functools import cache
from importlib import metadata
from pathlib import Path

PACKAGES = ("cooptrack", "casadi", "numpy", "scipy", "pydantic")


def versions() -> dict[str, str | None]:
    """Installed versions of this toolkit and the libraries its numbers depend on, and Python's."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@cache
def git_revision() -> dict[str, object]:
    """``{"commit": sha, "dirty": bool}`` when the code runs from a git checkout, else ``None`` values."""
    here = Path(__file__).resolve().parent
    try:
        top = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "--show-toplevel"],
            capture_output=True,
            text=True,
            timeout=5,
        )
        if top.returncode != 0 or not (Path(top.stdout.strip()) / "scenarios" / "provenance.py").is_file():
            return {"commit": None, "dirty": None}
        sha = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout
        return {"commit": sha or None, "dirty": bool(status.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def now() -> str:
    """The current time, UTC, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def code_line() -> str:
    """``cooptrack 0.1.0 (git 1234567890), casadi 3.8.2, numpy 2.4.6, scipy 1.16.3``: the versions a
    table's header names."""
    v, git = versions(), git_revision()
    rev = f" (git {git['commit'][:10]}{', modified' if git['dirty'] else ''})" if git.get("commit") else ""
    return f"cooptrack {v['cooptrack']}{rev}, casadi {v['casadi']}, numpy {v['numpy']}, scipy {v['scipy']}"
