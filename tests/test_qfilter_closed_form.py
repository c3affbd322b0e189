"""The Q-filter against closed forms and scipy: binomial coefficients, Q(j omega) of eq. 11, its -3 dB bandwidth,
the Tustin discretisation (computed afresh, not from the memo) and the validation of its parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, signal

from cosim.control import qfilter
from cosim.control.nominal import NominalAxis
from cosim.control.qfilter import (UmenoHoriQ, binomial_coefficients, discrete_frequency_response,
                                   discretise_tustin)
from cosim.errors import ConfigError


@pytest.fixture(autouse=True)
def fresh_memo():
    """Every test computes the discretisation itself, not a result memoised by an earlier one."""
    qfilter._discretise_tustin.cache_clear()
    yield
    qfilter._discretise_tustin.cache_clear()


@pytest.mark.parametrize("order", range(1, 8))
def test_binomial_coefficients_are_n_choose_k(order):
    assert binomial_coefficients(order) == tuple(float(math.comb(order, k)) for k in range(1, order + 1))
    q = UmenoHoriQ(order=order, relative_degree=1, tau_s=0.01)
    np.testing.assert_allclose(np.polyval(q.transfer_function()[1], -100.0), 0.0, atol=1e-12)  # (1 + tau s)^N


def test_eq_11_in_closed_form():
    """N = 4, r = 2: Q(s) = (1 + 4 tau s + 6 tau^2 s^2) / (1 + tau s)^4."""
    tau = 0.004
    q = UmenoHoriQ(order=4, relative_degree=2, tau_s=tau)
    omega = np.array([0, 1, 10, 100, 250, 1000, 10000])  # integers too
    s = 1j * omega * tau
    np.testing.assert_allclose(q.frequency_response(omega), (1 + 4 * s + 6 * s * s) / (1 + s) ** 4, rtol=1e-13)
    num, den = q.transfer_function()
    np.testing.assert_allclose(num, [6 * tau ** 2, 4 * tau, 1.0], rtol=1e-15)
    np.testing.assert_allclose(den, [tau ** 4, 4 * tau ** 3, 6 * tau ** 2, 4 * tau, 1.0], rtol=1e-15)


@pytest.mark.parametrize("order, r, tau", [(4, 2, 0.004), (3, 2, 0.015), (2, 2, 0.001), (5, 3, 0.01)])
def test_the_bandwidth_is_where_q_falls_to_minus_3_db(order, r, tau):
    q = UmenoHoriQ(order=order, relative_degree=r, tau_s=tau)
    exact = optimize.brentq(lambda w: abs(q.frequency_response(np.array([w]))[0]) - 1 / math.sqrt(2),
                            1e-3 / tau, 1e3 / tau)
    step = 10 ** (6 / 4000)  # the search grid's ratio
    assert exact <= q.bandwidth_rad_s() <= exact * step * (1 + 1e-12)


def test_q_times_the_inverse_plant_in_closed_form():
    axis = NominalAxis(J=4.36e-4, B=9.5e-3, K=0.49, lead_m_per_rad=0.02 / (2 * math.pi), u_max=10.0)
    q = UmenoHoriQ(order=4, relative_degree=2, tau_s=0.004)
    num, den = q.times_inverse_plant(axis)
    omega = np.array([1.0, 30.0, 300.0])
    s = 1j * omega
    inverse_plant = s * (axis.J * s + axis.B) / (axis.K * axis.lead_m_per_rad)
    np.testing.assert_allclose(np.polyval(num, s) / np.polyval(den, s), q.frequency_response(omega) * inverse_plant,
                               rtol=1e-12)
    with pytest.raises(ConfigError, match=r"Q·Pn\^-1 needs r >= 2 .*got r=1"):
        UmenoHoriQ(order=4, relative_degree=1).times_inverse_plant(axis)


@pytest.mark.parametrize("order, r, tau, T", [(4, 2, 0.004, 1e-3), (3, 2, 0.015, 1e-3), (2, 1, 0.002, 5e-4),
                                              (6, 3, 0.01, 2e-3)])
def test_tustin_equals_scipys_bilinear_transform(order, r, tau, T):
    q = UmenoHoriQ(order=order, relative_degree=r, tau_s=tau)
    num, den = q.transfer_function()
    num_z, den_z = discretise_tustin(num, den, T)
    ref_num, ref_den = signal.bilinear(num, den, fs=1.0 / T)
    ref_num = np.concatenate([np.zeros(len(ref_den) - len(ref_num)), ref_num]) / ref_den[0]
    np.testing.assert_allclose(num_z, ref_num, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(den_z, ref_den / ref_den[0], rtol=1e-9, atol=1e-12)
    assert den_z[0] == 1.0 and len(num_z) == len(den_z) == order + 1


def test_tustin_of_a_polynomial_of_lower_degree_and_of_a_constant():
    num_z, den_z = discretise_tustin([1.0], [1.0, 2.0], 0.1)  # 1/(s + 2): a first-order lag
    ref_num, ref_den = signal.bilinear([1.0], [1.0, 2.0], fs=10.0)
    np.testing.assert_allclose(num_z, ref_num / ref_den[0], rtol=1e-12)
    np.testing.assert_allclose(den_z, ref_den / ref_den[0], rtol=1e-12)
    np.testing.assert_allclose(discretise_tustin([3.0], [1.0], 0.1)[0], [3.0])
    with pytest.raises(ValueError, match="proper"):
        discretise_tustin([1.0, 0.0, 0.0], [1.0, 1.0], 0.1)


def test_the_discrete_response_equals_scipys_freqz():
    num_z, den_z = discretise_tustin(*UmenoHoriQ(order=4, relative_degree=2, tau_s=0.004).transfer_function(), 1e-3)
    omega = np.array([1.0, 50.0, 500.0, 3000.0])
    _, expected = signal.freqz(num_z, den_z, worN=omega * 1e-3)
    np.testing.assert_allclose(discrete_frequency_response(num_z, den_z, omega, 1e-3), expected, rtol=1e-12)


def test_the_discretised_q_matches_the_continuous_one_at_low_frequency_and_has_unit_dc_gain():
    q = UmenoHoriQ(order=4, relative_degree=2, tau_s=0.004)
    num_z, den_z = discretise_tustin(*q.transfer_function(), 1e-3)
    assert num_z.sum() / den_z.sum() == pytest.approx(1.0, rel=1e-12)
    w = np.array([10.0])
    assert discrete_frequency_response(num_z, den_z, w, 1e-3)[0] == pytest.approx(q.frequency_response(w)[0],
                                                                                  rel=1e-3)


@pytest.mark.parametrize("order", [1, 2])
def test_the_smallest_orders_are_accepted(order):
    q = UmenoHoriQ(order=order, relative_degree=1, tau_s=0.01)
    assert q.coefficients == binomial_coefficients(order)
    assert UmenoHoriQ(order=2, relative_degree=2).relative_degree == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"order": 0}, r"Q-filter order N must be a positive integer, got 0"),
    ({"order": 2.0}, r"Q-filter order N must be a positive integer, got 2.0"),
    ({"order": True}, r"Q-filter order N must be a positive integer, got True"),
    ({"order": 4, "relative_degree": 0}, r"Q-filter relative degree r must be an integer from 1 to N=4, got 0"),
    ({"order": 4, "relative_degree": 5}, r"relative degree r must be an integer from 1 to N=4, got 5"),
    ({"order": 4, "relative_degree": 2.0}, r"relative degree r must be an integer from 1 to N=4, got 2.0"),
    ({"order": 4, "relative_degree": True}, r"relative degree r must be an integer from 1 to N=4, got True"),
    ({"tau_s": 0.0}, r"time constant tau must be a positive number of seconds, got 0.0"),
    ({"tau_s": float("nan")}, r"time constant tau must be a positive number of seconds, got nan"),
    ({"coefficients": (1.0, 2.0)}, r"Q-filter needs N=4 coefficients a_1..a_N, got 2"),
    ({"coefficients": (4.0, 6.0, 4.0, 0.0)}, r"coefficients must be finite with a_N > 0, got \(4.0, 6.0, 4.0, 0.0\)"),
    ({"coefficients": (4.0, 6.0, 4.0, -1.0)}, r"coefficients must be finite with a_N > 0"),
    ({"coefficients": (4.0, float("inf"), 4.0, 1.0)}, r"coefficients must be finite with a_N > 0"),
    ({"coefficients": (0.0, 1.0, 0.0, 1.0)}, r"give an unstable denominator"),  # roots on the imaginary axis
    ({"order": 2, "relative_degree": 2, "coefficients": (0.0, 1.0)}, r"give an unstable denominator"),
    ({"order": 2, "relative_degree": 2, "coefficients": (-1.0, 1.0)}, r"give an unstable denominator"),
])
def test_bad_parameters_are_refused_naming_them(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        UmenoHoriQ(**kwargs)


def test_hurwitz_coefficients_other_than_the_binomial_are_accepted():
    q = UmenoHoriQ(order=2, relative_degree=2, coefficients=(math.sqrt(2.0), 1.0))  # Butterworth
    assert q.coefficients == (math.sqrt(2.0), 1.0)
    assert UmenoHoriQ(order=2, relative_degree=2, coefficients=(0.5, 0.5)).coefficients == (0.5, 0.5)
