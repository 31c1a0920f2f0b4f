"""Metrics: power, CoT (linear, dimensionless, generalized), circle and tracking errors."""

import numpy as np
import pytest

from egait import metrics


def test_mechanical_power_counts_negative_work_as_positive():
    tau = np.array([[1.0, -2.0], [2.0, 0.5]])
    qd = np.array([[3.0, 4.0], [-3.0, -2.0]])
    # |1·3| + |−2·4| = 11, |2·−3| + |0.5·−2| = 7
    np.testing.assert_allclose(metrics.mechanical_power(tau, qd), [11.0, 7.0])
    assert metrics.mechanical_power(np.ones((5, 3, 12)), np.ones((5, 3, 12))).shape == (5, 3)


def test_cost_of_transport_is_energy_over_distance():
    assert metrics.cost_of_transport(100.0, 2.0) == pytest.approx(50.0)
    # 200 J over 4 m in two 1 s steps: 50 J/m (the mean of P/v would be 66.7)
    assert metrics.cost_of_transport([100.0, 100.0], [1.0, 3.0]) == pytest.approx(50.0)
    assert np.isnan(metrics.cost_of_transport([100.0, 100.0], [0.0, 0.0]))


def test_dimensionless_cot():
    # 50 J/m / (10 kg · 10 m/s²) = 0.5
    assert metrics.dimensionless_cot(100.0, 2.0, mass=10.0, g=10.0) == pytest.approx(0.5)
    assert metrics.dimensionless_cot(100.0, 2.0, mass=10.0) == pytest.approx(50.0 / 98.1)


def test_generalized_cot_converts_yaw_to_distance():
    # Eq. (4): σ_z/σ_x = 500/1000, so 2 rad/s of spinning is 1 generalized m/s
    np.testing.assert_allclose(metrics.generalized_speed([0.0, 1.0], [2.0, -2.0]), [1.0, 2.0])
    assert metrics.generalized_cot(100.0, 0.0, 2.0) == pytest.approx(100.0)
    # no yaw: the plain CoT
    assert metrics.generalized_cot([80.0, 120.0], [1.0, 1.0], 0.0) == metrics.cost_of_transport(
        [80.0, 120.0], [1.0, 1.0]
    )
    # σ_z = 0 ignores the rotation
    assert np.isnan(metrics.generalized_cot(100.0, 0.0, 2.0, sigma_z=0.0))
    assert metrics.generalized_cot(100.0, -0.5, 1.0, sigma_x=1.0, sigma_z=1.0) == pytest.approx(100.0 / 1.5)


def test_circle_error_of_a_wider_circle_is_constant():
    centre = np.array([1.0, -2.0])
    theta = np.linspace(0, np.pi, 101)  # a semicircle, as Sec. IV-C
    traj = np.stack([centre[0] + 2.1 * np.cos(theta), centre[1] + 2.1 * np.sin(theta), np.full_like(theta, 0.3)], 1)
    e = metrics.circle_error(traj, centre, 2.0)
    np.testing.assert_allclose(e, 0.1, atol=1e-12)
    np.testing.assert_allclose(metrics.circle_error(traj[:, :2], centre, 2.0), e)
    acc = metrics.accumulated_error(e)
    np.testing.assert_allclose(acc, 0.1 * np.arange(1, 102), atol=1e-9)
    # inside the circle the error is the same distance
    inside = centre + 1.9 * np.stack([np.cos(theta), np.sin(theta)], 1)
    np.testing.assert_allclose(metrics.circle_error(inside, centre, 2.0), 0.1, atol=1e-12)


def test_swept_angle_of_a_semicircle_a_standstill_and_a_clockwise_turn():
    centre = np.array([1.0, -2.0])
    theta = np.linspace(0.3, 0.3 + np.pi, 101)
    ccw = centre + 2.0 * np.stack([np.cos(theta), np.sin(theta)], 1)
    assert metrics.swept_angle(ccw, centre) == pytest.approx(np.pi)
    assert metrics.swept_angle(ccw[::-1], centre) == pytest.approx(-np.pi)
    assert metrics.swept_angle(np.repeat(ccw[:1], 50, 0), centre) == 0.0
    # more than one turn unwraps past ±π
    theta = np.linspace(0, 3 * np.pi, 301)
    assert metrics.swept_angle(centre + np.stack([np.cos(theta), np.sin(theta)], 1), centre) == pytest.approx(3 * np.pi)


