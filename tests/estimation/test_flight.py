"""Tests for the truth along a flight path (estimation/flight.py)."""

import numpy as np

from estimation import flight, marg
from estimation.frames import rotation

from .paths import G0, T100, left_turn, paper_61c_path


def test_level_unaccelerated_flight_has_specific_force_plus_g_body_up():
    att, acc = paper_61c_path(T100[:5])
    np.testing.assert_allclose(att, np.tile([np.pi / 2, 0, 0], (5, 1)), atol=1e-15)
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)
    np.testing.assert_allclose(flight.specific_force_body(att, acc), np.tile([0, 0, G0], (5, 1)), atol=1e-12)
    # ahrs' accelerometer sign, FRD: +g along body down (it points along gravity)
    _, accel, _ = marg.simulate_marg(T100[:5], att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    np.testing.assert_allclose(accel, np.tile([0, 0, G0], (5, 1)), atol=1e-12)


def test_coordinated_left_turn_banks_left_wing_down_without_side_force():
    speed, rate = 30.0, 0.03
    att, acc = left_turn(T100, speed, rate)
    inner = slice(1, -1)  # np.gradient is one-sided at the ends
    np.testing.assert_allclose(att[inner, 2], -np.arctan(speed * rate / G0), atol=1e-6)
    left_wing = rotation(att[inner])[:, :, 1]  # body +y in ENU
    assert np.all(left_wing[:, 2] < 0)  # the left wing points down
    f = flight.specific_force_body(att[inner], acc[inner])
    np.testing.assert_allclose(f[:, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), np.hypot(G0, speed * rate), rtol=1e-6)
