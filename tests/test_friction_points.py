"""The jog estimator on records built by hand: its mean force is the command times the force constant less the
inertia and the spring, and its stated standard error is the one of a mean of N samples, sigma / sqrt(N)."""

from __future__ import annotations

import types

import numpy as np
import pytest

from cosim.identification.estimators import friction_points
from cosim.identification.experiments import Window

STEP_S = 1e-3
KF = 50.0  # N/V


def record(windows_u, speeds, accel=0.0, x_start=0.0, samples=5000):
    """Jog windows one after the other: command ``u`` per window, the position a parabola of ``speed`` and
    ``accel`` about each window's centre (the windows are independent: the estimator fits each one)."""
    u, x, windows = [], [], []
    t0 = 0.0
    for u_window, speed in zip(windows_u, speeds):
        tau = (np.arange(samples) - (samples - 1) / 2) * STEP_S
        u.append(u_window)
        x.append(x_start + speed * tau + 0.5 * accel * tau ** 2)
        windows.append(Window("jog", t0, t0 + samples * STEP_S, speed))
        t0 += samples * STEP_S
    u, x = np.concatenate(u), np.concatenate(x)
    t = np.arange(len(u)) * STEP_S
    fake = types.SimpleNamespace(data={"time": t}, step_s=STEP_S, profile=types.SimpleNamespace(windows=windows),
                                 column=lambda name: {"u": u, "position": x}[name],
                                 indices=lambda w: slice(round(w.start_s / STEP_S), round(w.end_s / STEP_S)))
    fake.u, fake.x = u, x
    return fake


def test_the_mean_force_of_a_window_is_the_command_times_the_force_constant():
    rng = np.random.default_rng(5)
    commands = [0.2 + 0.01 * rng.standard_normal(5000), -0.3 + 0.01 * rng.standard_normal(5000)]
    points = friction_points(record(commands, [0.01, -0.02]), KF)
    np.testing.assert_allclose(points.force_N, [KF * commands[0].mean(), KF * commands[1].mean()], rtol=1e-12)
    np.testing.assert_allclose(points.velocity_m_s, [0.01, -0.02], rtol=1e-9)


def test_the_stated_standard_error_is_sigma_over_the_root_of_the_samples():
    """White noise of sigma on the command: the standard error of the window's mean force is K sigma / sqrt(N);
    averaged over 40 windows the stated value must agree within 10 % (its scatter is about 6 % per window)."""
    rng = np.random.default_rng(11)
    sigma, n = 0.02, 5000
    commands = [0.1 + sigma * rng.standard_normal(n) for _ in range(40)]
    points = friction_points(record(commands, [0.01] * 40, samples=n), KF)
    assert np.mean(points.force_std_N) == pytest.approx(KF * sigma / np.sqrt(n), rel=0.10)
    # and it is the scatter of the means over repeated windows
    assert np.std(points.force_N, ddof=1) == pytest.approx(np.mean(points.force_std_N), rel=0.25)


def test_the_inertia_and_the_spring_are_taken_off_the_force():
    """A window still accelerating (a = 0.5 m/s^2) on a 20 kg axis: m a = 10 N is not friction; a spring of
    1e4 N/m, 2 mm from the start at the window's centre (half a step on: the held command), is not either."""
    commands = [np.full(4000, 0.4)]
    plain = friction_points(record(commands, [0.0], accel=0.5, samples=4000), KF, mass_kg=20.0)
    assert plain.force_N[0] == pytest.approx(KF * 0.4 - 20.0 * 0.5, rel=1e-9)
    sprung = record(commands, [0.01], samples=4000)
    points = friction_points(sprung, KF, ground_stiffness_N_m=1e4)
    x = sprung.x
    travel = np.mean(x + 0.5 * 0.01 * STEP_S - x[0])  # from the record's start, half a step on
    assert travel == pytest.approx(0.01 * 4000 * STEP_S / 2, rel=1e-3)
    assert points.force_N[0] == pytest.approx(KF * 0.4 - 1e4 * travel, rel=1e-9)


def test_a_window_of_fewer_than_ten_samples_is_no_jog_point():
    short = record([np.full(9, 0.1)], [0.01], samples=9)
    assert len(friction_points(short, KF).force_N) == 0


def test_the_velocity_of_an_accelerating_window_is_the_one_at_its_centre():
    points = friction_points(record([np.full(3000, 0.1)], [0.01], accel=0.5, x_start=0.2, samples=3000), KF)
    assert points.velocity_m_s[0] == pytest.approx(0.01, rel=1e-9)
    assert points.force_N[0] == pytest.approx(KF * 0.1, rel=1e-12)  # no mass given: no inertia taken off


def test_a_window_of_ten_samples_is_a_point_and_a_short_one_does_not_end_the_reading():
    both = record([np.full(10, 0.1), np.full(10, 0.2)], [0.01, 0.01], samples=10)
    both.profile.windows[0] = type(both.profile.windows[0])("jog", 0.0, 9 * STEP_S, 0.01)
    np.testing.assert_allclose(friction_points(both, KF).force_N, [KF * 0.2])


def test_only_jog_windows_are_read():
    jog = record([np.full(100, 0.1), np.full(100, 0.3)], [0.01, 0.02], samples=100)
    jog.profile.windows[0] = Window("reversal", jog.profile.windows[0].start_s, jog.profile.windows[0].end_s, 0.01)
    points = friction_points(jog, KF)
    np.testing.assert_allclose(points.force_N, [KF * 0.3])
