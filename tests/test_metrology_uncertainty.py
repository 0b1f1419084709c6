"""The virtual CMM: point errors against exact and linear answers, the task uncertainty's S1 run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from errors import InputError
from errors.calibration import geometry_vector, predicted_tip_covariance
from errors.metrology import (MachineKnowledge, backlash_sigmas, distance_task, plane_task, sphere_task, task_errors,
                              task_uncertainty, touch_motion)
from kinematics import home_pose, load_geometry, trilateration_jacobians

G = load_geometry()
C = home_pose(G).tip
PROBE = G.probe


def _quiet(cov=None):
    return MachineKnowledge.from_calibration(G, np.zeros((21, 21)) if cov is None else cov, sigma_laser=0.0,
                                             sigma_encoder=0.0, sigma_pretravel=0.0)


def test_a_perfectly_known_machine_has_no_point_errors():
    task = sphere_task(C, 0.02)
    e = _quiet().point_errors(task.plan.recorded_centres(PROBE), task.plan.approach, np.random.default_rng(0), 3)
    assert np.max(np.abs(e)) <= 1e-13
    assert np.max(np.abs(task_errors(task, _quiet(), PROBE, np.random.default_rng(0), 3))) <= 1e-12


def test_parameter_errors_monte_carlo_against_linear_propagation():
    """Exact sampling of the 21 parameters vs J C J^T (errors.calibration.predicted_tip_covariance)."""
    sd = np.sqrt(np.diag(MachineKnowledge.from_table(G, "actual").covariance)).copy()
    sd[9:15] = 3e-6 / 0.15  # path slopes too, and correlations
    a = np.random.default_rng(11).normal(size=(21, 21))
    r = a @ a.T + 21 * np.eye(21)
    r /= np.sqrt(np.outer(np.diag(r), np.diag(r)))
    cov = sd[:, None] * r * sd[None, :]
    know = _quiet(cov)
    pts = C + np.array([[0.03, -0.02, 0.04], [-0.04, 0.03, -0.045]])
    m = 40_000
    e = know.point_errors(pts, np.tile([0, 0, -1.0], (2, 1)), np.random.default_rng(1), m)
    z, r = know.readings(pts)
    lin = predicted_tip_covariance(G, z, r, cov)
    for k in range(2):
        mc = np.cov(e[:, k].T)
        # the MC variances to their sampling error (sqrt(2/m) relative, 5 sigma), first order holds at um level
        assert np.allclose(np.diag(mc), np.diag(lin[k]), rtol=5 * np.sqrt(2 / m))


def test_laser_noise_monte_carlo_against_linear_propagation():
    know = MachineKnowledge.from_calibration(G, np.zeros((21, 21)), sigma_laser=1e-6, sigma_encoder=0.0,
                                             sigma_pretravel=0.0)
    pts = C + np.array([[0.02, 0.01, -0.03]])
    m = 40_000
    e = know.point_errors(pts, [[0, 0, -1.0]], np.random.default_rng(2), m)[:, 0]
    z, r = know.readings(pts)
    from kinematics import forward
    pose = forward(G, z)
    d_dl, _ = trilateration_jacobians(pose.tip, pose.pivots, pose.lengths)
    lin = 1e-12 * d_dl[0] @ d_dl[0].T
    assert np.allclose(np.diag(np.cov(e.T)), np.diag(lin), rtol=5 * np.sqrt(2 / m))


def test_the_backlash_lag_is_half_normal_along_each_motors_motion():
    """Backlash alone: the pivot lags its encoder by h >= 0 along the motor's motion (h one per motor
    and machine, |N(0, sigma_b)|): the errors map back, through the encoder mode's Jacobian, onto
    lags with the motion's sign, mean sqrt(2/pi) sigma_b and rms sigma_b, common to every touch
    with the same motion; reversing the approach reverses the error."""
    from kinematics import forward

    sb = 2e-7
    know = MachineKnowledge.from_calibration(G, np.zeros((21, 21)), sigma_laser=0.0, sigma_encoder=0.0,
                                             sigma_pretravel=0.0, sigma_backlash=sb)
    pts = C + np.array([[0.02, 0.01, -0.03], [0.021, 0.009, -0.03]])
    down = np.tile([0, 0, -1.0], (2, 1))
    s = know.motor_motion(pts - 1e-3 * down, pts)
    assert np.array_equal(s, -np.ones((2, 3)))  # a move down drives all three motors down
    m = 20_000
    e = know.point_errors(pts, down, np.random.default_rng(6), m)
    z, _ = know.readings(pts)

    def lags(k):  # err = x(z, l) - x(z - s h, l) = J s h to first order, J = d tip / d z with l held
        pose = forward(G, z[k])
        _, d_dp = trilateration_jacobians(pose.tip, pose.pivots, pose.lengths)
        path = (forward(G, z[k] + 1e-3).pivots - pose.pivots) / 1e-3  # each pivot's (straight) motor path
        return np.linalg.solve(np.einsum("kij,ij->ki", d_dp, path), e[:, k].T).T * s[k]

    lag = lags(0)
    assert np.min(lag) >= -1e-4 * sb  # never ahead of the encoder
    assert np.mean(lag) == pytest.approx(sb * math.sqrt(2 / math.pi), rel=0.02)
    assert np.sqrt(np.mean(lag ** 2)) == pytest.approx(sb, rel=0.02)
    assert np.allclose(lags(1), lag, atol=1e-3 * sb)  # the same lag at another touch: correlated
    up = know.point_errors(pts, -down, np.random.default_rng(6), m)
    assert np.allclose(up, -e, atol=1e-3 * sb)
    # the knowledge's split of em: random share f per reading, sqrt(1 - f) to the lag
    assert backlash_sigmas(3e-7, 0.25) == {"sigma_encoder": pytest.approx(1.5e-7), "sigma_backlash": pytest.approx(3e-7 * math.sqrt(0.75))}
    with pytest.raises(InputError, match="random share"):
        backlash_sigmas(3e-7, 1.5)
    with pytest.raises(InputError, match="motion"):
        know.point_errors(pts, down, np.random.default_rng(6), 3, motion=np.ones((3, 3)))


def test_a_unidirectional_calibrations_geometry_holds_the_upward_lag():
    """backlash_reference +1 (every calibration pose approached upward): a touch moving up has no lag
    error left, one moving down lags by 2h, twice the unreferenced lag of the same draw; the same
    draws otherwise (the same rng). A reference other than 0 / +-1 is refused."""
    sb = 2e-7
    kw = dict(sigma_laser=0.0, sigma_encoder=0.0, sigma_pretravel=0.0, sigma_backlash=sb)
    plain = MachineKnowledge.from_calibration(G, np.zeros((21, 21)), **kw)
    upward = MachineKnowledge.from_calibration(G, np.zeros((21, 21)), backlash_reference=1, **kw)
    assert upward.to_dict()["backlash_reference"] == 1.0 and plain.backlash_reference == 0.0
    pts = C + np.array([[0.02, 0.01, -0.03], [-0.01, 0.02, -0.02]])
    down = np.tile([0, 0, -1.0], (2, 1))
    up_moves = upward.point_errors(pts, -down, np.random.default_rng(3), 500)
    assert np.max(np.abs(up_moves)) <= 1e-15
    e_plain = plain.point_errors(pts, down, np.random.default_rng(3), 500)
    e_up = upward.point_errors(pts, down, np.random.default_rng(3), 500)
    assert np.max(np.abs(e_plain)) > 1e-8
    assert np.allclose(e_up, 2 * e_plain, rtol=0, atol=1e-5 * sb)  # to second order in h / L
    with pytest.raises(InputError, match="backlash_reference"):
        MachineKnowledge.from_calibration(G, np.zeros((21, 21)), backlash_reference=0.5, **kw)


def test_a_tasks_backlash_signs_come_from_its_probing_moves():
    """A plane probed downwards: every motor moves down at every touch; a bidirectional distance:
    the two touches move the motors opposite ways; the mean error holds the mean lag (the
    distance reads short: each end is recorded ahead of the ball along its approach)."""
    know = MachineKnowledge.from_calibration(G, np.zeros((21, 21)), sigma_laser=0.0, sigma_encoder=0.0,
                                             sigma_pretravel=0.0, sigma_backlash=2e-7)
    plane = plane_task(C + [0.01, 0.02, -0.03], (0, 0, 1.0), 9)
    assert np.array_equal(touch_motion(plane, know, PROBE), -np.ones((9, 3)))
    dist = distance_task(C - 0.03, C + 0.03, 0.01, 0.01)
    s = touch_motion(dist, know, PROBE)
    assert np.array_equal(s[0], -s[1]) and np.all(s != 0)
    e = task_errors(dist, know, PROBE, np.random.default_rng(7), 20_000)
    assert np.mean(e) < -10 * np.std(e) / np.sqrt(len(e))


def test_pretravel_variation_moves_points_along_the_approach_only():
    know = MachineKnowledge.from_calibration(G, np.zeros((21, 21)), sigma_laser=0.0, sigma_encoder=0.0,
                                             sigma_pretravel=1e-7)
    d = np.array([[0.6, 0.0, -0.8]])
    e = know.point_errors(C[None], d, np.random.default_rng(3), 20_000)[:, 0]
    assert np.max(np.abs(np.cross(e, d[0]))) <= 1e-13
    assert np.std(e @ d[0]) == pytest.approx(1e-7, rel=0.03)


def test_table_knowledge_follows_table_1():
    t = G.error_table("actual")
    k = MachineKnowledge.from_table(G, "actual")
    sd = np.sqrt(np.diag(k.covariance))
    assert np.allclose(sd[:9], t.es / 3) and np.allclose(sd[9:15], 0)
    assert np.allclose(sd[15:18], t.ed / 3 * np.sqrt(0.5)) and k.sigma_laser == pytest.approx(t.ed / 3 * np.sqrt(0.5))
    assert k.sigma_pretravel == pytest.approx(t.ep / 3)
    # the backlash: its random share per reading, the rest the lag's systematic draw (em's variance split)
    assert k.sigma_encoder == pytest.approx(t.em / 3 * np.sqrt(0.5)) and k.sigma_backlash == pytest.approx(t.em / 3 * np.sqrt(0.5))
    assert np.allclose(geometry_vector(k.geometry), geometry_vector(G))


def _uniform(geometry):
    import dataclasses

    return geometry.with_changes(error_tables={k: dataclasses.replace(v, distribution="uniform")
                                               for k, v in geometry.error_tables.items()})


def test_the_knowledge_follows_the_epsilon_sigma_rule_and_the_distribution():
    """u(x) = ErrorSources.standard_uncertainty(x) for every Table 1 value (epsilon / sqrt 3 for a
    uniform column), and the draws come from the column's distribution: uniform on +- sqrt(3) u."""
    from kinematics import standard_uncertainty

    g = _uniform(G)
    t = g.error_table("actual")
    k = MachineKnowledge.from_table(g, "actual")
    u = lambda x: standard_uncertainty(x, "uniform")  # noqa: E731
    sd = np.sqrt(np.diag(k.covariance))
    assert k.distribution == "uniform" and MachineKnowledge.from_table(G, "actual").distribution == "normal"
    assert np.allclose(sd[:9], u(t.es), rtol=1e-15) and np.allclose(sd[18:21], u(t.etheta) / g.home_leg_length)
    assert np.allclose(sd[15:18], u(t.ed) * np.sqrt(0.5), rtol=1e-15)
    assert k.sigma_laser == pytest.approx(u(t.ed) * np.sqrt(0.5), rel=1e-15)
    assert k.sigma_pretravel == k.sigma_ball == pytest.approx(u(t.ep), rel=1e-15)
    assert math.hypot(k.sigma_encoder, k.sigma_backlash) == pytest.approx(u(t.em), rel=1e-15)
    assert k.sigma_common_length == pytest.approx(u(np.hypot(t.eab, t.ecos)), rel=1e-15)
    # only the pre-travel on: the errors along the approach are uniform with that sigma
    only = MachineKnowledge(g, np.zeros((21, 21)), 0.0, 0.0, k.sigma_pretravel, distribution="uniform")
    task = plane_task(C, (0, 0, 1.0), 9)
    e = only.point_errors(task.plan.recorded_centres(PROBE), task.plan.approach, np.random.default_rng(1), 20_000)
    along = e[..., 2].ravel()
    assert np.max(np.abs(along)) <= t.ep * (1 + 1e-12) and along.std() == pytest.approx(u(t.ep), rel=0.02)
    assert np.max(np.abs(along)) > 0.99 * t.ep  # uniform: out to the half-width (a normal draw rarely is)
    with pytest.raises(InputError, match="diagonal"):
        MachineKnowledge(G, np.full((21, 21), 1e-14) + np.eye(21) * 1e-13, 0.0, 0.0, 0.0, distribution="uniform")


