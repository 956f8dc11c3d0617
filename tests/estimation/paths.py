"""Flight paths and constants shared by the flight, MARG, frame-conversion and Madgwick tests."""

import numpy as np

from estimation import flight

RATE = 20.0
DT = 1.0 / RATE
T100 = np.arange(2001) * DT  # 100 s at 20 Hz, the paper's section 6.1(c) window
G0 = flight.STANDARD_GRAVITY
NO_WHITE_NOISE = dict(gyro_noise_density=0.0, accel_noise_density=0.0, mag_noise_std=0.0)


def paper_61c_path(t=T100):
    """UAV (5, 10, 2) km -> (5, 15, 2) km in 1000 s: 5 m/s due north, level."""
    _, vel = flight.straight_line(t, [5e3, 10e3, 2e3], [5e3, 15e3, 2e3], 1000.0)
    return flight.flight_attitude(t, vel)


def wobble(t):
    """Heading north with a few degrees of yaw/pitch/roll oscillation, on a constant-velocity line."""
    amp = np.deg2rad([3.0, 2.0, 4.0])
    freq = np.array([0.05, 0.07, 0.11])
    att = np.array([np.pi / 2, 0.0, 0.0]) + amp * np.sin(2 * np.pi * freq * t[:, None] + np.array([0, 1, 2]))
    return att, np.zeros((t.size, 3))


def left_turn(t, speed=30.0, rate=0.03):
    psi = rate * t
    vel = np.column_stack([-speed * np.sin(psi), speed * np.cos(psi), np.zeros_like(t)])
    return flight.flight_attitude(t, vel)


def random_attitudes(rng, n=200):
    return np.column_stack(
        [rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)]
    )


def rodrigues(w):
    """exp([w]x) written out, independent of scipy."""
    a = np.linalg.norm(w)
    if a == 0.0:
        return np.eye(3)
    k = w / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
