import json

import numpy as np
import pytest

from scenarios import runner
from scenarios.config import ScenarioError
from scenarios.executors import ProcessExecutor, SerialExecutor
from scenarios.metrics import nees, rmse
from scenarios.runner import run_scenario, run_seed
from scenarios.scenario import load
from scenarios.tables import markdown_table

TINY = ["time.duration=40", "metrics.transient_s=10", "monte_carlo.runs=4"]


class Interrupt(Exception):
    pass


def _numbers(summary):
    """A summary without its provenance (dates, wall times)."""
    return {k: v for k, v in summary.items() if k != "provenance"}


def test_an_interrupted_run_resumes_to_the_same_summary(tmp_path, capsys):
    sc = load("paper-6.1a", TINY)
    ref = run_scenario(sc, tmp_path / "ref", progress=False)

    def stop_after_two(r, seen=[]):  # noqa: B006 - a counter across calls
        seen.append(r)
        if len(seen) == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_scenario(sc, tmp_path / "cut", progress=False, on_run_done=stop_after_two)
    assert len(list((tmp_path / "cut" / "runs").glob("run-*.npz"))) == 2
    assert not (tmp_path / "cut" / "summary.json").exists()
    resumed_runs = []
    again = run_scenario(sc, tmp_path / "cut", progress=True, on_run_done=resumed_runs.append)
    assert "resuming: 2 of 4 runs found" in capsys.readouterr().err
    assert len(resumed_runs) == 2  # only the missing runs were computed
    assert _numbers(again) == _numbers(ref) and again["provenance"]["runs_resumed"] == 2
    stored = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert _numbers(stored) == _numbers(json.loads((tmp_path / "ref" / "summary.json").read_text()))
    # the compute time counts every run, the resumed ones with the time saved in their files
    saved_s = [
        json.loads(str(np.load(f)["__meta__"]))["compute_s"]
        for f in sorted((tmp_path / "cut" / "runs").glob("*.npz"))
    ]
    assert again["provenance"]["compute_time_s"] == pytest.approx(sum(saved_s), rel=1e-12)
    resumed_all = run_scenario(sc, tmp_path / "cut", progress=False)
    assert resumed_all["provenance"]["runs_resumed"] == 4
    assert resumed_all["provenance"]["compute_time_s"] == pytest.approx(sum(saved_s), rel=1e-12)


def test_results_do_not_depend_on_the_executor(tmp_path):
    sc = load("paper-6.1a", TINY[:2] + ["monte_carlo.runs=3"])
    one = run_scenario(sc, tmp_path / "w1", SerialExecutor(), progress=False)
    two = run_scenario(sc, tmp_path / "w2", ProcessExecutor(2), progress=False)
    assert _numbers(one) == _numbers(two)


def test_a_folder_of_another_scenario_is_refused_naming_what_differs(tmp_path):
    run_scenario(load("paper-6.1a", TINY[:2] + ["monte_carlo.runs=1"]), tmp_path, progress=False)
    other = load("paper-6.1a", TINY[:2] + ["monte_carlo.runs=1", "monte_carlo.seed=9", "correction.tol=1e-9"])
    with pytest.raises(ScenarioError) as e:
        run_scenario(other, tmp_path, progress=False)
    assert "holds a run of a different configuration (" in str(e.value)
    assert "correction.tol = its default there, 1e-09 here" in str(e.value)
    assert "monte_carlo.seed = 2024 there, 9 here" in str(e.value)


def test_an_older_folder_is_refused_naming_what_differs_from_its_summary(tmp_path):
    """Run files saved before their header held the configuration: the folder's summary.json says
    what differs, leaving out the options added since (they keep the earlier behaviour)."""
    run_scenario(load("paper-6.1a", TINY[:2] + ["monte_carlo.runs=1"]), tmp_path, progress=False)
    path = runner.run_file(tmp_path, 0)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "__meta__"}
        meta = json.loads(str(z["__meta__"]))
    del meta["config"]  # as saved before
    runner._save(path, arrays, meta)
    summary = json.loads((tmp_path / "summary.json").read_text())
    del summary["provenance"]["config"]["correction"]["gd_tol"]  # as if an option added since
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ScenarioError) as e:
        run_scenario(
            load("paper-6.1a", TINY[:2] + ["monte_carlo.runs=1", "uavs.0.rtk_std=[2.0, 1, 1]"]),
            tmp_path,
            progress=False,
        )
    assert "(from its summary.json: uavs[0].rtk_std = [1.0, 1.0, 1.0] there, [2.0, 1.0, 1.0] here)" in str(
        e.value
    )


def test_the_transient_and_the_name_reuse_the_saved_runs(tmp_path):
    run_scenario(load("paper-6.1a", TINY), tmp_path, progress=False)
    done = []
    again = load("paper-6.1a", TINY + ["metrics.transient_s=20", 'name="renamed"'])
    s = run_scenario(again, tmp_path, progress=False, on_run_done=done.append)
    assert done == [] and s["transient_s"] == 20.0 and s["scenario"] == "renamed"


