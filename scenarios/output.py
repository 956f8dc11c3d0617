"""Writing results safely: every file appears whole or not at all, and a failure is one line.

A file is written to a hidden temporary name beside its target and renamed into place
(:func:`atomic_write`); if writing fails (a full disk, a vanished folder) the temporary file is
removed and the error names the target (:class:`OutputError`). :func:`prepare_output` checks an
output folder before any work starts and removes temporary files of writers that were killed.
"""

from __future__ import annotations

import os
from pathlib import Path

from scenarios.config import ScenarioError


class OutputError(RuntimeError):
    """A result file could not be written (one line naming the file)."""


def atomic_write(path: Path, write) -> None:
    """Write ``path`` through ``write(binary file)`` into a temporary file renamed into place."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise OutputError(f"cannot write {path}: {e.strerror or e}") from None
        raise


def prepare_output(out, runs: bool = True) -> Path:
    """Create ``out/runs`` (``out`` alone without ``runs``: a sweep's or a comparison's folder) and
    check that every folder written later can be written now: ``out`` itself (the summary and the
    tables), ``out/runs`` and ``out/figures`` if it exists; a ScenarioError naming the path if not,
    before any work (not after every run is computed)."""
    out = Path(out)
    for p in (out, *out.parents):
        if p.exists() and not p.is_dir():
            where = "is a file" if p == out else f"sits under {p}, which is a file"
            raise ScenarioError(f"--out {out}: {where}, not a folder")
        if p.exists():
            break
    folders = [out, out / "runs"] if runs else [out]
    if (out / "figures").exists():
        folders.append(out / "figures")
    for folder in folders:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe = folder / f".probe.{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as e:
            where = "" if folder == out else f" ({folder.relative_to(out)}/)"
            raise ScenarioError(f"--out {out}: cannot write there{where} ({e.strerror or e})") from None
    for folder in (out, out / "runs", out / "figures"):
        for tmp in folder.glob(".*.tmp"):  # left by a writer that was killed
            if not _alive(tmp.name.rsplit(".", 2)[-2]):
                tmp.unlink(missing_ok=True)
    return out


def _alive(pid: str) -> bool:
    try:
        os.kill(int(pid), 0)
    except ValueError:
        return True  # not one of our temporary files: leave it
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def make_folder(folder) -> Path:
    """``folder`` created if missing, or an OutputError naming it."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot write {folder}: {e.strerror or e}") from None
    return folder


def save_figure(fig, path) -> Path:
    """Save a matplotlib figure as PNG atomically and close it; returns the path."""
    import matplotlib.pyplot as plt

    try:
        atomic_write(Path(path), lambda f: fig.savefig(f, format="png", dpi=120))
    finally:
        plt.close(fig)
    return Path(path)
