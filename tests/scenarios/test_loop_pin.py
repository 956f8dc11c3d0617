"""The closed loop and the tracking loop reproduce the runs recorded before they became steppers
(``fixtures/loop_pin.npz``, recorded by ``fixtures/record_loop_pin.py``): every per-run array of
every case, the planner's wall times excepted (an output added since is not in the pin)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from record_loop_pin import CASES, run  # noqa: E402

PIN = Path(__file__).parent / "fixtures" / "loop_pin.npz"
#: rounding only: the same operations in another order; a change of behaviour moves them by far more
RTOL, ATOL = 1e-7, 1e-9
TIMES = ("solve_ms",)


def _recorded(case, r):
    prefix = f"{case}|{r}|"
    with np.load(PIN) as z:
        return {k[len(prefix) :]: z[k] for k in z.files if k.startswith(prefix)}


@pytest.mark.parametrize("case, r", [(c, r) for c, (_, _, runs) in CASES.items() for r in runs])
def test_the_loop_reproduces_the_recorded_run(case, r):
    want = _recorded(case, r)
    got = run(case, r)
    assert set(want) <= set(got), set(want) - set(got)  # outputs added since the recording are not pinned
    for key, w in want.items():
        if key.split("/")[-1] in TIMES:
            continue
        np.testing.assert_allclose(got[key], w, rtol=RTOL, atol=ATOL, err_msg=key)
