"""Least-squares features against reference data sets with known answers (generated here).

Exact spheres: centre and radius to 1e-12 m. Noisy spheres whose least-squares solution is known
by construction: points c + (R + e_k) u_k with residuals e_k orthogonal to (1, u_k) (the normal
equations of the orthogonal-distance fit then hold at (c, R) with residuals e_k), on the whole
hemisphere, ISO 10360-5's layout and partial caps; also against an independent solve
(scipy.optimize.least_squares at tight tolerances). Planes likewise. The MPE fit, the ISO 14253-1
decision, the layouts and the binomial coverage check.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.optimize

from errors import FitError, InputError
from errors.metrology import (MpeFit, binomial_interval, coverage_check, coverage_interval, u_ratio_interval, decide, evaluate_lengths, evaluate_probing,
                              hemisphere_directions, iso10360_2_positions, iso10360_5_directions, mpe_fit, mpe_from_um,
                              plane_feature, sphere_feature)

CENTRE = np.array([0.0123, -0.0345, -0.3245])  # a sphere where the machine measures
RADIUS = 0.010


def _directions(kind, n, rng):
    if kind == "iso":
        return iso10360_5_directions()
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    cap = {"sphere": 180.0, "hemisphere": 90.0, "cap45": 45.0, "cap25": 25.0}[kind]
    z = rng.uniform(np.cos(np.radians(cap)), 1.0, n)  # uniform area on the cap about +z
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], -1)


def _orthogonal_residuals(u, rng, amplitude):
    """Residuals e (n,) orthogonal to the columns (1, u_x, u_y, u_z)."""
    a = np.concatenate([np.ones((len(u), 1)), u], axis=1)
    e = rng.normal(0, amplitude, len(u))
    q, _ = np.linalg.qr(a)
    return e - q @ (q.T @ e)


@pytest.mark.parametrize("kind", ["sphere", "hemisphere", "iso", "cap45", "cap25"])
def test_exact_spheres_to_1e12(kind):
    rng = np.random.default_rng(1)
    u = _directions(kind, 40, rng)
    f = sphere_feature(CENTRE + RADIUS * u)
    assert np.max(np.abs(f.center - CENTRE)) <= 1e-12
    assert abs(f.radius - RADIUS) <= 1e-12
    assert f.form <= 1e-12


@pytest.mark.parametrize("kind", ["sphere", "hemisphere", "iso", "cap45", "cap25"])
def test_noisy_spheres_with_a_known_least_squares_solution(kind):
    rng = np.random.default_rng(2)
    u = _directions(kind, 40, rng)
    e = _orthogonal_residuals(u, rng, 2e-6)
    f = sphere_feature(CENTRE + (RADIUS + e)[:, None] * u)
    assert np.max(np.abs(f.center - CENTRE)) <= 1e-12
    assert abs(f.radius - RADIUS) <= 1e-12
    assert np.max(np.abs(f.residuals - e)) <= 1e-12
    assert f.form == pytest.approx(np.ptp(e), abs=1e-12)


def test_the_construction_is_a_real_test():
    """Residuals that are not orthogonal to (1, u) move the solution: the check above can fail."""
    rng = np.random.default_rng(3)
    u = _directions("hemisphere", 40, rng)
    e = rng.normal(0, 2e-6, 40) + 1e-6 * u[:, 2]  # a z-correlated part moves the centre
    f = sphere_feature(CENTRE + (RADIUS + e)[:, None] * u)
    assert np.max(np.abs(f.center - CENTRE)) > 1e-8


@pytest.mark.parametrize("kind", ["sphere", "hemisphere", "iso", "cap45", "cap25"])
def test_noisy_sphere_against_an_independent_solver(kind):
    """scipy's Levenberg-Marquardt from a naive start agrees to 1e-12 m; on the 25 deg cap the
    centre-radius valley is so flat that two solvers' minima differ by ~1e-12 m along it, so there
    the project's sum of squares must be no larger than scipy's (the cap's exact answer is checked
    by construction above)."""
    rng = np.random.default_rng(4)
    u = _directions(kind, 30, rng)
    p = CENTRE + (RADIUS + rng.normal(0, 3e-6, len(u)))[:, None] * u
    f = sphere_feature(p)
    ref = p.mean(0)

    def residuals(x):
        return np.linalg.norm(p - ref - x[:3], axis=1) - x[3]

    sol = scipy.optimize.least_squares(residuals, np.concatenate([np.zeros(3), [RADIUS]]), method="lm",
                                       xtol=1e-15, ftol=1e-15, gtol=1e-15)
    if kind == "cap25":
        ours = np.sum(residuals(np.concatenate([f.center - ref, [f.radius]])) ** 2)
        assert ours <= np.sum(sol.fun ** 2) * (1 + 1e-12)
        return
    assert np.max(np.abs(f.center - (ref + sol.x[:3]))) <= 1e-12
    assert abs(f.radius - sol.x[3]) <= 1e-12


def test_batched_spheres_fit_each_set():
    rng = np.random.default_rng(5)
    u = _directions("iso", 0, rng)
    centres = CENTRE + rng.normal(0, 0.01, (7, 3))
    radii = rng.uniform(0.005, 0.02, 7)
    f = sphere_feature(centres[:, None, :] + radii[:, None, None] * u)
    assert np.max(np.abs(f.center - centres)) <= 1e-12 and np.max(np.abs(f.radius - radii)) <= 1e-12


def test_too_few_or_degenerate_sphere_points_raise():
    u = iso10360_5_directions()
    with pytest.raises(FitError, match="at least 4 points, got 3"):
        sphere_feature(CENTRE + RADIUS * u[:3])
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.2, 0]], float) * 0.01
    with pytest.raises(FitError):
        sphere_feature(flat)


def test_planes_exact_and_with_a_known_least_squares_solution():
    rng = np.random.default_rng(6)
    n = np.array([0.3, -0.2, 0.93])
    n /= np.linalg.norm(n)
    e1 = np.cross(n, [1.0, 0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    xy = rng.uniform(-0.01, 0.01, (12, 2))
    xy -= xy.mean(0)
    a = np.concatenate([np.ones((12, 1)), xy], 1)
    e = rng.normal(0, 1e-6, 12)
    q, _ = np.linalg.qr(a)
    e -= q @ (q.T @ e)  # residuals orthogonal to (1, x, y): the plane is the total least-squares one
    for res in (np.zeros(12), e):
        p = CENTRE + xy[:, :1] * e1 + xy[:, 1:] * e2 + res[:, None] * n
        f = plane_feature(p, orientation=n)
        assert np.max(np.abs(f.centroid - CENTRE)) <= 1e-12
        assert np.max(np.abs(f.normal - n)) <= 1e-12
        assert np.max(np.abs(f.residuals - res)) <= 1e-12
    with pytest.raises(FitError, match="at least 3"):
        plane_feature(p[:2])
    with pytest.raises(FitError, match="collinear"):
        plane_feature(CENTRE + np.linspace(0, 0.01, 5)[:, None] * e1)


def test_iso10360_5_layout():
    d = iso10360_5_directions()
    assert d.shape == (25, 3) and np.allclose(np.linalg.norm(d, axis=1), 1)
    polar = np.round(np.degrees(np.arccos(np.clip(d[:, 2], -1, 1))), 9)
    assert [int((polar == a).sum()) for a in (0, 22.5, 45, 67.5, 90)] == [1, 4, 8, 4, 8]
    assert d[:, 2].min() >= -1e-15  # never below the equator: reachable from above
    h = hemisphere_directions(9)
    assert np.all(h[:, 2] > 0) and np.allclose(np.linalg.norm(h, axis=1), 1)


def test_iso10360_2_positions():
    pos = iso10360_2_positions([0, 0, -0.3], [0.01, 0.03, 0.05, 0.07, 0.09], [0.01, 0.036, 0.062, 0.088, 0.114])
    assert len(pos) == 7
    d = np.array([p.direction for p in pos])
    assert np.allclose(np.abs(d[:4]), 1 / np.sqrt(3)) and np.all(d[:4, 2] > 0)
    assert len({tuple(np.sign(v[:2])) for v in d[:4]}) == 4  # the four space diagonals
    assert np.allclose(d[4:], np.eye(3))
    # each gauge's probe path stays in the 100 mm cube (faces +- L/2 and the 3.5 mm approach)
    for p in pos:
        ends = np.outer([-0.5, 0.5], np.array(p.direction) * (p.lengths[-1] + 2 * 0.0035))
        assert np.max(np.abs(ends)) <= 0.050


def _brute_force_mpe(L, e):
    """The lowest envelope at L_max/2 among the candidates: horizontal, through the origin, and
    every line through two points; only those containing every point and with a, b >= 0."""
    cands = [(e.max(), 0.0), (0.0, np.max(e / L))]
    for i, j in itertools.combinations(range(len(L)), 2):
        if L[i] != L[j]:
            b = (e[j] - e[i]) / (L[j] - L[i])
            cands.append((e[i] - b * L[i], b))
    ok = [(a + b * L.max() / 2, a, b) for a, b in cands if a >= -1e-18 and b >= -1e-18 and np.all(a + b * L >= e - 1e-18)]
    return min(ok)


@pytest.mark.parametrize("seed", range(6))
def test_mpe_fit_is_the_lowest_envelope_at_mid_range(seed):
    rng = np.random.default_rng(seed)
    L = np.repeat([0.01, 0.03, 0.05, 0.07, 0.09], 3)
    e = np.abs(rng.normal(0, 1e-7, L.size) + rng.uniform(0, 3e-6) * L * rng.integers(0, 2))
    fit = mpe_fit(L, e)
    assert np.all(fit.at(L) >= e)
    best, _, _ = _brute_force_mpe(L, e)
    assert fit.at(L.max() / 2) == pytest.approx(best, rel=1e-6, abs=1e-15)


def test_mpe_units_and_bad_values():
    m = mpe_from_um(0.25, 666)
    assert m.at(0.666) == pytest.approx(1.25e-6, rel=1e-12)  # (0.25 + 666/666) um at L = 666 mm
    for a, k in ((0, 666), (-1, 666), (0.25, 0), (0.25, -3), (float("nan"), 1)):
        with pytest.raises(InputError):
            mpe_from_um(a, k)


def test_iso14253_decision():
    L = np.array([0.01, 0.05, 0.09])
    mpe = MpeFit(a=0.25e-6, k=666e3)
    u = np.full(3, 0.05e-6)
    limit = mpe.at(L)
    assert decide(L, limit - u - 1e-9, u, mpe).decision == "conformance"
    assert decide(L, limit - u - 1e-9, u, mpe).passed
    assert decide(L, limit - 0.5 * u, u, mpe).decision == "inconclusive"
    assert decide(L, limit + 1.5 * u, u, mpe).decision == "non-conformance"
    assert not decide(L, limit, u, mpe).passed


def test_length_evaluation_r0_and_e0():
    ref = np.array([0.01, 0.01, 0.01, 0.05, 0.05, 0.05])
    err = np.array([1, -2, 0.5, 3, 3, 1]) * 1e-7
    ev = evaluate_lengths(ref, ref + err, np.ones(6, int), np.tile([1, 2, 3], 2))
    assert ev.e0_max == pytest.approx(3e-7)
    assert ev.r0.tolist()[0] == pytest.approx([3e-7, 2e-7])
    assert ev.r0_max == pytest.approx(3e-7)


def test_probing_evaluation_on_an_exact_sphere():
    u = iso10360_5_directions()
    r_eff, D = 0.0015, 0.02
    ev = evaluate_probing(CENTRE + (D / 2 + r_eff) * u, r_eff, D)
    assert abs(ev.p_size) <= 1e-12 and ev.p_form <= 1e-12
    assert np.max(np.abs(ev.points - (CENTRE + D / 2 * u))) <= 1e-12


def test_binomial_interval_and_coverage_check():
    lo, hi = binomial_interval(200)
    assert (lo, hi) == (0.905, 0.985)
    rng = np.random.default_rng(7)
    e = rng.normal(0, 1e-6, 400)
    good = coverage_check("t", "s", e, np.zeros(400), np.full(400, 2e-6))
    assert good.passed and 0.92 < good.fraction_within < 0.98
    half = coverage_check("t", "s", e, np.zeros(400), np.full(400, 1e-6))
    assert not half.passed and half.fraction_within < 0.75
    big = coverage_check("t", "s", e, np.zeros(400), np.full(400, 6e-6))
    assert not big.passed  # an uncertainty three times too large fails too
    with pytest.raises(InputError):
        coverage_check("t", "s", e, np.zeros(400), np.zeros(400))


def test_the_poisson_binomial_interval_against_enumeration_and_the_binomial():
    """coverage_interval: equal claims give binomial_interval's ends; unequal ones the quantiles of
    the exact Poisson-binomial distribution, here enumerated over all 2^10 outcomes."""
    import itertools

    assert coverage_interval(np.full(200, 0.95)) == binomial_interval(200, 0.95)
    rng = np.random.default_rng(11)
    p = rng.uniform(0.6, 0.99, 10)
    pmf = np.zeros(11)
    for hits in itertools.product((0, 1), repeat=10):
        h = np.array(hits)
        pmf[h.sum()] += np.prod(np.where(h == 1, p, 1.0 - p))
    cdf = np.cumsum(pmf)
    for level in (0.99, 0.9, 0.5, 0.2):
        a = (1.0 - level) / 2.0
        expected = (int(np.argmax(cdf >= a - 1e-12)) / 10, int(np.argmax(cdf >= 1.0 - a - 1e-12)) / 10)
        assert coverage_interval(p, level) == expected, level
    # a large heterogeneous set: the interval holds the mean claim, and is no wider than the binomial's
    q = rng.uniform(0.93, 0.98, 1000)
    lo, hi = coverage_interval(q)
    blo, bhi = binomial_interval(1000, float(np.mean(q)))
    assert lo <= np.mean(q) <= hi and blo <= lo and hi <= bhi
    for bad in ([], [0.5, 1.2], [np.nan]):
        with pytest.raises(InputError):
            coverage_interval(bad)
    with pytest.raises(InputError):
        coverage_check("t", "s", np.zeros(3), np.zeros(3), np.ones(3), p=[0.9, 0.9])


def test_a_k2_statement_is_checked_against_its_own_probability():
    """Exact normal errors with an exact u, U = 2 u: the fraction within +-U is 0.9545 on
    average, not 0.95. At N = 5000 machines the interval about 0.95 fails this right U in about
    13 % of repeated checks (not the 1 % it states); the interval about the claimed
    P(|z| <= 2) fails it in about 1 %. 200 repetitions of each."""
    from scipy import special

    claimed = float(special.erf(2.0 / np.sqrt(2.0)))
    rng = np.random.default_rng(12)
    n, reps = 5000, 200
    fails_095 = fails_claimed = 0
    for _ in range(reps):
        e = rng.standard_normal(n)
        fails_095 += not coverage_check("t", "s", e, np.zeros(n), np.full(n, 2.0), p=0.95).passed
        fails_claimed += not coverage_check("t", "s", e, np.zeros(n), np.full(n, 2.0), p=claimed).passed
    assert fails_095 >= 12, fails_095  # binomial(200, 0.13): mean 26, sd 4.8
    assert fails_claimed <= 7, fails_claimed  # binomial(200, 0.01): mean 2, sd 1.4


@pytest.mark.parametrize("level", [0.99, 0.95, 0.9, 0.5])
def test_the_intervals_are_scipy_stats_to_the_bit(level):
    """binomial_interval's ends (the quantile from scipy.special.bdtr) and u_ratio_interval (the
    chi-square quantile from scipy.special.gammaincinv) are what scipy.stats.binom.ppf and
    scipy.stats.chi2.ppf give, as the check computed them before, to the bit for every n in
    1..500 machines."""
    from scipy import stats

    a = (1.0 - level) / 2.0
    ns = np.arange(1, 501)
    for p in (0.95, 0.5, 0.99, 0.8):
        lo, hi = stats.binom.ppf(a, ns, p) / ns, stats.binom.ppf(1.0 - a, ns, p) / ns
        got = np.array([binomial_interval(int(n), p, level) for n in ns])
        assert np.array_equal(got[:, 0], lo) and np.array_equal(got[:, 1], hi), p
    ratio = 0.9
    expected = np.stack([ratio * np.sqrt(ns / stats.chi2.ppf(1.0 - a, ns)),
                         ratio * np.sqrt(ns / stats.chi2.ppf(a, ns))], axis=1)
    assert np.array_equal(np.array([u_ratio_interval(ratio, int(n), level) for n in ns]), expected)


def test_the_u_ratio_interval_covers_at_its_level():
    """rms(E / u) over N normal errors: its 99 % interval holds the true ratio in 99 % of 4000
    repetitions (binomial band +- 4 sd), and a check's u_ratio reads a halved u as 2."""
    rng = np.random.default_rng(8)
    n, reps, rho = 50, 4000, 1.3
    r = rho * np.sqrt(np.mean(rng.standard_normal((reps, n)) ** 2, axis=1))
    lo, hi = u_ratio_interval(1.0, n)  # the interval scales with the observed ratio
    assert u_ratio_interval(r[0], n) == pytest.approx((lo * r[0], hi * r[0]), rel=1e-12)
    hits = np.mean((lo * r <= rho) & (rho <= hi * r))
    assert abs(hits - 0.99) <= 4 * np.sqrt(0.99 * 0.01 / reps)
    e = rng.normal(0, 1e-6, 400)
    half = coverage_check("t", "s", e, np.zeros(400), np.full(400, 1e-6)).to_dict()
    assert half["u_ratio"] == pytest.approx(2.0, rel=0.1) and half["u_ratio_interval99"][0] > 1.7
    with pytest.raises(InputError):
        u_ratio_interval(1.0, 0)
