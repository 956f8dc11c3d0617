"""Run folders' figures are drawn only by the tests that check them (``@pytest.mark.figures``): a
folder's figures take 0.3-0.7 s each to draw, most of the time of a short test run. Fixtures of a
wider scope (computed before any test's marker is seen) draw none either."""

import pytest

from scenarios import runner

_draw = runner.draw_figures
_drawing = {"on": False}


def _draw_when_checked(*args):
    return _draw(*args) if _drawing["on"] else []


@pytest.fixture(scope="session", autouse=True)
def _figures_only_where_checked():
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "draw_figures", _draw_when_checked)
        yield


@pytest.fixture(autouse=True)
def _figures_of_this_test(request):
    _drawing["on"] = request.node.get_closest_marker("figures") is not None
    yield
    _drawing["on"] = False