def test_fit_circle_recovers_an_arc_and_calls_a_line_infinitely_wide():
    # a quarter arc of radius 2.2 about (0.3, 1.7), with a height column that is ignored
    theta = np.linspace(-np.pi / 2, 0.0, 50)
    arc = np.stack([0.3 + 2.2 * np.cos(theta), 1.7 + 2.2 * np.sin(theta), np.full_like(theta, 0.3)], 1)
    centre, radius = metrics.fit_circle(arc)
    np.testing.assert_allclose(centre, [0.3, 1.7], atol=1e-9)
    assert radius == pytest.approx(2.2, abs=1e-9)
    # three points fix a circle: (0, 0), (2, 0), (0, 2) lie on the circle about (1, 1) of radius √2
    centre, radius = metrics.fit_circle([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(centre, [1.0, 1.0], atol=1e-12)
    assert radius == pytest.approx(np.sqrt(2.0))
    for degenerate in (np.stack([np.linspace(0, 3, 20), 0.5 * np.linspace(0, 3, 20)], 1), np.ones((10, 2))):
        centre, radius = metrics.fit_circle(degenerate)
        assert radius == np.inf and np.all(np.isnan(centre))


def test_circle_radius_of_the_paper_command():
    assert metrics.circle_radius(1.0, 0.5) == pytest.approx(2.0)


def test_tracking_error():
    cmd = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    ach = np.array([[0.8, 0.1], [1.0, -0.1], [1.2, 0.1], [0.6, -0.1]])
    r = metrics.tracking_error(cmd, ach)
    np.testing.assert_allclose(r.mean_command, [1.0, 0.0])
    np.testing.assert_allclose(r.mean_achieved, [0.9, 0.0])
    np.testing.assert_allclose(r.mean_abs, [(0.2 + 0 + 0.2 + 0.4) / 4, 0.1])
    np.testing.assert_allclose(r.rms, [np.sqrt((0.04 + 0 + 0.04 + 0.16) / 4), 0.1])
    np.testing.assert_allclose(r.bias, [-0.1, 0.0], atol=1e-12)
    assert metrics.tracking_error([1.0, 1.0], [0.5, 1.5]).mean_abs.shape == (1,)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: metrics.dimensionless_cot(10.0, 1.0, mass=0.0), "mass must be > 0"),
        (lambda: metrics.dimensionless_cot(10.0, 1.0, mass=-3.0), "mass must be > 0"),
        (lambda: metrics.dimensionless_cot(10.0, 1.0, mass=12.0, g=0.0), "g must be > 0"),
        (lambda: metrics.cost_of_transport(-1.0, 1.0), "power must be >= 0"),
        (lambda: metrics.cost_of_transport(1.0, -1.0), "speed must be >= 0"),
        (lambda: metrics.cost_of_transport([1.0, np.nan], 1.0), "power must be finite"),
        (lambda: metrics.mechanical_power(np.ones(12), np.ones(11)), "same shape"),
        (lambda: metrics.generalized_speed(1.0, 1.0, sigma_x=0.0), "sigma_x must be > 0"),
        (lambda: metrics.generalized_speed(1.0, 1.0, sigma_z=-1.0), "sigma_z must be >= 0"),
        (lambda: metrics.circle_error(np.zeros((5, 2)), [0.0, 0.0], 0.0), "radius must be > 0"),
        (lambda: metrics.circle_error(np.zeros(5), [0.0, 0.0], 1.0), "positions must have shape"),
        (lambda: metrics.circle_error(np.zeros((5, 2)), [0.0], 1.0), "centre must have"),
        (lambda: metrics.circle_radius(1.0, 0.0), "yaw_rate must be non-zero"),
        (lambda: metrics.accumulated_error(np.zeros((3, 2))), "error must have shape"),
        (lambda: metrics.fit_circle(np.zeros((2, 2))), "at least 3 samples"),
        (lambda: metrics.tracking_error(np.zeros(3), np.zeros(4)), "same shape"),
    ],
)
def test_validation_errors_name_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
