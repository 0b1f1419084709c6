"""Check: the paper's 30-point experiment (Fig 12), one machine with actual errors against a master CMM.

One machine with actual errors (every Table 1 source, the probe too; systematic and random
parts) measures the points; a virtual master CMM (5 um) measures the true tips; per point the
micro-CMM vs master difference against the AM and MC volumetric 3 sigma (the paper's Fig 12).

The criterion. The differences d_k = micro_k - master_k at the n points are correlated: the
machine's systematic errors are one draw shared by every point. Their joint covariance
(3n x 3n, :func:`errors.joint_covariance`) under the analytic model is::

    C[k, m] = J_k A_sys J_m^T + sigma_p,sys^2 R_k R_m^T
              + delta_km (J_k A_rand J_k^T + sigma_p,rand^2 I + sigma_cmm^2 I)

with A_sys, A_rand the input covariance split by the machine's random shares
(``InputModel.split_covariance``), the probe ball's offset ``ep`` turning with the frame
(R_k the frame's rotation at point k), and the master CMM's noise per coordinate. If the model
is right, ``chi2 = d^T C^-1 d`` is a draw of chi^2 with 3n degrees of freedom; the check passes
when it lies in that distribution's central 99 % interval (both ends: a covariance too large
fails as a too small chi^2). The per-point "inside the AM 3 sigma" count of Fig 12 is reported
too, as information.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from errors import chi2_ppf, error_budget, joint_covariance, reading_covariance
from kinematics import Geometry, forward, inverse, lengths_from_lasers, measure

from .. import MasterCMM, Perturbation, VirtualMachine, independent_seeds

__all__ = ["Points30", "points30_experiment", "normalised_chi2", "POINTS30_CONFIDENCE"]

POINTS30_CONFIDENCE = 0.99


def normalised_chi2(diff, covariance, confidence: float = POINTS30_CONFIDENCE):
    """``d^T C^-1 d`` of the differences ``diff`` (n, 3) under the joint ``covariance`` (3n, 3n).

    Returns ``(chi2, dof, interval)``: the statistic, its degrees of freedom 3n and the central
    ``confidence`` interval of chi^2(3n) (an array of 2).
    """
    from scipy import linalg  # at first use: importing sim.validation stays light

    d = np.asarray(diff, dtype=float).reshape(-1)
    factor = linalg.cho_factor(np.asarray(covariance, dtype=float), lower=True)
    chi2 = float(d @ linalg.cho_solve(factor, d))
    a = 1.0 - confidence
    interval = chi2_ppf(np.array([a / 2, 1 - a / 2]), d.size)
    return chi2, d.size, interval


@dataclasses.dataclass(frozen=True, eq=False)
class Points30:
    """The 30-point experiment (Fig 12): one machine, a master CMM, the budget (SI)."""

    values: str  # the Table 1 column of the machine's errors
    mode: str
    seed: int
    tips: np.ndarray  # (n, 3) m nominal measuring points
    tip_true: np.ndarray  # (n, 3) m
    micro_cmm: np.ndarray  # (n, 3) m the micro-CMM's measurement (nominal geometry)
    master_cmm: np.ndarray  # (n, 3) m
    error_vs_master: np.ndarray  # (n,) m |micro - master|
    error_vs_truth: np.ndarray  # (n,) m |micro - true tip|
    am_3sigma: np.ndarray  # (n,) m volumetric
    mc_3sigma: np.ndarray  # (n,) m volumetric
    outside: list  # 1-based numbers of points with error_vs_master > am_3sigma (information)
    chi2: float  # d^T C^-1 d of the micro - master differences
    chi2_dof: int  # 3 n (of the points judged)
    chi2_interval: np.ndarray  # (2,) central POINTS30_CONFIDENCE interval of chi^2(3 n)
    confidence: float
    perturbation: dict
    covariance: np.ndarray = None  # (3n, 3n) m^2 the joint covariance C under the model
    budget: object = None  # errors.Budget: AM and MC at the points (for Figs 12 and 13)
    judged: np.ndarray = None  # (n,) bool: the points in chi2 (the paper mode: where its first order holds)

    @property
    def passed(self) -> bool:
        """chi2 inside its central interval."""
        return bool(self.chi2_interval[0] <= self.chi2 <= self.chi2_interval[1])

    def to_dict(self) -> dict:
        out = {f.name: (v.tolist() if isinstance(v, np.ndarray) else v)
               for f in dataclasses.fields(self) if f.name not in ("budget", "covariance", "judged")
               for v in [getattr(self, f.name)]}
        out["passed"] = self.passed
        return out


def points30_experiment(geometry: Geometry, points, *, values: str = "actual", seed: int = 0,
                        mode: str = "encoder", mc_trials: int = 10_000,
                        confidence: float = POINTS30_CONFIDENCE) -> Points30:
    """See the module docstring. The machine includes every Table 1 source (``ep`` too). The
    fused mode is weighted by the readings' covariance of Table 1 column ``values`` at the
    nominal state (as its budget); the paper mode is judged where its first order holds (its
    budget's ``first_order_ok``, gain below :data:`kinematics.PAPER_GAIN_LIMIT`)."""
    tips = np.asarray(points, float)
    motors = inverse(geometry, tips)
    draw_seed, noise_seed, cmm_seed, mc_seed = independent_seeds(seed, 4)
    pert = Perturbation.draw(geometry, values, seed=draw_seed)
    qs = VirtualMachine(geometry, pert, seed=noise_seed).measure(motors, random=True)
    # the machine has a probe ball too: its error ep is the AM's extra tip term here
    budget = error_budget(geometry, values=values, mode=mode, points=tips, trials=mc_trials, seed=mc_seed,
                          probe=True)
    weights = reading_covariance(budget.state, budget.inputs) if mode == "fused" else None
    micro = measure(geometry, qs.encoders, lengths_from_lasers(geometry, qs.lasers), mode=mode, strict=False,
                    covariance=weights).tip
    cmm = MasterCMM.for_geometry(geometry, seed=cmm_seed)
    master = cmm.measure(qs.tip_true)
    am_vol, mc_vol = budget.am.volumetric_3sigma, budget.mc.volumetric_3sigma
    cov = _joint_covariance(geometry, budget, motors, pert.random_share, cmm.sigma)
    judged = np.all(np.isfinite(micro), -1)
    if mode == "paper":
        judged &= budget.comparison.first_order_ok & ~budget.high_gain
    rows = np.repeat(judged, 3)
    chi2, dof, interval = normalised_chi2((micro - master)[judged], cov[np.ix_(rows, rows)], confidence)
    diff = np.linalg.norm(micro - master, axis=-1)
    return Points30(values=values, mode=mode, seed=seed, tips=tips, tip_true=qs.tip_true, micro_cmm=micro,
                    master_cmm=master, error_vs_master=diff,
                    error_vs_truth=np.linalg.norm(micro - qs.tip_true, axis=-1),
                    am_3sigma=am_vol, mc_3sigma=mc_vol,
                    outside=(np.flatnonzero(diff > am_vol) + 1).tolist(), chi2=chi2, chi2_dof=dof,
                    chi2_interval=interval, confidence=confidence, perturbation=pert.to_dict(),
                    covariance=cov, budget=budget, judged=judged)


def _joint_covariance(geometry, budget, motors, random_share, sigma_cmm):
    """C of the module docstring from the budget's AM (its Jacobians and input model)."""
    inputs = budget.inputs
    a_sys, a_rand = inputs.split_covariance(random_share)
    n = len(motors)
    f_probe = float(random_share.get("ep", 0.0))
    rot = forward(geometry, motors, check_limits=False).rotation  # the probe offset turns with the frame
    probe = inputs.probe_sigma**2
    cov = joint_covariance(budget.am.jacobian, a_sys, a_rand,
                           point_covariance=(probe * f_probe + sigma_cmm**2) * np.eye(3))
    shared = np.einsum("kij,mlj->kiml", rot, rot).reshape(3 * n, 3 * n)  # R_k R_m^T blocks
    return cov + probe * (1.0 - f_probe) * shared
