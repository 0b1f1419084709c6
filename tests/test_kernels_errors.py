"""The error model's compiled kernels against the numpy reference (kinematics.jit).

Tolerances: 1e-12 relative to each quantity's scale; the estimate y (a mean deviation near 0)
relative to its standard uncertainty u(y), the scale it is read against. In practice the
kernels agree bit for bit (same operations in the same order); the tolerance allows an
ulp-level difference on another compiler.
"""

import numpy as np
import pytest

from errors import InputModel, NominalState, adaptive_monte_carlo, analytic_model, ellipsoid_axes, jacobian, monte_carlo, propagate
from errors import montecarlo as mcm
from errors.parameters import N_PARAMETERS
from errors.jacobian import input_maps
from kinematics import forward, jit, measuring_points, trilateration_jacobians
from conftest import kernel_block_stats, numpy_and_kernel

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")
SEED = 4321
MC_FIELDS = ("sigma", "sigma_se", "covariance", "low", "high", "coverage_factor", "am_coverage",
             "interval_se", "tolerance")


@pytest.fixture(scope="module")
def state(geometry):
    return NominalState.from_tips(geometry, measuring_points(geometry))


def _close(a, b, scale=None, rtol=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    assert np.array_equal(np.isnan(a), np.isnan(b))
    fin = np.isfinite(a)
    if not fin.any():
        return
    s = np.max(np.abs(a[fin])) if scale is None else scale
    assert np.max(np.abs(a[fin] - b[fin])) <= rtol * s, np.max(np.abs(a[fin] - b[fin])) / s


def _same_mc(ref, fast):
    assert fast.trials == ref.trials and fast.blocks == ref.blocks and fast.converged == ref.converged
    assert np.array_equal(fast.failed, ref.failed)
    assert np.array_equal(fast.converged_points, ref.converged_points)
    _close(ref.mean - 0, fast.mean - 0, scale=None)  # the tip itself, then the deviation:
    _close(ref.mean - ref.low, fast.mean - fast.low)
    with np.errstate(invalid="ignore"):
        dev = np.nanmax(np.abs(ref.mean - fast.mean) / ref.sigma)
    assert not dev > 1e-12, dev
    for f in MC_FIELDS:
        _close(getattr(ref, f), getattr(fast, f))


def _mc(policy, *args, adaptive=False, **kw):
    with jit.policy(policy):
        return (adaptive_monte_carlo if adaptive else monte_carlo)(*args, **kw)


@pytest.mark.parametrize("case", ["design", "actual-uniform", "probe", "no-am", "p=0.5", "odd-trials", "all-sources"])
def test_mc_encoder_kernel_equals_numpy(state, geometry, case):
    values = "actual" if case == "actual-uniform" else "design"
    inputs = InputModel.from_table(geometry, values, probe=case == "probe",
                                   sources="all" if case == "all-sources" else "table")
    if case == "actual-uniform":  # each Table 1 source its own uniform (as tests/test_errors_montecarlo)
        inputs = InputModel(epsilon=inputs.epsilon, distribution="uniform", source_epsilon=inputs.source_epsilon)
    am = None if case == "no-am" else analytic_model(state, inputs).covariance
    kw = dict(trials=1001 if case == "odd-trials" else 4000, am_covariance=am,
              p=0.5 if case == "p=0.5" else 0.95)
    ref = _mc("0", state, inputs, np.random.default_rng(SEED), **kw)
    fast = _mc("1", state, inputs, np.random.default_rng(SEED), **kw)
    _same_mc(ref, fast)


def test_mc_paper_mode_with_failed_trials_equals_numpy(state, geometry):
    inputs = InputModel.from_table(geometry, "actual")
    am = analytic_model(state, inputs, mode="paper").covariance
    ref = _mc("0", state, inputs, np.random.default_rng(SEED), trials=3000, mode="paper", am_covariance=am)
    fast = _mc("1", state, inputs, np.random.default_rng(SEED), trials=3000, mode="paper", am_covariance=am)
    assert np.any(ref.failed > 0) and np.any(ref.failed == 0)
    _same_mc(ref, fast)


def test_adaptive_mc_equals_numpy(state, geometry):
    inputs = InputModel.from_table(geometry, "actual")
    am = analytic_model(state[:4], inputs).covariance
    kw = dict(block=2000, max_trials=40_000, am_covariance=am, adaptive=True)
    ref = _mc("0", state[:4], inputs, np.random.default_rng(SEED), **kw)
    fast = _mc("1", state[:4], inputs, np.random.default_rng(SEED), **kw)
    assert ref.blocks >= 2
    _same_mc(ref, fast)


@pytest.mark.parametrize("dist", ["exponential", "bimodal", "constant-column"])
def test_block_statistics_far_from_normal_equal_numpy(rng, dist):
    """Skewed, two-humped or tied samples: the tails' candidates miss the ranks and the
    kernel's full selection (the fallback) must give numpy's quantiles all the same."""
    m, n = 3001, 4
    if dist == "exponential":
        dev = rng.exponential(1e-6, (m, n, 3)) * rng.choice([-1.0, 1.0], (1, n, 3))
    elif dist == "bimodal":
        dev = rng.normal(0, 1e-7, (m, n, 3)) + 1e-6 * rng.integers(0, 2, (m, n, 3))
    else:
        dev = rng.normal(0, 1e-7, (m, n, 3))
        dev[:, 1, 2] = 3e-7  # a constant coordinate: zero variance, all values tied
    ok = rng.random((m, n)) > 0.05
    dev[~ok] = np.nan
    am_cov = np.broadcast_to(np.diag([1e-12, 2e-12, 3e-12]), (n, 3, 3))
    for p in (0.95, 0.6):
        with np.errstate(invalid="ignore", divide="ignore"):
            ref = mcm._block_stats(dev, ok, p, am_cov)
        out = kernel_block_stats(dev, ok, p, am_cov)
        assert np.array_equal(out[0], ref["n_ok"])
        for key, got in zip(("mean", "cov", "low", "high"), (out[1], out[2], out[4], out[5])):
            _close(ref[key], got)
        _close(ref["k"] ** 2, out[6])
        _close(ref["inside"], out[7])


def test_encoder_jacobian_places_the_blocks_of_the_input_maps(state, geometry):
    d_dl, d_dp = trilateration_jacobians(state.tip, state.pivots, state.lengths)
    dpdq, dldq = input_maps(state)
    ref = d_dp.reshape(state.shape + (3, 9)) @ dpdq + d_dl @ dldq
    assert np.max(np.abs(jacobian(state) - ref)) <= 1e-15 * np.abs(ref).max()


@pytest.mark.parametrize("mode, values", [("encoder", "actual"), ("encoder", "full"), ("paper", "actual"),
                                          ("encoder", "probe"), ("encoder", "all-sources"),
                                          ("paper", "all-sources")])
def test_am_kernel_equals_numpy_reference(geometry, rng, mode, values):
    z = rng.uniform(*geometry.motor_stroke, size=(3000, 3)) * 0.5
    pose = forward(geometry, z, strict=False, check_limits=False)
    state = NominalState.from_motors(geometry, z[pose.ok][:2000])
    if values == "full":  # a full (correlated) input covariance
        base = InputModel.from_table(geometry, "actual").covariance
        r = np.corrcoef(rng.normal(size=(base.shape[0], 40)))
        s = np.sqrt(np.diag(base))
        inputs = InputModel.from_covariance(r * np.outer(s, s))
    else:
        inputs = InputModel.from_table(geometry, "actual", probe=values == "probe",
                                       sources="all" if values == "all-sources" else "table")
    # today's reference: the Jacobian by the input maps, J A J^T, LAPACK's eigh
    with jit.policy("0"):
        d_dl, d_dp = trilateration_jacobians(state.tip, state.pivots, state.lengths)
        dpdq, dldq = input_maps(state, mode=mode)
        with np.errstate(invalid="ignore", over="ignore"):
            jref = d_dp.reshape(state.shape + (3, 9)) @ dpdq + d_dl @ dldq
            cref = propagate(jref, inputs.covariance) + inputs.tip_covariance()
        fin = np.all(np.isfinite(cref), axis=(-2, -1))
        aref = np.full(state.shape + (3,), np.nan)
        aref[fin] = ellipsoid_axes(cref[fin])[0]
    for policy in ("0", "1"):
        with jit.policy(policy):
            am = analytic_model(state, inputs, mode=mode)
        _close(jref[fin], am.jacobian[fin])
        _close(cref[fin], am.covariance[fin])
        # eigenvalues (squared semi-axes) per matrix, relative to its largest: LAPACK's own
        # accuracy; a small semi-axis of an ill-conditioned covariance is no better determined
        w_ref, w = aref[fin] ** 2, am.semi_axes[fin] ** 2
        assert np.max(np.abs(w - w_ref) / w_ref.max(axis=-1, keepdims=True)) <= 1e-12
        assert np.array_equal(np.isnan(aref), np.isnan(am.semi_axes))
        assert np.array_equal(am.first_order_ok & fin, am.first_order_ok)
        _close(np.sqrt(np.diagonal(cref, axis1=-2, axis2=-1))[fin], am.sigma[fin])
    assert fin.mean() > 0.9


def test_mc_and_am_kernels_handle_a_single_point(state, geometry):
    inputs = InputModel.from_table(geometry, "design")
    one = state[3]
    for policy in ("0", "1"):
        with jit.policy(policy):
            am = analytic_model(one, inputs)
            mc = monte_carlo(one, inputs, np.random.default_rng(SEED), trials=500, am_covariance=am.covariance[None])
        assert am.covariance.shape == (3, 3) and am.semi_axes.shape == (3,) and mc.sigma.shape == (1, 3)
    grid = state[:12]
    grid = NominalState(geometry, *(a.reshape((3, 4) + a.shape[1:]) for a in
                                    (grid.tip, grid.motors, grid.pivots, grid.lengths)))
    ref, fast = numpy_and_kernel(analytic_model, grid, inputs)
    assert fast.jacobian.shape == (3, 4, 3, N_PARAMETERS) and fast.semi_axes.shape == (3, 4, 3)
    _close(ref.covariance, fast.covariance)
    _close(ref.semi_axes, fast.semi_axes)


@pytest.mark.parametrize("mode", ["encoder", "paper"])
def test_thermal_columns_kernel_equals_numpy(geometry, rng, mode):
    """errors.thermal.add_thermal_columns: the compiled thermal columns (no T formed) against the
    numpy product with kinematics.thermal.input_error_map, for the Jacobian and the input maps."""
    from errors import INDEX
    from errors.thermal import add_thermal_columns

    z = rng.uniform(*geometry.motor_stroke, size=(2000, 3)) * 0.5
    pose = forward(geometry, z, strict=False, check_limits=False)
    state = NominalState.from_motors(geometry, z[pose.ok])
    with jit.policy("0"):
        ref = [jacobian(state, mode=mode), *input_maps(state, mode=mode)]
    for a in ref:
        got = a.copy()
        got[..., INDEX.thermal] = np.nan  # the kernel writes every thermal entry
        with jit.policy("1"):
            add_thermal_columns(state, got)
        fin = np.all(np.isfinite(ref[0]), axis=(-2, -1))
        _close(a[fin], got[fin])
        others = np.setdiff1d(np.arange(N_PARAMETERS), INDEX.thermal)
        assert np.array_equal(a[fin][..., others], got[fin][..., others])
