"""A replay flies a finished closed-loop run folder's recorded paths again with the runs' own draws:
with the folder's settings it reproduces every recorded array bit for bit; with other filter settings
the paths, the truth and the localisations stay, the tracks change; anything that decides the paths or
the draws cannot be changed (one-line errors)."""

import json

import numpy as np
import pytest

from scenarios.cli import main
from scenarios.config import ScenarioError
from scenarios.runner import load_runs, run_scenario
from scenarios.scenario import load, replay

# one worker computes the module's fixtures, not each (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("replay")

SHORT = ["time.duration=20", "metrics.transient_s=5", "monte_carlo.runs=2", 'planner.solver="sqp"']


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recorded")
    sc = load("paper-6.2a", SHORT)
    run_scenario(sc, folder, progress=False)
    return folder, load_runs(sc, folder, 2)


def _replayed(folder, out, overrides=()):
    sc = replay(folder, overrides)
    run_scenario(sc, out, progress=False)
    return sc, load_runs(sc, out, sc.config.monte_carlo.runs)


def test_a_replay_with_the_folders_settings_reproduces_every_recorded_array(recorded, tmp_path):
    folder, runs = recorded
    sc, again = _replayed(folder, tmp_path / "replay")
    assert sc.config.replay == str(folder)
    for r in (0, 1):
        assert set(again[r]) == set(runs[r])
        for key, want in runs[r].items():
            np.testing.assert_array_equal(again[r][key], want, err_msg=f"run {r}: {key}")


def test_other_filter_settings_change_the_tracks_not_the_paths_or_the_data(recorded, tmp_path):
    folder, runs = recorded
    _, again = _replayed(folder, tmp_path / "replay", ["filter.acc_floor=1e-6", "monte_carlo.runs=1"])
    assert set(again) == {0}
    same = ["uav/states", "truth/xy", "planner/controls", "navigation/uav1/loc3d2", "corrected/uav2/loc3d2"]
    for key in same:  # the paths flown and what was measured along them
        np.testing.assert_array_equal(again[0][key], runs[0][key], err_msg=key)
    assert not np.allclose(again[0]["fused/pos2"][5:], runs[0]["fused/pos2"][5:])
    assert not np.allclose(again[0]["corrected/uav1/nees"][5:], runs[0]["corrected/uav1/nees"][5:])


@pytest.mark.parametrize(
    "override, words",
    [
        ("planner.horizon=5", ["planner.horizon = 5", "differs from the folder's 9", "only filter"]),
        ("time.duration=15", ["time.duration = 15.0", "differs"]),
        ('systematic="drawn"', ["systematic = 'drawn'", "differs"]),
        ("monte_carlo.seed=1", ["monte_carlo.seed = 1", "differs"]),
        ("monte_carlo.runs=3", ["monte_carlo.runs = 3", "has 2 runs", "1 to 2"]),
    ],
)
def test_what_decides_the_paths_or_the_draws_cannot_change(recorded, override, words):
    folder, _ = recorded
    with pytest.raises(ScenarioError) as e:
        replay(folder, [override])
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_a_folder_that_is_not_a_finished_run_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match="not the summary of a finished run folder"):
        replay(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps({"provenance": {}}))
    with pytest.raises(ScenarioError, match="not the summary of a finished run folder"):
        replay(tmp_path)


def test_a_missing_run_file_is_named(recorded, tmp_path):
    import shutil

    folder, _ = recorded
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    (copy / "runs" / "run-00001.npz").unlink()
    sc = replay(copy)
    with pytest.raises(Exception, match="no saved run of seed"):
        from scenarios.experiments import closed_loop

        closed_loop.run_batch(sc.config, [int(s) for s in _seeds(sc)])


def _seeds(sc):
    from scenarios.runner import run_seed

    return [run_seed(sc.config.monte_carlo.seed, r) for r in range(sc.config.monte_carlo.runs)]


def test_the_command_line_replays_into_its_own_folder(recorded, tmp_path, capsys):
    folder, runs = recorded
    out = tmp_path / "cli"
    assert main(["replay", str(folder), "--runs", "1", "--out", str(out), "--quiet", "--workers", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["provenance"]["config"]["replay"] == str(folder)
    assert summary["planner"]["replayed_from"] == str(folder)
    assert "Recorded planner, not solved again in this replay (sqp)" in capsys.readouterr().out
    assert main(["replay", str(folder), "--out", str(folder), "--quiet"]) == 2
    assert "the replayed folder itself" in capsys.readouterr().err
    assert main(["replay", str(folder), "--set", "planner.horizon=5", "--out", str(out / "x")]) == 2


def test_folders_made_before_schema_1_are_still_recognised_by_their_legacy_fingerprint():
    # recorded with the code of commit d7def05, before `replay` existed, and with the files' CV floor
    # (1e-6) and planner cost (no rate weight) of then: earlier run folders still resume, replot and replay
    old = ["filter.acc_floor=1e-6", "planner.rate_weight=0"]
    assert "900ec4401dfc6ae2" in load("paper-6.2a", old).fingerprints()
    assert "9fd217cd1a699f34" in load("paper-6.2b", [*old, 'filter.bias="consider"']).fingerprints()
    # the same for every key added since at the value that behaves as before it existed
    assert "900ec4401dfc6ae2" in load("paper-6.2a", [*old, 'correction.weights="covariance"']).fingerprints()
    assert "900ec4401dfc6ae2" not in load("paper-6.2a", [*old, 'correction.weights="paper"']).fingerprints()
    # the files' rate weight of today is a change of configuration
    assert "900ec4401dfc6ae2" not in load("paper-6.2a", old[:1]).fingerprints()


def test_a_folder_saved_before_the_budget_stop_record_resumes_and_replays(recorded, tmp_path):
    """Run files saved without ``planner/budget_stop`` (before it was recorded) are complete: a rerun
    into the folder computes nothing, reads the record as NaN and its summary says it is unknown, and
    a replay of the folder flies its paths again."""
    import shutil

    folder, runs = recorded
    old = tmp_path / "old"
    shutil.copytree(folder, old)
    for path in sorted((old / "runs").glob("run-*.npz")):
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files if k != "planner/budget_stop"}
        np.savez(path, **arrays)
    before = {p.name: p.read_bytes() for p in (old / "runs").glob("run-*.npz")}
    sc = load("paper-6.2a", SHORT)
    summary = run_scenario(sc, old, progress=False)
    assert {p.name: p.read_bytes() for p in (old / "runs").glob("run-*.npz")} == before  # nothing redone
    assert summary["planner"]["budget_stops"] is None
    again = load_runs(sc, old, 2)
    assert np.all(np.isnan(again[0]["planner/budget_stop"]))
    np.testing.assert_array_equal(again[0]["fused/pos2"], runs[0]["fused/pos2"])
    _, replayed = _replayed(old, tmp_path / "replay")
    np.testing.assert_array_equal(replayed[1]["fused/pos2"], runs[1]["fused/pos2"])
