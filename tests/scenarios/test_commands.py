"""The smoothness of the planner's commands: the closed loop's ``command_variation``."""

import numpy as np
import pytest

from nmpc.uav import UavConfig
from scenarios.experiments.common import command_variation

UAV = UavConfig(v0=100.0, dv_max=10.0, omega_max=0.35)
T = np.arange(0.0, 10.5, 0.5)  # 21 samples, 20 controls


def _controls(v, w):
    return np.stack([np.broadcast_to(v, (3, 20, 2)), np.broadcast_to(w, (3, 20, 2))], axis=-1)


def test_constant_commands_vary_by_nothing():
    assert command_variation(_controls(105.0, -0.1), UAV, T, 0.0) == {"speed": 0.0, "turn_rate": 0.0}


def test_a_jump_between_the_bounds_every_step_is_one():
    sign = np.where(np.arange(20) % 2 == 0, 1.0, -1.0)[None, :, None]
    got = command_variation(_controls(100.0 + 10.0 * sign, 0.35 * sign), UAV, T, 0.0)
    assert got == pytest.approx({"speed": 1.0, "turn_rate": 1.0})


def test_a_ramp_and_the_transient():
    ramp = (0.01 * np.arange(20))[None, :, None]  # 0.01 rad/s a step: 0.01 / 0.7 of the range
    assert command_variation(_controls(100.0, ramp), UAV, T, 0.0)["turn_rate"] == pytest.approx(0.01 / 0.7)
    step = np.where(np.arange(20) >= 10, 0.35, -0.35)[None, :, None]  # one jump, at t = 5 s
    got = command_variation(_controls(100.0, step), UAV, T, 5.5)  # the jump left out
    assert got["turn_rate"] == 0.0
    got = command_variation(_controls(100.0, step), UAV, T, 5.0)  # 1 jump in the 10 changes from t = 5 s
    assert got["turn_rate"] == pytest.approx(0.1)
