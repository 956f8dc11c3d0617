"""The faults a user hits: each is one line naming the file, path or key, and never loses finished work."""

import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from scenarios import runner
from scenarios.cli import main
from scenarios.config import ScenarioError
from scenarios.executors import ProcessExecutor, SerialExecutor, WorkerDied
from scenarios.experiments import attitude, tracking
from scenarios.output import OutputError, prepare_output
from scenarios.runner import run_file, run_scenario
from scenarios.scenario import load

TINY = ["time.duration=30", "metrics.transient_s=10", "monte_carlo.runs=3"]
ROOT = Path(__file__).resolve().parents[2]


def _numbers(summary):
    return {k: v for k, v in summary.items() if k != "provenance"}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A clean run of the tiny scenario: its folder and summary."""
    out = tmp_path_factory.mktemp("ref")
    return out, run_scenario(load("paper-6.1a", TINY), out, progress=False)


def _copy_runs(src: Path, dst: Path):
    (dst / "runs").mkdir(parents=True)
    for f in (src / "runs").glob("run-*.npz"):
        (dst / "runs" / f.name).write_bytes(f.read_bytes())


def _truncate(p: Path):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _empty(p: Path):
    p.write_bytes(b"")


def _flip_a_byte(p: Path):
    data = bytearray(p.read_bytes())
    with zipfile.ZipFile(p) as zf:  # a byte inside the last member's stored data, past its header
        info = zf.infolist()[-1]
    h = info.header_offset  # the local header: 30 bytes, then the name and the extra field
    start = (
        h
        + 30
        + int.from_bytes(data[h + 26 : h + 28], "little")
        + int.from_bytes(data[h + 28 : h + 30], "little")
    )
    data[start + info.compress_size // 2] ^= 0xFF
    p.write_bytes(bytes(data))  # the zip CRC no longer matches


def _drop_an_array(p: Path):
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.pop("UAV/corrected/track_pos2")
    with open(p, "wb") as f:
        np.savez(f, **arrays)


def _reshape_an_array(p: Path):
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["UAV/static/loc_pos2"] = arrays["UAV/static/loc_pos2"][:-1]
    with open(p, "wb") as f:
        np.savez(f, **arrays)


@pytest.mark.parametrize(
    "damage, why",
    [
        (_truncate, "unreadable"),
        (_empty, "unreadable"),
        (_flip_a_byte, "unreadable"),
        (_drop_an_array, "arrays missing (UAV/corrected/track_pos2)"),
        (_reshape_an_array, "array UAV/static/loc_pos2 has shape (30,), expected (31,)"),
    ],
)
def test_a_damaged_run_file_is_recomputed_with_a_line_naming_it(reference, tmp_path, capsys, damage, why):
    ref_out, ref = reference
    _copy_runs(ref_out, tmp_path)
    damage(run_file(tmp_path, 1))
    computed = []
    again = run_scenario(load("paper-6.1a", TINY), tmp_path, progress=False, on_run_done=computed.append)
    err = capsys.readouterr().err
    assert computed == [1] and f"{run_file(tmp_path, 1)}: {why}" in err and err.count("\n") == 1
    assert _numbers(again) == _numbers(ref)


def test_a_run_file_copied_from_another_index_is_detected(reference, tmp_path, capsys):
    ref_out, ref = reference
    _copy_runs(ref_out, tmp_path)
    run_file(tmp_path, 2).write_bytes(run_file(tmp_path, 0).read_bytes())
    computed = []
    again = run_scenario(load("paper-6.1a", TINY), tmp_path, progress=False, on_run_done=computed.append)
    assert computed == [2] and "holds run 0" in capsys.readouterr().err
    assert _numbers(again) == _numbers(ref)


def _tmp_debris(folder: Path):
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp")]


def test_out_that_is_a_file_or_sits_under_one_is_one_line(tmp_path, capsys):
    f = tmp_path / "a-file"
    f.write_text("x")
    for out, what in ((f, "is a file, not a folder"), (f / "sub", f"sits under {f}, which is a file")):
        assert (
            main(["run", "paper-6.1a", "--quiet", "--out", str(out), *sum((["--set", o] for o in TINY), [])])
            == 2
        )
        err = capsys.readouterr().err
        assert f"--out {out}: {what}" in err and err.count("\n") == 1 and "Traceback" not in err


def test_an_unwritable_out_is_one_line(tmp_path, monkeypatch, capsys):
    def refuse(self, *args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(Path, "write_bytes", refuse)  # (root ignores file modes, so refuse by hand)
    assert main(["run", "paper-6.1a", "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"--out {tmp_path / 'o'}: cannot write there (Permission denied)" in err and err.count("\n") == 1


def test_a_full_disk_fails_the_run_in_one_line_and_leaves_no_debris(tmp_path, monkeypatch, capsys):
    real = np.savez
    calls = []

    def fill_up(f, **arrays):
        calls.append(1)
        if len(calls) == 2:  # the second run file: half written, then the disk is full
            f.write(b"PK\x03\x04 partial")
            raise OSError(errno.ENOSPC, "No space left on device")
        real(f, **arrays)

    monkeypatch.setattr(np, "savez", fill_up)
    out = tmp_path / "o"
    assert (
        main(["run", "paper-6.1a", "--quiet", "--out", str(out), *sum((["--set", o] for o in TINY), [])]) == 1
    )
    err = capsys.readouterr().err
    assert f"cannot write {run_file(out, 1)}: No space left on device" in err and err.count("\n") == 1
    assert run_file(out, 0).exists() and not run_file(out, 1).exists()  # finished work kept
    assert _tmp_debris(out) == []
    with pytest.raises(OutputError):
        runner.atomic_write(out / "x.json", lambda f: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full")))
    assert _tmp_debris(out) == []


def test_temporary_files_of_killed_writers_are_removed(tmp_path):
    (tmp_path / "runs").mkdir()
    dead = tmp_path / "runs" / ".run-00000.npz.999999999.tmp"  # no such process
    live = tmp_path / "runs" / f".run-00001.npz.{os.getpid()}.tmp"
    for p in (dead, live):
        p.write_bytes(b"partial")
    prepare_output(tmp_path)
    assert not dead.exists() and live.exists()


def test_results_that_cannot_fit_in_memory_are_refused_before_any_work(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "MAX_RESULT_BYTES", 10_000)
    with pytest.raises(ScenarioError, match=r"monte_carlo.runs = 3: 3 runs of .* MiB of results need"):
        run_scenario(load("paper-6.1a", TINY), tmp_path / "o", progress=False)
    assert not (tmp_path / "o").exists()


def test_a_summary_with_a_non_finite_metric_is_valid_json(tmp_path, monkeypatch, capsys):
    real = attitude.summarise

    def with_nan(cfg, results):
        s = real(cfg, results)
        s["metrics"]["corrected"]["rmse_pos_m"] = float("nan")
        return s

    monkeypatch.setattr(attitude, "summarise", with_nan)
    run_scenario(load("paper-6.1a", TINY), tmp_path, progress=False)
    assert "metrics.corrected.rmse_pos_m = nan is not finite; written as null" in capsys.readouterr().err

    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    stored = json.loads((tmp_path / "summary.json").read_text(), parse_constant=refuse)
    assert stored["metrics"]["corrected"]["rmse_pos_m"] is None


def _children(pid):
    """Live (not zombie) processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killing_the_parent_leaves_no_worker_processes(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "scenarios.cli",
        "run",
        "paper-6.1a",
        "--runs",
        "8",
        "--workers",
        "2",
        "--quiet",
        "--out",
        str(tmp_path / "o"),
        "--set",
        "time.duration=20000",
    ]
    parent = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 60
        workers = []
        while time.time() < deadline and len(workers) < 2:
            workers = [
                p for p in _children(parent.pid) if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()
            ]
            time.sleep(0.2)
        assert len(workers) == 2, "the workers did not start"
        helpers = _children(parent.pid)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.time() + 15
        while time.time() < deadline and any(_alive(p) for p in helpers):
            time.sleep(0.2)
        assert not [p for p in helpers if _alive(p)]
    finally:
        if parent.poll() is None:
            parent.kill()


