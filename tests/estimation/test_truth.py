import numpy as np
import pytest

from estimation.truth import TurnWindow, coordinated_turn_truth


def test_straight_truth_is_exact_constant_velocity():
    t, X = coordinated_turn_truth(0.0, 0.0, 10.0, -5.0, 0.5, 100)
    np.testing.assert_allclose(X[:, 0], 10.0 * t, atol=1e-9)
    np.testing.assert_allclose(X[:, 3], -5.0 * t, atol=1e-9)
    assert np.all(X[:, [2, 5]] == 0)


def test_turn_keeps_speed_and_follows_the_circle():
    v, w, T = 14.0, np.deg2rad(0.2), 0.5
    t, X = coordinated_turn_truth(0.0, 0.0, v, 0.0, T, 400, [(0.0, 1000.0, w)])
    speed = np.hypot(X[:, 1], X[:, 4])
    np.testing.assert_allclose(speed, v, rtol=1e-12)
    # circle of radius v/w centred at (0, v/w) for a left turn from heading east
    rad = np.hypot(X[:, 0], X[:, 3] - v / w)
    np.testing.assert_allclose(rad, v / w, rtol=1e-9)
    # centripetal acceleration of magnitude v w, pointing to the centre
    np.testing.assert_allclose(np.hypot(X[:, 2], X[:, 5]), v * w, rtol=1e-12)
    heading = np.unwrap(np.arctan2(X[:, 4], X[:, 1]))
    np.testing.assert_allclose(heading, w * t, atol=1e-9)


def test_windows_split_inside_a_step():
    w = 0.01
    _, X = coordinated_turn_truth(0, 0, 10, 0, 1.0, 10, [TurnWindow(start=2.5, end=7.25, rate=-w)])
    heading = np.arctan2(X[-1, 4], X[-1, 1])
    assert heading == pytest.approx(-w * 4.75, abs=1e-12)


def test_bad_window_is_rejected():
    with pytest.raises(ValueError, match=r"end = 2 s: must be after start \(5 s\)"):
        coordinated_turn_truth(0, 0, 1, 0, 1.0, 5, [(5.0, 2.0, 0.1)])