def test_runs_saved_by_other_code_are_pointed_out(tmp_path, monkeypatch, capsys):
    run_scenario(load("paper-6.1a", TINY), tmp_path, progress=False)
    monkeypatch.setattr(runner, "_code", lambda: {"cooptrack": "9.9", "commit": "f" * 40})
    run_scenario(load("paper-6.1a", TINY), tmp_path, progress=False)
    assert "some runs were computed by cooptrack 0.1.0" in capsys.readouterr().err


def test_more_runs_extend_a_finished_folder(tmp_path):
    run_scenario(load("paper-6.1a", TINY[:2] + ["monte_carlo.runs=2"]), tmp_path, progress=False)
    done = []
    s = run_scenario(
        load("paper-6.1a", TINY[:2] + ["monte_carlo.runs=3"]),
        tmp_path,
        progress=False,
        on_run_done=done.append,
    )
    assert done == [2] and s["runs"] == 3


def test_in_the_6_1a_geometry_correction_beats_navigation_and_matches_static(tmp_path):
    sc = load("paper-6.1a", ["time.duration=300", "monte_carlo.runs=6"])
    m = run_scenario(sc, tmp_path, progress=False)["metrics"]
    nav, cor, sta = (m[k]["rmse_pos_m"] for k in ("navigation", "corrected", "static"))
    assert cor < 0.6 * nav  # a wide margin: the 0.05 deg attitude error is mostly removed
    assert 0.5 < cor / sta < 2.0  # same order as the ideal-attitude reference
    assert np.isfinite([nav, cor, sta]).all()


def test_run_seeds_depend_only_on_base_seed_and_index():
    assert run_seed(0, 3) == run_seed(0, 3)
    assert len({run_seed(0, r) for r in range(100)}) == 100
    assert run_seed(1, 0) != run_seed(0, 0)


def test_rmse_against_hand_computed_values():
    t = np.arange(5.0)
    sq = np.zeros((2, 5))
    sq[0] = 25.0  # run 0: 5 m error at every step
    sq[1, 4] = 9.0  # run 1: 3 m at the last step only
    curve, after, final = rmse(sq, t, transient_s=2.0)
    np.testing.assert_allclose(curve, np.sqrt([12.5, 12.5, 12.5, 12.5, 17.0]))
    assert after == pytest.approx(np.sqrt((25 * 3 + 9) / 6)) and final == pytest.approx(np.sqrt(17.0))
    with pytest.raises(ValueError, match="transient_s"):
        rmse(sq, t, transient_s=10.0)


def test_nees_equals_the_quadratic_form():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 4, 4))
    P = A @ A.transpose(0, 2, 1) + np.eye(4)
    e = rng.normal(size=(3, 4))
    expected = [e[i] @ np.linalg.inv(P[i]) @ e[i] for i in range(3)]
    np.testing.assert_allclose(nees(e, P), expected, rtol=1e-12)


def test_markdown_table_aligns_columns():
    text = markdown_table(("a", "long header"), [(1, "x"), ("wide cell", 2.5)])
    lines = text.splitlines()
    assert lines[0] == "| a         | long header |" and set(lines[1]) <= {"|", "-"}
    assert len({len(line) for line in lines}) == 1


def test_an_older_folder_names_the_options_added_since_when_its_values_agree(tmp_path):
    """A folder whose summary.json agrees on every key it has: the difference is an option added
    since that behaves otherwise; the ones known to behave as before (ADDED) are left out."""
    sc = load("tracking-6.2a", ["time.duration=4", "metrics.transient_s=1", "monte_carlo.runs=1"])
    run_scenario(sc, tmp_path, progress=False)
    path = runner.run_file(tmp_path, 0)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "__meta__"}
        meta = json.loads(str(z["__meta__"]))
    del meta["config"]
    meta["fingerprint"] = "0" * 16  # made by an older cooptrack
    runner._save(path, arrays, meta)
    summary = json.loads((tmp_path / "summary.json").read_text())
    config = summary["provenance"]["config"]
    del config["filter"]["q_rate"]  # added since, at its earlier behaviour (ADDED): not named
    del config["planner"]["criterion"]  # added since (as if), behaving otherwise: named
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ScenarioError) as e:
        run_scenario(sc, tmp_path, progress=False)
    assert str(e.value).endswith(
        '(from its summary.json, options added since it was made: planner.criterion = absent there, "D" '
        "here); use another --out or remove the folder"
    )


def test_plot_of_an_older_folder_names_the_options_added_since(tmp_path):
    sc = load("tracking-6.2a", ["time.duration=4", "metrics.transient_s=1", "monte_carlo.runs=1"])
    run_scenario(sc, tmp_path, progress=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    provenance = summary["provenance"]
    provenance["fingerprint"] = "0" * 16  # made by an older cooptrack
    del provenance["config"]["filter"]["q_rate"]  # added since, at its earlier behaviour: not named
    del provenance["config"]["planner"]["criterion"]  # added since (as if), behaving otherwise
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ScenarioError) as e:
        runner.replot(tmp_path)
    assert '(options added since it was made: planner.criterion = absent there, "D" here); rerun' in str(
        e.value
    )
