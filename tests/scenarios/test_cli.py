import json
import os

import numpy as np
import pytest

from scenarios.cli import build_parser, main
from scenarios.experiments import attitude
from scenarios.experiments.common import initial_states
from scenarios.scenario import load


@pytest.mark.figures
def test_demo_runs_the_closed_loop_and_says_where_its_figures_are(tmp_path, capsys):
    out = tmp_path / "demo"
    argv = ["demo", "--runs", "1", "--workers", "1", "--out", str(out), "--quiet"]
    assert main([*argv, "--set", "time.duration=40", "--set", "metrics.transient_s=10"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("# paper-6.2a: 1 runs") and "| fused" in text and str(out / "figures") in text
    for name in ("trajectories.png", "rmse.png", "los-separation.png", "controls.png", "modes.png"):
        f = out / "figures" / name
        assert f.exists() and f.stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv, message",
    [
        (["demo", "--runs", "0"], "--runs must be an integer >= 1"),
        (["demo", "--runs", "many"], "--runs must be an integer >= 1"),
        (["demo", "--seed", "-3"], "--seed must be an integer >= 0"),
        (["demo", "--workers", "0"], "--workers must be an integer >= 1"),
        (["demo", "--batch", "0"], "--batch must be auto or an integer >= 1, got '0'"),
        (["sweep", "paper-6.2a", "--grid", "planner.horizon=5", "--batch", "x"], "--batch must be auto or"),
        (
            ["run", "paper-6.1a", "--runs", "100000000"],
            "monte_carlo.runs = 100000000 (from --runs): must be <= 100000",
        ),
        (["run", "no-such-scenario"], "no such shipped scenario or file"),
        (
            ["demo", "--set", "metrics.transient_s=2000"],
            "metrics.transient_s = 2000 s: must be < time.duration",
        ),
        (["run", "paper-6.1a", "--set", "time"], "--set 'time': expected key=value"),
        (["plot", "/nonexistent/folder"], "summary.json: not the summary of a finished run folder (No such"),
        (["run", "paper-6.1a", "--executor", "serial", "--workers", "2"], "--workers 2 does not apply"),
        (
            ["run", "paper-6.1a", "--executor", "process", "--scheduler", "tcp://h:8786"],
            "use it with --executor dask",
        ),
        (["compare", "tracking-6.2a", "--solvers", "ipopt,newton"], "--solvers newton: not a solver"),
        (
            ["sweep", "tracking-6.2a", "--grid", "planner.horizon=5", "--grid", "planner.horizon=7"],
            "given twice",
        ),
        (["sweep", "tracking-6.2a", "--grid", "a=1,2", "--grid", "b=1", "--zip"], "same number of values"),
    ],
)
def test_bad_arguments_exit_with_2_and_one_line(argv, message, capsys):
    try:
        code = main(argv)
    except SystemExit as e:  # argparse exits with status 2
        code = e.code
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and "Traceback" not in err


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("cooptrack ")


@pytest.mark.parametrize("command", [["run", "paper-6.1a"], ["reproduce", "attitude"], ["demo"]])
def test_run_reproduce_and_demo_take_the_same_options(command):
    args = build_parser().parse_args(
        [*command, "--set", "a.b=1", "--seed", "3", "--workers", "2", "--quiet", "--runs", "4", "--out", "x"]
    )
    assert (args.overrides, args.seed, args.workers, args.quiet, args.runs) == (["a.b=1"], 3, 2, True, 4)


def test_reproduce_help_describes_its_options(capsys):
    with pytest.raises(SystemExit):
        main(["reproduce", "--help"])
    text = capsys.readouterr().out
    for option in ("--runs", "--seed", "--workers", "--set", "--quiet", "--out", "report.md"):
        assert option in text


def test_config_prints_the_resolved_defaults(capsys):
    assert main(["config", "paper-6.1a", "--set", "correction.iterations=9"]) == 0
    text = capsys.readouterr().out
    assert "iterations = 9" in text and "[filter]" in text and 'model = "cv"' in text
    assert "gd_max_iter = 2000" in text  # a default the file does not spell out


def test_reproduce_attitude_writes_a_report_with_every_table(tmp_path, capsys, monkeypatch):
    # its 20 figures took 13 of its 15 s; test_plot_redraws_the_figures_from_saved_runs draws them
    monkeypatch.setattr(attitude, "figures", lambda *args: [])
    out = tmp_path / "rep"
    argv = ["reproduce", "attitude", "--runs", "1", "--quiet", "--out", str(out)]
    argv += ["--set", "time.duration=8", "--set", "metrics.transient_s=2"]
    assert main(argv) == 0
    report = (out / "report.md").read_text()
    for table in ("Table 2", "Table 4", "Table 5", "Table 7"):
        assert table in report
    assert "Overrides applied to every scenario: `time.duration=8`" in report
    assert json.loads((out / "paper-6.1d-4" / "summary.json").read_text())["runs"] == 1
    assert "resumed" not in report
    assert main(argv) == 0  # a rerun resumes every run and says how long they took when computed
    again = (out / "report.md").read_text()
    compute_s = json.loads((out / "paper-6.1a" / "summary.json").read_text())["provenance"]["compute_time_s"]
    assert compute_s > 0 and f"(1 of 1 runs resumed; compute over all runs {compute_s:.0f} s" in again


@pytest.mark.parametrize(
    "content, message",
    [
        ("{", "not the summary of a finished run folder (JSONDecodeError"),
        ('{"provenance": 3}', "not the summary of a finished run folder (TypeError"),
        (
            '{"provenance": {"config": {}, "source": "x"}}',
            "not the summary of a finished run folder (KeyError",
        ),
        (
            '{"provenance": {"config": {}, "source": "x", "fingerprint": "0"}}',
            "its configuration does not validate: experiment: missing required key",
        ),
    ],
)
def test_plot_of_a_damaged_summary_is_one_line(tmp_path, capsys, content, message):
    (tmp_path / "summary.json").write_text(content)
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'summary.json'}: {message}" in err and err.count("\n") == 1


