"""The identification from the fused residuals (errors.calibration.fused_residuals): its Jacobian
against central differences, its tie to the fused estimator, noise-free recovery with and without
the master CMM, the parameters the readings alone cannot see held and reported, and the twin."""

import numpy as np
import pytest

from errors import IdentificationError
from errors.calibration import (FUSED_RESIDUALS, GEOMETRY_PARAMETER_NAMES as NAMES, CalibrationData, calibrate,
                                fused_calibrate, fused_identifiability, fused_residuals, geometry_from_vector,
                                geometry_vector, parameter_scale, predict)
from kinematics import forward, fuse, lengths_from_lasers, load_geometry

NOMINAL = load_geometry()
SCALE = parameter_scale(NOMINAL)
SIG_CMM, SIG_LASER, SIG_ENC = 1e-6, 12e-6, 0.3e-6  # the actual table's CMM, laser and encoder noise, about


def _truth(seed):
    rng = np.random.default_rng(seed)
    dv = np.concatenate([rng.normal(0, 20e-6, 9), rng.normal(0, 1e-4, 6), rng.normal(0, 50e-6, 3),
                         rng.normal(0, 1.6e-4, 3)])
    return geometry_from_vector(NOMINAL, geometry_vector(NOMINAL) + dv)


def _poses(seed, n=40):
    z = np.random.default_rng(seed).uniform(-0.12, 0.12, (int(1.5 * n), 3))
    return z[forward(NOMINAL, z, strict=False).ok][:n]


def _data(truth, z, rng=None, bore=None):
    tip, las = predict(truth, z, bore)
    enc = z
    if rng is not None:
        tip = tip + rng.normal(0, SIG_CMM, tip.shape)
        las = las + rng.normal(0, SIG_LASER, las.shape)
        enc = z + rng.normal(0, SIG_ENC, z.shape)
    return CalibrationData(enc, las, tip, SIG_CMM, SIG_LASER, SIG_ENC)


@pytest.mark.parametrize("bore", [None, "on"])
def test_the_residuals_jacobian_matches_central_differences(bore):
    g, z = _truth(1), _poses(2, 6)
    b = None if bore is None else np.random.default_rng(3).normal(0, 15e-6, 6)
    data = _data(_truth(4), z, np.random.default_rng(5), b)  # another machine: residuals of tens of um
    states = z + np.random.default_rng(6).normal(0, 1e-5, z.shape)
    res, jt, jz = fused_residuals(g, data, states, bore=b)
    assert res.shape == (6, 9) and np.max(np.abs(res[:, 3:])) > 1e-6  # the residuals are not trivially zero
    v = geometry_vector(g)
    # with bore offsets every column is itself a central difference (of the Newton closure): a sample
    columns = range(jt.shape[-1]) if b is None else [0, 7, 11, 16, 19] + list(range(21, 27))
    for k in columns:
        if k < 21:
            h = 1e-7 / SCALE[k]
            e = np.zeros(21)
            e[k] = h
            plus = fused_residuals(geometry_from_vector(g, v + e), data, states, bore=b)[0]
            minus = fused_residuals(geometry_from_vector(g, v - e), data, states, bore=b)[0]
        else:
            h, e = 1e-7, np.zeros(6)
            e[k - 21] = h
            plus = fused_residuals(g, data, states, bore=b + e)[0]
            minus = fused_residuals(g, data, states, bore=b - e)[0]
        fd = (plus - minus) / (2 * h)
        assert np.max(np.abs(fd - jt[..., k])) < 1e-6 * max(1.0, np.max(np.abs(jt[..., k]))), k
    for c in range(3):
        e = np.zeros(3)
        e[c] = 1e-7
        fd = (fused_residuals(g, data, states + e, bore=b)[0] - fused_residuals(g, data, states - e, bore=b)[0]) / 2e-7
        assert np.max(np.abs(fd - jz[..., c])) < 1e-6 * np.max(np.abs(jz[..., c])), c
    assert np.all(jt[:, :3] == 0)  # the encoders do not depend on the geometry: only through the state