def _foreground_sigint():
    """A child that takes Ctrl-C as a terminal's foreground job does (a suite started as a background
    job hands its children SIGINT ignored, and Python then installs no KeyboardInterrupt handler)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def cli_process(*args) -> subprocess.Popen:
    """``python -m scenarios.cli ARGS`` in a session (a process group) of its own, taking Ctrl-C as a
    terminal's foreground job does; stderr piped, stdout discarded."""
    return subprocess.Popen(
        [sys.executable, "-m", "scenarios.cli", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=_foreground_sigint,
    )


@pytest.mark.parametrize("workers", ["1", pytest.param("2", marks=pytest.mark.slow)])  # 2: 20 s
def test_ctrl_c_stops_the_run_and_keeps_only_trustworthy_runs(tmp_path, workers):
    """CasADi swallows an interrupt inside a solve; the runner must still stop, exit 130, and never
    save a run that was computed across the interrupt."""
    out = tmp_path / "o"
    overrides = ["time.duration=40", "metrics.transient_s=2"]
    sets = sum((["--set", o] for o in overrides), [])
    p = cli_process(
        "run", "tracking-6.2a", "--runs", "40", "--workers", workers, "--batch", "2", "--quiet",
        "--out", str(out), *sets,
    )  # fmt: skip
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(list((out / "runs").glob("run-*.npz"))) < 2:
            time.sleep(0.1)
        os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130 and b"interrupted: finished runs are saved" in err
    saved = sorted((out / "runs").glob("run-*.npz"))
    assert 2 <= len(saved) < 40 and not list(out.rglob("*.tmp"))
    cfg = load("tracking-6.2a", overrides).config
    for path in saved:  # each saved run is exactly what an uninterrupted run gives
        r = int(path.stem.split("-")[1])
        with np.load(path) as z:
            np.testing.assert_array_equal(
                z["est_xy"], tracking.run_once(cfg, runner.run_seed(0, r))["est_xy"]
            )


def _swallows_an_interrupt(x):
    """A task like a CasADi solve that catches the Ctrl-C arriving inside it and carries on."""
    try:
        signal.raise_signal(signal.SIGINT)
    except KeyboardInterrupt:
        pass
    return x


def test_a_task_that_swallowed_a_ctrl_c_is_not_returned():
    before = signal.getsignal(signal.SIGINT)  # Python's default, or SIG_IGN in a background job
    results = []
    with pytest.raises(KeyboardInterrupt):
        for r in SerialExecutor().map(_swallows_an_interrupt, [1, 2, 3]):
            results.append(r)
    assert results == []
    assert signal.getsignal(signal.SIGINT) is before  # the handler is restored


def _dies_on_zero(x):
    if x == 0:
        os._exit(9)  # a worker ended from outside, as the out-of-memory killer does
    time.sleep(0.5)
    return x


def test_a_dead_worker_leaves_no_pool_thread_behind():
    """When a worker dies, the pool is torn down before the error reaches the caller: no pool manager
    thread is left to race the interpreter's exit hook (which then prints a second traceback)."""
    with pytest.raises(WorkerDied):
        list(ProcessExecutor(2).map(_dies_on_zero, [0, 1, 2, 3]))
    left = [t.name for t in threading.enumerate() if type(t).__name__ == "_ExecutorManagerThread"]
    assert left == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_worker_killed_by_the_system_fails_the_run_in_one_line(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "scenarios.cli",
        "run",
        "paper-6.1a",
        "--runs",
        "8",
        "--workers",
        "2",
        "--quiet",
        "--out",
        str(tmp_path / "o"),
        "--set",
        "time.duration=20000",
    ]
    parent = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 60
        workers = []
        while time.time() < deadline and not workers:
            workers = [
                p for p in _children(parent.pid) if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()
            ]
            time.sleep(0.2)
        os.kill(workers[0], signal.SIGKILL)  # what the out-of-memory killer does
        _, err = parent.communicate(timeout=60)
    finally:
        if parent.poll() is None:
            parent.kill()
    lines = err.decode().strip().splitlines()
    assert parent.returncode == 1 and len(lines) == 1 and "a worker process died" in lines[0]


@pytest.mark.slow  # two Monte Carlos on a pool: 25-35 s
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_worker_killed_mid_batch_loses_no_completed_run(tmp_path):
    """Batches of two runs on two workers: once a batch is saved, a worker is killed in the middle of
    the next; the saved runs stay, each as an uninterrupted run gives it, and a rerun computes only
    the missing ones."""
    out = tmp_path / "o"
    overrides = ["time.duration=2500", "metrics.transient_s=2"]
    cmd = [sys.executable, "-m", "scenarios.cli", "run", "tracking-1uav", "--runs", "6", "--workers", "2"]
    cmd += ["--batch", "2", "--quiet", "--out", str(out), *sum((["--set", o] for o in overrides), [])]
    parent = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(list((out / "runs").glob("run-*.npz"))) < 2:
            time.sleep(0.05)
        workers = [
            p for p in _children(parent.pid) if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()
        ]
        os.kill(workers[0], signal.SIGKILL)
        _, err = parent.communicate(timeout=60)
    finally:
        if parent.poll() is None:
            parent.kill()
    assert parent.returncode == 1 and "a worker process died" in err.decode()
    saved = sorted((out / "runs").glob("run-*.npz"))
    assert 2 <= len(saved) < 6 and not list(out.rglob("*.tmp"))
    cfg = load("tracking-1uav", overrides).config
    for path in saved:
        r = int(path.stem.split("-")[1])
        with np.load(path) as z:
            np.testing.assert_array_equal(
                z["est_xy"], tracking.run_once(cfg, runner.run_seed(0, r))["est_xy"]
            )
    stamps = {p: p.stat().st_mtime_ns for p in saved}
    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert len(list((out / "runs").glob("run-*.npz"))) == 6
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())  # kept, not computed again