def test_reproduce_checks_every_scenario_before_running_any(tmp_path, capsys):
    argv = ["reproduce", "attitude", "--runs", "1", "--quiet", "--out", str(tmp_path)]
    assert main([*argv, "--set", "uavs.0.attitude.systematic_deg=[0.1, 0.1, 0.1]"]) == 2
    assert "paper-6.1c: uavs[0].attitude.systematic_deg: unknown key" in capsys.readouterr().err
    assert not list(tmp_path.rglob("run-*.npz"))


@pytest.mark.figures
def test_plot_redraws_the_figures_from_saved_runs(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        main(
            [
                "run",
                "paper-6.1a",
                "--runs",
                "2",
                "--quiet",
                "--out",
                str(out),
                "--set",
                "time.duration=30",
                "--set",
                "metrics.transient_s=10",
            ]
        )
        == 0
    )
    figure = out / "figures" / "rmse-UAV.png"
    figure.unlink()
    capsys.readouterr()
    assert main(["plot", str(out)]) == 0
    assert str(figure) in capsys.readouterr().out and figure.stat().st_size > 10_000
    os.remove(out / "runs" / "run-00001.npz")
    assert main(["plot", str(out)]) == 2
    assert "1 of 2 run files missing or unusable" in capsys.readouterr().err


def test_codegen_writes_the_scenarios_planner_as_c(tmp_path, capsys):
    out = tmp_path / "planner"
    argv = ["codegen", "tracking-6.2a", "--out", str(out), "--set", "planner.horizon=3", "--name", "uavplan"]
    assert main(argv) == 0
    names = {p.name for p in out.iterdir()}
    assert {
        "uavplan.h",
        "uavplan.c",
        "uavplan_casadi.c",
        "uavplan_data.h",
        "main.c",
        "Makefile",
        "README.md",
    } <= names
    data = (out / "uavplan_data.h").read_text()
    assert "#define UAVPLAN_HORIZON 3 " in data and "#define UAVPLAN_N_UAV 2 " in data
    assert "horizon = 3" in (out / "README.md").read_text()
    assert f"make -C {out}" in capsys.readouterr().out
    # the example program's input, which docs/codegen.md runs: the instance at the scenario's start
    lines = [x for x in (out / "instances.txt").read_text().splitlines() if not x.startswith("#")]
    numbers = np.array(lines[0].split(), dtype=float)
    cfg = load("tracking-6.2a").config
    np.testing.assert_array_equal(numbers[:10], initial_states(cfg.uavs, cfg.target).ravel())
    (x, y), (vx, vy) = cfg.target.start, cfg.target.velocity
    np.testing.assert_array_equal(numbers[10:16], [x, vx, 0.0, y, vy, 0.0])
    np.testing.assert_allclose(numbers[16:52], np.diag([1e4, 25.0, 0.01] * 2).ravel(), rtol=1e-15)
    assert len(lines) == 1 and numbers[52] == 0.0 and len(numbers) == 53  # cold, fixed noise
    assert main(["codegen", "paper-6.1a", "--out", str(tmp_path / "x")]) == 2
    assert "paper-6.1a has no [planner] table" in capsys.readouterr().err


def test_sweep_and_compare_print_their_tables(tmp_path, capsys):
    tiny = ["--runs", "1", "--quiet", "--set", "time.duration=5", "--set", "metrics.transient_s=1"]
    argv = ["sweep", "tracking-6.2a", "--grid", "planner.horizon=5,7", "--out", str(tmp_path / "s"), *tiny]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert text.startswith("# Sweep of tracking-6.2a: 2 points, 1 runs each") and "| 7 " in text
    argv = ["compare", "tracking-6.2a", "--solvers", "ipopt,sqp", "--out", str(tmp_path / "c"), *tiny]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert text.startswith("# tracking-6.2a: solver comparison (closed loop), 1 runs") and "| sqp " in text
    assert (tmp_path / "c" / "compare.csv").is_file() and (tmp_path / "s" / "sweep.csv").is_file()
