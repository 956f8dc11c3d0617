"""The redesigned scenario layer reproduces the summaries recorded before it (same seeds, same numbers)."""

import json
from pathlib import Path

import numpy as np
import pytest

from scenarios.experiments import tracking
from scenarios.runner import run_scenario, run_seed
from scenarios.scenario import load

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "pre_redesign.json").read_text())


@pytest.mark.parametrize("case", sorted(FIXTURE["attitude"]))
def test_section_6_1_summaries_are_unchanged(case, tmp_path):
    ref = FIXTURE["attitude"][case]
    summary = run_scenario(load(ref["scenario"], ref["overrides"]), tmp_path, progress=False)
    assert summary["per_uav"] == ref["per_uav"]  # exactly: same arithmetic in the same order


def test_the_demo_runs_are_unchanged():
    ref = FIXTURE["demo"]
    cfg = load("tracking-1uav", ref["overrides"]).config
    for r, v in ref["runs"].items():
        res = tracking.run_once(cfg, run_seed(ref["base_seed"], int(r)))
        np.testing.assert_array_equal(res["est_xy"][-1], v["est_xy_final"])
        np.testing.assert_array_equal(res["est_xy"][200], v["est_xy_200"])
        np.testing.assert_array_equal(res["mu"][-1], v["mu_final"])
        np.testing.assert_array_equal(res["uav_xy"][-1, 0], v["uav_xy_final"])


PIN = json.loads((Path(__file__).parent / "fixtures" / "closed_loop_pin.json").read_text())


@pytest.mark.parametrize("case", sorted(PIN["cases"]))
def test_the_closed_loop_is_unchanged(case):
    from scenarios.experiments import closed_loop

    ref = PIN["cases"][case]
    out = closed_loop.run_once(load(ref["scenario"], ref["overrides"]).config, run_seed(0, ref["seed_run"]))
    assert set(ref["arrays"]) <= set(out)
    for key, want in ref["arrays"].items():
        # the solvers' iterates may differ in the last bits if an expression graph is rebuilt in
        # another order; anything more is a change of behaviour
        np.testing.assert_allclose(out[key], want, rtol=1e-9, atol=1e-9, err_msg=key)
