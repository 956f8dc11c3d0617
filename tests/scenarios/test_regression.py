"""The redesigned scenario layer reproduces the summaries recorded before it (same seeds, same numbers).

Same numbers up to the last digits: on one installation they are bit-identical, but another release
of numpy, scipy or their LAPACK moves them by ~1e-8 relative (the navigation localisation amplifies
rounding over a run); a change of behaviour moves them by 1e-3 or more. Hence :data:`RTOL`.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from scenarios.experiments import tracking
from scenarios.runner import run_scenario, run_seed
from scenarios.scenario import load

RTOL = 1e-6


def assert_close(got, want, path=""):
    """Nested dicts and lists of numbers equal to :data:`RTOL`; everything else exactly. A summary
    may carry metrics added since the recording; every recorded one must be reproduced."""
    if isinstance(want, dict):
        assert set(want) <= set(got), path
        for k in want:
            assert_close(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_close(g, w, f"{path}[{i}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=RTOL, abs=1e-12), path
    else:
        assert got == want, path


FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "pre_redesign.json").read_text())


@pytest.mark.parametrize("case", sorted(FIXTURE["attitude"]))
def test_section_6_1_summaries_are_unchanged(case, tmp_path):
    ref = FIXTURE["attitude"][case]
    summary = run_scenario(load(ref["scenario"], ref["overrides"]), tmp_path, progress=False)
    assert_close(summary["per_uav"], ref["per_uav"])


def test_the_demo_runs_are_unchanged():
    ref = FIXTURE["demo"]
    cfg = load("tracking-1uav", ref["overrides"]).config
    for r, v in ref["runs"].items():
        res = tracking.run_once(cfg, run_seed(ref["base_seed"], int(r)))
        np.testing.assert_allclose(res["est_xy"][-1], v["est_xy_final"], rtol=RTOL)
        np.testing.assert_allclose(res["est_xy"][200], v["est_xy_200"], rtol=RTOL)
        np.testing.assert_allclose(res["mu"][-1], v["mu_final"], rtol=RTOL)
        np.testing.assert_allclose(res["uav_xy"][-1, 0], v["uav_xy_final"], rtol=RTOL)


PIN = json.loads((Path(__file__).parent / "fixtures" / "closed_loop_pin.json").read_text())


@pytest.mark.parametrize("case", sorted(PIN["cases"]))
def test_the_closed_loop_is_unchanged(case):
    from scenarios.experiments import closed_loop

    ref = PIN["cases"][case]
    out = closed_loop.run_once(load(ref["scenario"], ref["overrides"]).config, run_seed(0, ref["seed_run"]))
    assert set(ref["arrays"]) <= set(out)
    for key, want in ref["arrays"].items():
        # the solvers' iterates may also differ in the last bits if an expression graph is rebuilt
        # in another order; anything more is a change of behaviour
        np.testing.assert_allclose(out[key], want, rtol=RTOL, atol=1e-9, err_msg=key)
