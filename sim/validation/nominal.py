"""Check: the unperturbed virtual machine against the measuring model, every mode.

Quasi-static over random configurations (<= 1e-12 m: the projection's tolerance; the fused
mode weighted by Table 1's actual values, exact on consistent readings whatever its weights)
and along a dynamic run (within the first-order effect of the recorded constraint residual).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from errors import INDEX, N_PARAMETERS, InputModel, NominalState, jacobian, reading_model
from kinematics import MODES, PAPER_GAIN_LIMIT, Geometry, lengths_from_lasers, measure, random_configurations

from .. import VirtualMachine, build_trajectory, run_trajectory

__all__ = ["NominalAgreement", "nominal_agreement", "PAPER_GAIN_LIMIT"]

#: rows of the dynamic run's Jacobians formed at once (about 1 MB: the arrays stay in the cache);
#: the last chunk takes the remainder (never a few rows)
_CHUNK = 512

# PAPER_GAIN_LIMIT (kinematics): paper-mode points with a larger gain are excluded (first order fails)


@dataclasses.dataclass(frozen=True, eq=False)
class NominalAgreement:
    """Unperturbed machine: |estimate - true tip| (m) per mode, quasi-static and dynamic."""

    configurations: int
    quasi_static_max: dict  # mode -> m
    quasi_static_residual_max: float
    dynamic_max: dict  # mode -> m
    dynamic_residual_max: float
    dynamic_trajectory: str
    dynamic_bound: dict  # mode -> m: the largest allowed dynamic error (see nominal_agreement)
    dynamic_speed: float  # m/s
    limit: float
    quasi_static_passed: bool
    dynamic_passed: bool
    passed: bool
    run: object = None  # the dynamic run (sim.dynamics.DynamicRun), for the log
    machine: object = None  # its VirtualMachine (None from a worker: the nominal machine)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in ("run", "machine")}


def nominal_agreement(geometry: Geometry, *, configurations: int = 200, seed: int = 0,
                      trajectory: str = "circle", speed: float = 0.01, limit: float = 1e-12,
                      modes=MODES, weights=None, progress=None) -> NominalAgreement:
    """The measuring model on the unperturbed virtual machine's sensors vs its tip.

    Quasi-static: ``configurations`` random motor settings across the workspace (all limits
    respected), each of ``modes`` (the fused mode weighted by ``weights``, a ReadingModel or
    InputModel, default Table 1's actual values); the paper mode only where its gain is below
    :data:`PAPER_GAIN_LIMIT` (nearer level pivots it amplifies rounding without bound).
    Dynamic: the ``trajectory`` at ``speed`` m/s through the actuators; the estimate may
    differ from the tip by what the soft constraints leave: at every step the error must be
    within the first-order effect of the recorded violation r (every pivot coordinate and
    length off by r, every leg angle by 2 r / l_min; in the frame modes, whose three angles
    change apart, the leg's axis off its pivot by r, through the bore offsets' columns: through
    the analytic Jacobian), in every mode (the paper mode where its gain is below
    :data:`PAPER_GAIN_LIMIT`).
    """
    rm = reading_model(InputModel.from_table(geometry, "actual") if weights is None else weights)
    cov = rm.weights(geometry)
    motors = random_configurations(geometry, np.random.default_rng(seed), configurations)
    vm = VirtualMachine(geometry)
    qs = vm.measure(motors, random=False)
    if progress is not None:
        progress(1, 2)
    qs_max = {}
    for mode in modes:
        m = measure(geometry, qs.encoders, lengths_from_lasers(geometry, qs.lasers), mode=mode,
                    covariance=cov if mode == "fused" else None)
        use = m.gain < PAPER_GAIN_LIMIT if mode == "paper" else np.ones(len(motors), bool)
        qs_max[mode] = float(np.max(np.linalg.norm(m.tip - qs.tip_true, axis=-1)[use]))
    vm_dyn = VirtualMachine(geometry)
    run = run_trajectory(vm_dyn, build_trajectory(trajectory, geometry, speed=speed, dt=vm_dyn.model.opt.timestep),
                         noise=False)
    if progress is not None:
        progress(2, 2)
    dyn, bound, dyn_ok = {}, {}, True
    for mode in modes:
        est = measure(geometry, run.encoders, lengths_from_lasers(geometry, run.lasers), mode=mode, strict=False,
                      covariance=cov if mode == "fused" else None)
        err = np.linalg.norm(est.tip - run.tip_true, axis=-1)
        use = est.ok & (est.gain < PAPER_GAIN_LIMIT)
        allowed = np.full(len(err), np.inf)
        allowed[use] = _residual_bound(geometry, est, use, run.residual[use], mode, rm)
        dyn[mode] = float(np.max(err[use])) if np.any(use) else float("nan")
        bound[mode] = float(np.max(allowed[use])) if np.any(use) else float("nan")
        dyn_ok &= bool(np.all(err[use] <= allowed[use] + 1e-15))
    qs_ok = all(v <= limit for v in qs_max.values())
    return NominalAgreement(configurations=len(motors), quasi_static_max=qs_max,
                            quasi_static_residual_max=qs.max_residual, dynamic_max=dyn,
                            dynamic_residual_max=float(np.max(run.residual)),
                            dynamic_trajectory=trajectory, dynamic_bound=bound, dynamic_speed=speed,
                            limit=limit, quasi_static_passed=qs_ok, dynamic_passed=dyn_ok,
                            passed=qs_ok and dyn_ok, run=run, machine=vm_dyn)


def _residual_bound(geometry, est, use, residual, mode, weights):
    """First-order bound of the tip error a constraint violation ``residual`` can cause: each
    pivot coordinate and leg length off by at most r, each leg angle by at most 2 r / l_min
    (the frame modes: each leg's axis off its pivot by r across it, the bore offsets' columns),
    through the analytic Jacobian at the measured state."""
    frame = mode in ("mechanism", "fused")
    cols = np.concatenate([INDEX.pivot.ravel(), INDEX.length, INDEX.bore.ravel() if frame else [INDEX.etheta]])
    tip, motors, pivots, lengths = est.tip[use], est.motors[use], est.pivots[use], est.lengths[use]
    jac = np.zeros((len(tip), N_PARAMETERS))  # (n, N) column norms (those of cols; the others unread)
    starts = list(range(0, len(tip) - _CHUNK + 1, _CHUNK)) or [0] * bool(len(tip))  # the last takes the remainder
    for start, stop in zip(starts, starts[1:] + [len(tip)]):  # row by row the same: chunks that stay in the cache
        rows = slice(start, stop)
        state = NominalState(geometry, tip[rows], motors[rows], pivots[rows], lengths[rows])
        # only the columns read here are formed (the others zero; these the full Jacobian's to the bit)
        jac[rows, cols] = np.linalg.norm(jacobian(state, mode=mode, inputs=weights, columns=cols)[..., cols], axis=-2)
    per_r = jac[:, INDEX.pivot.ravel()].sum(-1) + jac[:, INDEX.length].sum(-1)
    if frame:
        per_r = per_r + jac[:, INDEX.bore.ravel()].sum(-1)
    else:
        per_r = per_r + jac[:, INDEX.etheta] * 2.0 / geometry.leg_length_limits[0]
    return per_r * residual
