"""What a user meets: every fault ends in one early line naming the key, path or flag, never a
traceback, never after the work (each test here failed before its fault was fixed)."""

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from scenarios.cli import main
from scenarios.config import MAX_SHOWN, ScenarioError, differences
from scenarios.experiments.common import MIN_PLATFORM_RANGE, MIN_TARGET_RANGE, closest_approach
from scenarios.runner import run_file, run_scenario
from scenarios.scenario import load
from tests.scenarios.test_faults import cli_process

ROOT = Path(__file__).resolve().parents[2]
TINY = ["time.duration=30", "metrics.transient_s=10", "monte_carlo.runs=2"]
INTERRUPTED = "interrupted: finished runs are saved; rerun the same command to resume"


def _fails(argv, capsys, code=2) -> str:
    """Run the command line; its one stderr line (asserting the exit code and no traceback)."""
    try:
        got = main(argv)
    except SystemExit as e:  # argparse
        got = e.code
    err = capsys.readouterr().err
    assert got == code, err
    lines = [x for x in err.strip().splitlines() if not x.startswith(("usage:", " "))]  # argparse's usage
    assert "Traceback" not in err and len(lines) == 1, err
    return lines[0]


# ---- Ctrl-C at any moment ---------------------------------------------------------------------------
@pytest.mark.parametrize("delay", [0.5, 1.0, 2.0])  # after the interpreter started
def test_ctrl_c_in_the_first_seconds_is_the_one_interrupted_line(tmp_path, delay):
    """Ctrl-C while the command line still imports its modules or loads the scenario (before, the
    imports sat outside the error boundary: a 57-line KeyboardInterrupt traceback)."""
    p = cli_process("run", "tracking-1uav", "--quiet", "--out", str(tmp_path))
    try:
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    text = err.decode()
    assert "Traceback" not in text, text
    # 130, or the end by SIGINT a shell reports as 130 too (seen when the suite's Dask tests shared
    # the worker process; the one line is printed either way)
    assert p.returncode in (130, -signal.SIGINT) and text.strip() == INTERRUPTED, (p.returncode, text)


# ---- --out ----------------------------------------------------------------------------------------
def test_an_empty_out_is_refused_not_the_current_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for argv in (["run", "paper-6.1a", "--out", ""], ["codegen", "paper-6.2a", "--out", " "]):
        line = _fails(argv, capsys)
        assert "--out must be a folder path, got an empty string" in line
    assert list(tmp_path.iterdir()) == []


def test_codegen_out_that_cannot_be_a_folder_is_one_line(tmp_path, capsys):
    file = tmp_path / "file"
    file.write_text("x")
    assert _fails(["codegen", "paper-6.2a", "--out", str(file)], capsys) == (
        f"cooptrack: error: --out {file}: is a file, not a folder"
    )
    line = _fails(["codegen", "paper-6.2a", "--out", "/proc/cooptrack-x"], capsys)
    assert line.startswith("cooptrack: error: --out /proc/cooptrack-x: cannot write there")


def test_a_top_folder_that_cannot_be_written_is_refused_before_any_run(tmp_path, monkeypatch):
    """The pre-check wrote a probe into ``out/runs`` only; a top folder that refused the summary
    failed after every run was computed. Every folder written later is probed."""
    out = tmp_path / "o"
    (out / "runs").mkdir(parents=True)
    (out / "figures").mkdir()
    write = Path.write_bytes
    for refused in (out, out / "figures"):

        def refuse(self, data, refused=refused):
            if self.parent == refused:
                raise PermissionError(13, "Permission denied")
            return write(self, data)

        monkeypatch.setattr(Path, "write_bytes", refuse)
        with pytest.raises(ScenarioError, match=r"--out .*: cannot write there.*Permission denied"):
            run_scenario(load("paper-6.1a", TINY), out, progress=False)
        assert list((out / "runs").iterdir()) == []  # refused before any run


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_top_folder_is_refused_before_any_run(tmp_path):
    out = tmp_path / "o"
    (out / "runs").mkdir(parents=True)
    out.chmod(0o555)
    try:
        with pytest.raises(ScenarioError, match="cannot write there"):
            run_scenario(load("paper-6.1a", TINY), out, progress=False)
    finally:
        out.chmod(0o755)