def test_a_run_failing_in_a_batch_loses_none_of_its_batchmates_and_is_named(tmp_path, monkeypatch):
    sc = load("tracking-1uav", ["time.duration=20", "metrics.transient_s=2", "monte_carlo.runs=4"])
    bad = runner.run_seed(sc.config.monte_carlo.seed, 2)
    real_batch, real_once = tracking.run_batch, tracking.run_once

    def batch(cfg, seeds, observer=None):  # a stacked computation fails for the whole stack
        if bad in seeds:
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return real_batch(cfg, seeds, observer)

    def once(cfg, seed, observer=None):
        if seed == bad:
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return real_once(cfg, seed, observer)

    monkeypatch.setattr(tracking, "run_batch", batch)
    monkeypatch.setattr(tracking, "run_once", once)
    serial = SerialExecutor()
    serial.batch = 4
    with pytest.raises(
        runner.RunFailed, match=rf"^run 2 \(seed {bad}\) of tracking-1uav failed: LinAlgError"
    ):
        run_scenario(sc, tmp_path, serial, progress=False)
    assert sorted(p.name for p in (tmp_path / "runs").glob("run-*.npz")) == [
        "run-00000.npz",
        "run-00001.npz",
        "run-00003.npz",
    ]
    monkeypatch.setattr(tracking, "run_batch", real_batch)
    monkeypatch.setattr(tracking, "run_once", real_once)
    computed = []
    monkeypatch.setattr(
        runner, "_save", lambda path, *a, real=runner._save: computed.append(path.name) or real(path, *a)
    )
    summary = run_scenario(sc, tmp_path, serial, progress=False)
    assert computed == ["run-00002.npz"] and summary["provenance"]["runs_resumed"] == 3