def test_noise_free_recovery_with_the_reference_and_its_statement():
    truth, z = _truth(7), _poses(8)
    cal = fused_calibrate(NOMINAL, _data(truth, z))
    assert cal.identifiability.rank == 21 and cal.identifiability.fixed == ()
    assert np.max(np.abs(cal.vector - geometry_vector(truth)) * SCALE) <= 1e-9
    assert np.max(np.abs(cal.states - z)) <= 1e-10 and cal.residual_rms_tip < 1e-12
    assert cal.residuals == FUSED_RESIDUALS[True] and "exact" in calibrate(NOMINAL, _data(truth, z)).residuals


def test_bore_offsets_recovered_noise_free_from_the_fused_residuals():
    truth, z = _truth(9), _poses(10, 50)
    bore = np.random.default_rng(11).normal(0, 40e-6 / 3, 6)
    cal = fused_calibrate(NOMINAL, _data(truth, z, bore=bore), bore_offsets=True)
    assert cal.identifiability.fixed == () and len(cal.identifiability.names) == 27
    assert np.max(np.abs(cal.vector - geometry_vector(truth)) * SCALE) <= 1e-9
    assert np.max(np.abs(cal.bore - bore)) <= 1e-9


def test_self_calibration_holds_what_the_readings_cannot_see_and_recovers_the_rest():
    """Without the reference the readings do not see the machine's rigid motions: those parameters
    are reported and held at the prior, the error of the rest lies in the reported null space."""
    truth, z = _truth(12), _poses(13)
    data = _data(truth, z)
    ident = fused_identifiability(NOMINAL, data, reference=False)
    assert ident.rank < 21 and len(ident.fixed) == 21 - ident.rank and len(ident.combinations) == 21 - ident.rank
    # the whole machine translated: not seen by the readings (a numerical null of the reduced Jacobian)
    shift = np.zeros(21)
    shift[:9] = np.tile([1.0, 2.0, -0.5], 3) / np.sqrt(15.75)
    assert np.linalg.norm(ident.null_space.T @ (ident.null_space @ shift) - shift) < 1e-6
    cal = fused_calibrate(NOMINAL, data, reference=False)
    fixed = np.array([n in cal.identifiability.fixed for n in NAMES])
    assert set(cal.identifiability.fixed) == set(ident.fixed) and np.isnan(cal.residual_rms_tip)
    assert np.all(cal.vector[fixed] == geometry_vector(NOMINAL)[fixed]) and np.all(cal.sigma[fixed] == 0)
    assert np.all(cal.sigma[~fixed] > 0)
    err = (cal.vector - geometry_vector(truth)) * SCALE
    outside = err - ident.null_space.T @ (ident.null_space @ err)  # what the readings could have seen
    # the identifiable part to 0.1 um, limited by the weakly visible combinations held at the prior
    # (measured 0.055 um of a 120 um error), the readings fitted to 3 % of their noise
    assert np.linalg.norm(err) > 1e-5 and np.linalg.norm(outside) < 1e-7, np.linalg.norm(outside)
    assert cal.chi2_per_dof < 1e-3


def test_a_motor_that_never_moves_leaves_its_slopes_unidentified_by_the_fused_residuals():
    g, z = _truth(21), _poses(22)
    z[:, 0] = 0.0
    ident = fused_identifiability(g, _data(g, z))
    assert set(ident.fixed) == {"sx_a", "sy_a"} and all(set(c) <= {"sx_a", "sy_a"} for c in ident.combinations)


def test_self_calibration_states_are_the_fused_estimates():
    """At the identified geometry each pose's state is kinematics.fuse's estimate with the noise's
    weights, and the residuals are its residuals."""
    truth, z = _truth(14), _poses(15, 30)
    data = _data(truth, z, np.random.default_rng(16))
    cal = fused_calibrate(NOMINAL, data, reference=False)
    cov = np.diag([SIG_ENC ** 2] * 3 + [SIG_LASER ** 2] * 3)
    est = fuse(cal.geometry, data.encoders, lengths_from_lasers(cal.geometry, data.lasers), cov)
    assert np.max(np.abs(est.motors - cal.states)) < 1e-12
    res = fused_residuals(cal.geometry, data, cal.states, reference=False)[0]
    assert np.max(np.abs(res[:, :3] + est.residual[:, :3])) < 1e-12
    assert np.max(np.abs(res[:, 3:] + est.residual[:, 3:])) < 1e-12