# ---- files read only if regular and bounded ---------------------------------------------------------
def test_a_device_or_fifo_among_the_runs_is_never_opened(tmp_path, capsys):
    """A symlink to /dev/zero in runs/ was read without bound until the OOM killer came; a FIFO
    blocked forever. Neither is opened: each is named and its run computed again."""
    out = tmp_path / "o"
    (out / "runs").mkdir(parents=True)
    run_file(out, 0).symlink_to("/dev/zero")
    os.mkfifo(run_file(out, 1))
    summary = run_scenario(load("paper-6.1a", TINY), out, progress=False)
    err = capsys.readouterr().err
    assert f"{run_file(out, 0)}: not a regular file; computing it again" in err
    assert f"{run_file(out, 1)}: not a regular file; computing it again" in err
    assert summary["runs"] == 2 and all(run_file(out, r).is_file() for r in range(2))
    with np.load(run_file(out, 0)) as z:
        assert json.loads(str(z["__meta__"]))["run"] == 0


def test_an_oversized_run_file_is_not_read(tmp_path, capsys):
    out = tmp_path / "o"
    (out / "runs").mkdir(parents=True)
    with open(run_file(out, 0), "wb") as f:  # sparse: 3 GiB that take no disk
        f.truncate(3 * 2**30)
    run_scenario(load("paper-6.1a", TINY), out, progress=False)
    assert "more than the" in capsys.readouterr().err


def test_a_scenario_file_that_is_a_device_or_empty_is_one_line_naming_it(tmp_path, capsys):
    zero = tmp_path / "zero.toml"
    zero.symlink_to("/dev/zero")
    assert "not a regular file" in _fails(["run", str(zero)], capsys)
    for text in ("", "# comments only\n"):
        empty = tmp_path / "empty.toml"
        empty.write_text(text)
        line = _fails(["run", str(empty)], capsys)
        assert line.startswith(f"cooptrack: error: {empty}: no keys (an empty file, or comments only)")


def test_a_table_for_an_array_of_tables_is_a_short_line(tmp_path, capsys):
    """``[uavs]`` for ``[[uavs]]`` quoted the whole table: a 556-character line."""
    text = (ROOT / "scenarios/files/paper-6.2a.toml").read_text()
    first = text.index("[[uavs]]")
    second = text.index("[[uavs]]", first + 1)
    body = text[:first] + text[first:second].replace("[[uavs]]", "[uavs]") + text[text.index("[planner]") :]
    f = tmp_path / "one.toml"
    f.write_text(body)
    line = _fails(["run", str(f)], capsys)
    assert line == (
        "cooptrack: error: uavs: a table ([uavs]) where a list is expected; write each entry as "
        "[[uavs]] (an array of tables)"
    )


def test_a_long_value_is_cut_in_the_message(capsys):
    line = _fails(["config", "paper-6.2a", "--set", f"uavs.0.target_sensor={list(range(60))}"], capsys)
    assert "must be a table" in line and len(line) < MAX_SHOWN + 80


# ---- validation: magnitudes and geometry --------------------------------------------------------------
@pytest.mark.parametrize(
    "key, value",
    [
        ("uavs.0.target_sensor.range_random_std", "1e300"),
        ("target.start", "[1e300, 0.0]"),
        ("planner.uav.v0", "1e300"),
        ("uavs.0.rtk_std", "[1e-300, 1.0, 1.0]"),
        ("time.duration", "1e300"),
    ],
)
def test_non_physical_magnitudes_are_refused_naming_the_key(capsys, key, value):
    """1e300 passed validation and ended as 'run 0 ... failed' after numpy overflow warnings."""
    shown = key.replace(".0.", "[0].")
    line = _fails(["config", "paper-6.2a", "--set", f"{key}={value}"], capsys)
    assert line.startswith(f"cooptrack: error: {shown}") and "must" in line, line


def test_a_platform_at_a_uav_is_refused_naming_the_key(capsys):
    """A platform at the UAV's position ran without a word to a 46.6 km error."""

    def at(x):
        return ["config", "paper-6.2a", "--set", f"platforms.0.position=[{x}, 11700.0, 2000.0]"]

    line = _fails(at(16200.0), capsys)
    assert line.startswith("cooptrack: error: platforms[0].position is 0 m from uavs[0].start at t = 0")
    assert "900 m from uavs[0].start" in _fails(at(16200.0 + 0.9 * MIN_PLATFORM_RANGE), capsys)
    assert main(at(16200.0 + 1.1 * MIN_PLATFORM_RANGE)) == 0