def test_bad_knowledge_is_refused():
    with pytest.raises(InputError, match="21 x 21"):
        MachineKnowledge.from_calibration(G, np.zeros((20, 20)), sigma_laser=0, sigma_encoder=0, sigma_pretravel=0)
    bad = np.zeros((21, 21))
    bad[0, 1] = 1e-12
    with pytest.raises(InputError, match="symmetric"):
        MachineKnowledge.from_calibration(G, bad, sigma_laser=0, sigma_encoder=0, sigma_pretravel=0)
    with pytest.raises(InputError, match="sigma_laser"):
        MachineKnowledge.from_calibration(G, np.zeros((21, 21)), sigma_laser=-1, sigma_encoder=0, sigma_pretravel=0)


def test_task_uncertainty_fixed_and_adaptive():
    know = MachineKnowledge.from_table(G, "actual")
    task = distance_task(C - 0.03, C + 0.03, 0.01, 0.01)
    fixed = task_uncertainty(task, know, PROBE, np.random.default_rng(4), trials=20_000, measured=task.true_value)
    assert fixed.U == 2 * fixed.u and fixed.trials == 20_000 and fixed.converged
    lo, hi = fixed.interval
    assert lo < fixed.value < hi and hi - lo == pytest.approx(2 * 1.96 * fixed.u, rel=0.05)
    adaptive = task_uncertainty(task, know, PROBE, np.random.default_rng(5), block=5_000, n_dig=1)
    assert adaptive.converged and adaptive.trials % 5_000 == 0 and adaptive.blocks >= 2
    assert adaptive.u == pytest.approx(fixed.u, rel=0.05)
    d = adaptive.to_dict()
    assert {"task", "value_m", "u_m", "U_k2_m", "interval_m", "trials"} <= set(d)
    with pytest.raises(InputError, match="trials"):
        task_uncertainty(task, know, PROBE, np.random.default_rng(0), trials=1)
    with pytest.raises(InputError, match="two blocks"):
        task_uncertainty(task, know, PROBE, np.random.default_rng(0), block=1000, max_trials=1500)