def test_noisy_fused_identification_matches_its_covariance():
    """Identified minus true under the stated covariance: chi^2 with 21 dof per run."""
    truth, z = _truth(17), _poses(18, 30)
    rng = np.random.default_rng(19)
    chi2 = []
    for _ in range(12):
        cal = fused_calibrate(NOMINAL, _data(truth, z, rng))
        d = cal.vector - geometry_vector(truth)
        chi2.append(d @ np.linalg.solve(cal.covariance, d))
    assert abs(np.mean(chi2) - 21) < 4 * np.sqrt(42 / 12)  # 4 sd of the mean of 12 chi^2_21 draws


def test_bad_input():
    z = _poses(20, 6)
    data = _data(NOMINAL, z)
    with pytest.raises(IdentificationError, match="at least 4"):
        fused_calibrate(NOMINAL, _data(NOMINAL, z[:3]))
    with pytest.raises(IdentificationError, match="unknown parameter"):
        fused_calibrate(NOMINAL, data, fixed=["bogus"])
    with pytest.raises(IdentificationError, match="states"):
        fused_residuals(NOMINAL, data, z[:4])
    # self-calibration with nothing held: the readings do not see the rigid motions, a named error
    # before any fit (not the fit wandering off to a machine with no solution)
    selfdata = _data(NOMINAL, _poses(20, 12))
    with pytest.raises(IdentificationError, match="identify only"):
        fused_calibrate(NOMINAL, selfdata, reference=False, fixed=())
    held = fused_identifiability(NOMINAL, selfdata, reference=False).fixed
    assert np.isfinite(fused_calibrate(NOMINAL, selfdata, reference=False, fixed=held).chi2_per_dof)
    with pytest.raises(IdentificationError, match="sigmas"):
        CalibrationData(z, z, z, 1e-6, 1e-6, -1.0)


def test_the_twin_without_noise_is_recovered_from_its_fused_residuals():
    """The MuJoCo twin with injected pivot, bore, dead-distance and leg-rotation errors (Table 1's actual
    column; the sources the 27 parameters describe), sensors noise-free: the fused residuals with the CMM's
    tips recover the 21 parameters and the bore offsets of an independent fit on 60 other poses to 1e-9 m."""
    from sim import Perturbation
    from sim.calibration import SimMachine, pose_pool

    machine = SimMachine(NOMINAL, Perturbation.draw(NOMINAL, "actual", seed=3, sources=("es", "eb", "ed", "etheta")),
                         seed=4)

    def noise_free(n, seed):
        r = machine.run(pose_pool(NOMINAL, n, np.random.default_rng(seed)), noise=False)
        return CalibrationData(r.encoders, r.lasers, r.tip, SIG_CMM, SIG_LASER, SIG_ENC)

    reference = calibrate(NOMINAL, noise_free(60, 5), bore_offsets=True)
    assert reference.residual_rms_tip < 1e-12  # the twin is exactly this model
    truth = reference.vector
    assert np.max(np.abs(truth - geometry_vector(NOMINAL)) * SCALE) > 1e-5  # the errors are there to find
    cal = fused_calibrate(NOMINAL, noise_free(40, 6), bore_offsets=True)
    assert cal.identifiability.fixed == ()
    assert np.max(np.abs(cal.vector - truth) * SCALE) <= 1e-9
    assert np.max(np.abs(cal.bore - reference.bore)) <= 1e-9


def test_with_exact_encoders_the_fused_identification_is_the_encoder_mode_one():
    """sigma_encoder = 0: each state is its encoders, and the fused residuals with the reference are the
    encoder-mode identification's equations: the same parameters, sigmas and chi^2 (noisy lasers and CMM)."""
    truth, z = _truth(23), _poses(24)
    tip, las = predict(truth, z)
    rng = np.random.default_rng(25)
    data = CalibrationData(z, las + rng.normal(0, SIG_LASER, las.shape), tip + rng.normal(0, SIG_CMM, tip.shape),
                           SIG_CMM, SIG_LASER, 0.0)
    fused, encoder = fused_calibrate(NOMINAL, data), calibrate(NOMINAL, data)
    assert np.max(np.abs(fused.vector - encoder.vector) * SCALE) < 1e-10 and np.max(np.abs(fused.states - z)) < 1e-12
    assert np.max(np.abs(fused.sigma / encoder.sigma - 1)) < 1e-6
    assert fused.chi2_per_dof == pytest.approx(encoder.chi2_per_dof, rel=1e-6)
    assert np.max(np.abs(fused.vector - geometry_vector(truth)) * SCALE) > 1e-8  # the noise is there
