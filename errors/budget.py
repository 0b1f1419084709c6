"""The error budget at the measuring points: AM, MC, comparison, significance (``tetracmm budget``).

:func:`error_budget` runs the whole of paper §5.1 and §6 for one Table 1 column and one
measuring mode at the fixed 30 measuring points (:func:`kinematics.measuring_points`, or
the first ``points`` of them): the AM (Eq 10) and its 95 % ellipsoid, the MC (fixed 10^4 or
adaptive GUM S1 §7.9) through the nonlinear model, the S1 §8 validation, where first order
fails, the variance shares per parameter and per Table 1 source, the tightening ranking,
and the comparison with the paper's design-value claim (sigma = 70, 60, 50 nm).

Why our design-value sigma differs from the paper's claim (measured with this module at the
30 points, encoder mode): with :mod:`errors.parameters`' mapping the design es = 1 um is an epsilon of the
spherical-joint centre on each of x_i, y_i, z_i, so each of the nine pivot coordinates has
sigma = 333 nm, and a pivot error reaches the tip with a gain of order 1 (the rows of
d tip / d p). The nine add in quadrature to sigma = (420, 420, 257) nm, 6.0, 7.0 and 5.1
times the claim; es is 99.9998 % of the variance (eb, em, ed at 1 nm and eab at 2.4 pm
hardly count). The claim is reached only with es = 167, 143, 194 nm on x, y, z, a sixth of
the tabulated 1 um (``paper_claim[mode]["es_for_paper_sigma_m"]``). The paper mode is worse,
not better (its gain multiplies the same inputs: micrometres). The paper gives neither its
Jacobian values nor its points, so which of its choices differs is not decidable from the
text; the number is reported, not tuned.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinematics import PAPER_GAIN_LIMIT, measure, measuring_points

from .analytic import AnalyticResult, analytic_model
from .fused import CramerRao, cramer_rao
from .model import NominalState
from .montecarlo import BLOCK, MonteCarloResult, adaptive_monte_carlo, monte_carlo
from .exceptions import InputError
from .parameters import PARAMETER_NAMES, PARAMETER_UNITS, InputModel
from .significance import AXES, Significance, epsilon_for_sigma, significance, tightening
from .comparison import Comparison, compare

__all__ = ["Budget", "error_budget", "PAPER_DESIGN_SIGMA", "paper_claim", "probing_force_share"]

#: the paper's §6 claim for the design values: sigma x, y, z (m)
PAPER_DESIGN_SIGMA = np.array([70e-9, 60e-9, 50e-9])


@dataclasses.dataclass(frozen=True, eq=False)
class Budget:
    """Everything ``tetracmm budget`` reports (SI units)."""

    values: str
    mode: str
    reference: str
    seed: int | None
    indices: np.ndarray  # 1-based numbers of the measuring points
    inputs: InputModel
    state: NominalState
    am: AnalyticResult
    mc: MonteCarloResult
    comparison: Comparison
    significance: Significance  # over the points where the AM holds (``am.first_order_ok``)
    tightening: list
    paper_claim: dict
    gain: np.ndarray = None  # (n,) the measuring mode's gain at each point (kinematics.Measurement.gain);
    #                          None for the fused mode (its estimate needs the readings' covariance)
    sources: str = "table"  # the input model's sources: Table 1's, or all (errors.SOURCE_SETS)
    crb: CramerRao = None  # the Cramer-Rao bound of the tip from the six readings under the same inputs
    #                        (every mode's floor; the fused mode's AM reaches it)
    probing_force: dict = None  # the probing force's share in the elastic terms (probing_force_share), or None

    @property
    def high_gain(self) -> np.ndarray:
        """(n,) bool: points whose gain exceeds :data:`kinematics.PAPER_GAIN_LIMIT`."""
        return np.zeros(len(self.indices), bool) if self.gain is None else self.gain > PAPER_GAIN_LIMIT

    def to_dict(self) -> dict:
        """JSON-ready (SI): ``points``, ``contributions``, ``mc_trials`` and the rest."""
        am, mc, cmp_ = self.am, self.mc, self.comparison
        pts = []
        for k, idx in enumerate(self.indices):
            pts.append({
                "index": int(idx),
                "tip": self.state.tip[k], "pivots": self.state.pivots[k],
                "lengths": self.state.lengths[k], "motors": self.state.motors[k],
                "am_sigma_m": am.sigma[k], "mc_sigma_m": mc.sigma[k],
                "crb_sigma_m": None if self.crb is None else self.crb.sigma[k],
                "crb_volumetric_3sigma_m": None if self.crb is None else float(self.crb.volumetric_3sigma[k]),
                "mc_sigma_se_m": mc.sigma_se[k],
                "am_volumetric_3sigma_m": float(am.volumetric_3sigma[k]),
                "mc_volumetric_3sigma_m": float(mc.volumetric_3sigma[k]),
                "am_ellipsoid_semi_axes_m": am.semi_axes[k],
                "mc_coverage_factor": float(mc.coverage_factor[k]),
                "am_ellipsoid_mc_fraction": float(cmp_.coverage[k]),
                "gum_s1_validated": bool(cmp_.s1_validated[k]),
                "gum_s1": {"status": str(cmp_.s1_status[k]), "delta_m": cmp_.delta[k],
                           "d_low_m": cmp_.d_low[k], "d_high_m": cmp_.d_high[k],
                           "mc_interval_se_m": mc.interval_se[k]},
                "mc_converged": bool(mc.converged_points[k]),
                "mc_failed_trials": int(mc.failed[k]),
                "nonlinearity_rho": float(am.nonlinearity[k]),
                "first_order_ok": bool(cmp_.first_order_ok[k]),
                "first_order_failures": list(cmp_.reasons[k]),
                "gain": None if self.gain is None else float(self.gain[k]),
                "gain_warning": bool(self.high_gain[k]),
            })
        sig = self.significance
        return {
            "values": self.values, "mode": self.mode, "reference": self.reference, "sources": self.sources,
            "seed": self.seed, "distribution": self.inputs.distribution,
            "parameters": [{"name": n, "unit": u, "epsilon": float(e), "sigma": float(s)}
                           for n, u, e, s in zip(PARAMETER_NAMES, PARAMETER_UNITS,
                                                 self.inputs.epsilon, self.inputs.sigma)],
            "points": pts,
            "contributions": sig.shares("source", "volumetric"),
            "contributions_by_axis": {a: sig.shares("source", a) for a in AXES},
            "parameter_contributions": {a: sig.shares("parameter", a) for a in AXES},
            "ranking": [n for n, _ in sig.ranking()],
            "tightening": [t.to_dict() for t in self.tightening],
            "paper_claim": self.paper_claim,
            "coverage_k": am.k,
            "coverage_band": cmp_.coverage_band,
            "mc_trials": int(mc.trials), "mc_blocks": int(mc.blocks),
            "mc_adaptive": mc.blocks > 1 or not mc.converged, "mc_converged": bool(mc.converged),
            "first_order_failed_points": [int(i) for i, ok in zip(self.indices, cmp_.first_order_ok)
                                          if not ok],
            "gain_limit": PAPER_GAIN_LIMIT,
            "gain_warning_points": [int(i) for i, hi in zip(self.indices, self.high_gain) if hi],
            "probing_force": self.probing_force,
        }


def paper_claim(state: NominalState, *, reference="b") -> dict:
    """Our design-value sigma at the points vs the paper's (70, 60, 50) nm (module docstring).

    For each mode: the mean, min and max sigma over the points where the AM holds, and the
    es that would make the RMS sigma on each axis equal the claim (the other sources kept).
    """
    inputs = InputModel.from_table(state.geometry, "design")
    out = {"paper_sigma_m": PAPER_DESIGN_SIGMA,
           "es_design_m": float(state.geometry.error_table("design").es)}
    for mode in ("encoder", "paper"):
        am = analytic_model(state, inputs, mode=mode, reference=reference)
        good = am.first_order_ok
        if not np.any(good):
            out[mode] = {"points_used": 0}
            continue
        s, jac = am.sigma[good], am.jacobian[good]
        out[mode] = {
            "model_sigma_mean_m": s.mean(axis=0), "model_sigma_min_m": s.min(axis=0),
            "model_sigma_max_m": s.max(axis=0), "ratio_mean": s.mean(axis=0) / PAPER_DESIGN_SIGMA,
            "es_for_paper_sigma_m": [epsilon_for_sigma(jac, inputs, "es", PAPER_DESIGN_SIGMA[a], axis=a)
                                     for a in range(3)],
            "es_share": significance(jac, inputs).shares("source", "volumetric")["es"],
            "points_used": int(good.sum()),
        }
    return out


def probing_force_share(state, inputs: InputModel, *, mode: str, reference="b", force: float | None = None,
                        points=None) -> dict | None:
    """The probing force's share in the elastic terms (issue 10), computed: their columns under the
    probing force alone (:func:`errors.elastic.loaded_state`, the force ``force`` N along x, y and z;
    default the machine file's ``probe.probing_force_N``) and under the weight plus the force (+-x,
    +-y, +-z), against those under the weight alone (the error model's). Shares of the budget's
    variance (the weight's, every source), summed over ``points`` (bool (n,), default all):
    ``{"force_N", "axes": [x, y, z, volumetric], "weight": (4,), "force_alone": {dir: (4,)},
    "weight_and_force": {"+x": (4,), ...}, "force_alone_max", "change_max"}`` (``change``: the
    weight-and-force share relative to the weight's, minus 1). None where the elastic terms have no
    epsilon or do not reach the mode."""
    from .elastic import ELASTIC_MODES, loaded_state
    from .parameters import EXTRA_SOURCES

    names = [n for n in EXTRA_SOURCES["elastic"](state.geometry) if n in inputs.sources]
    if mode not in ELASTIC_MODES or not names or not np.any([np.any(inputs.source_epsilon[n]) for n in names]):
        return None
    if force is None:
        force = state.geometry.probe.probing_force if state.geometry.probe is not None else 0.0
    use = np.ones(len(state), bool) if points is None else np.asarray(points, bool)
    cols = [inputs.sources.index(n) for n in names]

    def variances(st):
        sig = significance(analytic_model(st, inputs, mode=mode, reference=reference).jacobian[use], inputs)
        flat = sig.source_variance.reshape((-1,) + sig.source_variance.shape[-2:])
        tot = sig.total_variance.reshape(-1, 4)
        fin = np.all(np.isfinite(flat), axis=(-2, -1))
        return flat[fin][..., cols].sum(axis=(0, -1)), tot[fin].sum(axis=0)

    weight, total = variances(state)
    alone, both = {}, {}
    for k, axis in enumerate("xyz"):
        f = np.zeros(3)
        f[k] = force
        alone[axis] = variances(loaded_state(state, f, gravity=False))[0] / total
        for sign in (1.0, -1.0):
            both[("+" if sign > 0 else "-") + axis] = variances(loaded_state(state, sign * f))[0] / total
    share = weight / total
    return {"force_N": float(force), "axes": list(AXES), "weight": share.tolist(),
            "force_alone": {k: v.tolist() for k, v in alone.items()},
            "weight_and_force": {k: v.tolist() for k, v in both.items()},
            "force_alone_max": float(max(v[-1] for v in alone.values())),
            "change_max": float(max(abs(v[-1] / share[-1] - 1.0) for v in both.values()))}


def _state_for(geometry, points):
    all_pts = measuring_points(geometry)
    if isinstance(points, (int, np.integer)) and not isinstance(points, bool):
        if not 1 <= points <= len(all_pts):
            raise InputError(f"points must be between 1 and {len(all_pts)}, got {points}")
        return NominalState.from_tips(geometry, all_pts[:points]), np.arange(1, points + 1)
    tips = np.atleast_2d(np.asarray(points, dtype=float))
    if tips.ndim != 2 or tips.shape[1] != 3:
        raise InputError(f"points must be a count or an (n, 3) array of tips, got shape {tips.shape}")
    return NominalState.from_tips(geometry, tips), np.arange(1, len(tips) + 1)


def error_budget(geometry, *, values: str = "design", mode: str = "encoder", reference="b",
                 points=30, trials: int = BLOCK, adaptive: bool = False, seed: int | None = 0,
                 rng: np.random.Generator | None = None, max_trials: int = 1_000_000,
                 n_dig: int = 2, probe: bool = False, progress=None, sources: str = "table") -> Budget:
    """The error budget (see the module docstring).

    Parameters
    ----------
    geometry : kinematics.Geometry
    values : "design" | "actual"          Table 1 column
    mode : "encoder" | "paper" | "mechanism" | "fused" (weighted by the readings' covariance of ``values``)
    reference : paper-mode stationary motor
    points : int (first n of the 30 measuring points) or (n, 3) tips in m
    trials : MC trials of the fixed mode (per adaptive block)
    adaptive : GUM S1 §7.9 adaptive MC instead of a fixed run
    seed, rng : the MC's generator is ``rng`` or ``numpy.random.default_rng(seed)``
    probe : add Table 1's probe error ep as an extra tip term (the paper keeps it out)
    sources : "table" (Table 1's, the paper's) or "all" (and the sources beyond it with the machine
              file's epsilons, :data:`errors.parameters.EXTRA_SOURCES`: the thermal terms, the real
              guides, joints and lasers, the leg tubes' modulus and wall of :mod:`errors.elastic`)
    """
    if values not in ("design", "actual"):
        raise InputError(f"values must be 'design' or 'actual', got {values!r}")
    state, idx = _state_for(geometry, points)
    inputs = InputModel.from_table(geometry, values, probe=probe, sources=sources)
    am = analytic_model(state, inputs, mode=mode, reference=reference)
    gen = rng if rng is not None else np.random.default_rng(seed)
    kw = dict(mode=mode, reference=reference, am_covariance=am.covariance)
    if adaptive:
        mc = adaptive_monte_carlo(state, inputs, gen, block=trials, n_dig=n_dig,
                                  max_trials=max(max_trials, 2 * trials), progress=progress, **kw)
    else:
        mc = monte_carlo(state, inputs, gen, trials=trials, n_dig=n_dig, **kw)
    good = am.first_order_ok  # shares and tightening where the AM holds
    sig = significance(am.jacobian[good], inputs)
    tight = tightening(am.jacobian[good], inputs, 0.5) if np.any(good) else []
    claim = paper_claim(state, reference=reference)
    crb = cramer_rao(state, inputs)
    gain = None  # the fused estimate needs the readings' covariance: no gain of measure() there
    if mode != "fused":
        with np.errstate(divide="ignore", invalid="ignore"):
            gain = measure(geometry, state.motors, state.lengths, mode=mode, reference=reference).gain
    force = probing_force_share(state, inputs, mode=mode, reference=reference, points=good) if np.any(good) else None
    return Budget(values=values, mode=mode, reference=str(reference), seed=None if rng is not None else seed,
                  indices=idx,
                  inputs=inputs, state=state, am=am, mc=mc, comparison=compare(am, mc, n_dig=n_dig),
                  significance=sig, tightening=tight, paper_claim=claim, gain=gain, sources=sources, crb=crb,
                  probing_force=force)