def test_the_probability_U_claims_is_its_trials_fraction_within_U():
    """coverage_probability: the fraction of the run's own errors within U of their mean, for a
    fixed run (the same rng regenerates the errors) and an adaptive one (all blocks); near
    P(|z| <= 2) = 0.9545 for this near-normal distance task."""
    know = MachineKnowledge.from_table(G, "actual")
    task = distance_task(C - 0.03, C + 0.03, 0.01, 0.01)
    fixed = task_uncertainty(task, know, PROBE, np.random.default_rng(4), trials=20_000)
    readings = know.readings(task.plan.recorded_centres(PROBE))
    e = task_errors(task, know, PROBE, np.random.default_rng(4), 20_000, readings)
    assert np.mean(e) == pytest.approx(fixed.mean_error, rel=1e-12, abs=1e-18)
    assert fixed.coverage_probability == np.count_nonzero(np.abs(e - np.mean(e)) <= fixed.U) / e.size
    assert abs(fixed.coverage_probability - math.erf(2 / math.sqrt(2))) <= 4 * math.sqrt(0.0455 * 0.9545 / 20_000)
    adaptive = task_uncertainty(task, know, PROBE, np.random.default_rng(5), block=5_000, n_dig=1)
    rng = np.random.default_rng(5)
    blocks = np.concatenate([task_errors(task, know, PROBE, rng, 5_000, readings) for _ in range(adaptive.blocks)])
    assert adaptive.coverage_probability == np.count_nonzero(
        np.abs(blocks - adaptive.mean_error) <= adaptive.U) / blocks.size
    assert fixed.to_dict()["coverage_probability_of_U"] == fixed.coverage_probability


def test_task_values_of_perfect_points():
    for task in (sphere_task(C, 0.02, 9), distance_task(C - 0.02, C + 0.03, 0.01, 0.01),
                 plane_task(C + [0.01, 0.02, -0.03], (0.2, 0.1, 1.0), 7)):
        v = task.value(task.plan.recorded_centres(PROBE), PROBE)
        assert abs(v - task.true_value) <= 1e-13