def test_a_uav_over_the_target_is_refused_naming_the_key(capsys):
    line = _fails(["config", "paper-6.2a", "--set", "uavs.1.start=[95000.0, 95500.0]"], capsys)
    assert line.startswith("cooptrack: error: uavs[1].start is 500 m from the target horizontally")
    assert f"at least {MIN_TARGET_RANGE:g} m" in line


def test_a_platform_path_crossing_a_uav_path_is_refused(capsys):
    """Section 6.1's movers: the closest approach over the run counts, not the start."""
    moved = ["platforms.0.start=[5000.0, 0.0, 2000.0]", "platforms.0.end=[5000.0, 25000.0, 2000.0]"]
    line = _fails(["config", "paper-6.1a", *sum((["--set", m] for m in moved), [])], capsys)
    assert "platforms[0] is" in line and "from uavs[0] at its closest over the run" in line


def test_closest_approach_matches_a_fine_sampling():
    rng = np.random.default_rng(5)
    s = np.linspace(0.0, 1.0, 200_001)[:, None]
    for _ in range(20):
        a0, a1, b0, b1 = rng.normal(scale=1000.0, size=(4, 3))
        sampled = np.min(np.linalg.norm(a0 + s * (a1 - a0) - (b0 + s * (b1 - b0)), axis=1))
        assert closest_approach(a0, a1, b0, b1) == pytest.approx(sampled, abs=1e-3)
    assert closest_approach([0, 0], [0, 0], [3, 4], [3, 4]) == 5.0


def test_codegen_in_distributed_mode_is_refused_when_loaded(capsys):
    """It failed only when the first run built the solver."""
    line = _fails(
        ["run", "paper-6.2a", "--set", "planner.solver=codegen", "--set", "planner.mode=distributed"], capsys
    )
    assert line == (
        'cooptrack: error: planner.mode = "distributed": the codegen solver plans in mode joint only '
        '(set planner.mode = "joint" or choose another solver)'
    )


def test_a_short_run_says_to_shorten_the_transient_too(capsys):
    line = _fails(["config", "paper-6.2a", "--set", "time.duration=20"], capsys)
    assert line.endswith("a shortened run needs a shorter transient too, e.g. --set metrics.transient_s=4")


# ---- what differs -------------------------------------------------------------------------------------
def test_differences_names_keys_and_values():
    theirs = {"planner": {"horizon": 9, "uav": {"v0": 100.0}}, "uavs": [{"name": "a"}], "name": "x"}
    ours = {"planner": {"horizon": 13, "uav": {"v0": 100.0}}, "uavs": [{"name": "b"}], "name": "y"}
    assert (
        differences(theirs, ours) == 'planner.horizon = 9 there, 13 here; uavs[0].name = "a" there, "b" here'
    )
    assert differences(theirs, theirs) == ""
    many = differences({f"k{i}": i for i in range(5)}, {})
    assert many.endswith("k2 = 2 there, its default here and 2 more")


def test_a_uav_that_flies_near_a_platform_is_named_in_the_table(tmp_path):
    """The start is checked when the scenario loads; where the planned UAVs fly later, the summary
    gives the closest UAV-platform distance and the table warns when it is under the limit."""
    short = ["time.duration=30", "metrics.transient_s=5", "monte_carlo.runs=1"]
    first = run_scenario(load("paper-6.2a", short), tmp_path / "a", progress=False)
    assert first["geometry"]["min_platform_range_m"] > MIN_PLATFORM_RANGE
    assert "**Warning**" not in (tmp_path / "a" / "table.md").read_text()
    with np.load(run_file(tmp_path / "a", 0)) as z:
        x, y = z["uav/states"][50, 0, :2]  # uav1 at t = 25 s
    near = load("paper-6.2a", [*short, f"platforms.0.position=[{x}, {y}, 2000.0]"])
    summary = run_scenario(near, tmp_path / "b", progress=False)
    assert summary["geometry"]["min_platform_range_m"] < 100.0
    assert "**Warning**: a UAV and a platform came within" in (tmp_path / "b" / "table.md").read_text()
