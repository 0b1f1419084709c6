"""Checks of the elastic frame (issue 10): the twin against the closed form and the compensation.

Three checks, each against its stated limit, on the elastic twin (:mod:`sim.elastic`), the
nominal machine:

* **compliance**: the twin's tip compliance (central differences of 1 N tip forces about its
  loaded equilibrium) against the closed form of the statically determinate tripod
  (:func:`errors.compliance.tip_compliance`), bearings rigid as the closed form assumes, at the
  30 measuring points: spectral-norm relative difference <= 1 %.
* **static equilibrium**: every solve's loops closed and its remaining Newton step (its
  distance from the equilibrium) <= 1e-12 m (rad), its force residual reported.
* **compensation**: the physical machine (bearings as the machine file says) under gravity and
  the machine file's probing force in a seeded direction at the 30 points and ``configurations``
  random configurations across the workspace; every measuring mode's estimate compensated
  (:func:`errors.compensation.compensated_measure`, the machine file's frame at the twin's
  gravity) is within 1 % of the uncompensated sag of the twin's tip, the frame's deflection at
  the tip (its displacement from the unloaded, weightless equilibrium) itself. The paper mode's
  gain (up to 100) amplifies the sag's angle change into millimetres, and the compensation's
  remainder by the same gain: its fixed point (the angles evaluated at the estimate they move)
  converges by ~1e-2 per pass there, so it is iterated to convergence (two passes left 2.0 % of
  the deflection at a configuration of gain 91); the encoder mode sees the sag only at second
  order (its uncompensated error, ~1 nm, is already far below 1 % of the sag). The ratio to the
  uncompensated error is reported beside it. The paper mode only
  where its gain at the configuration (the rigid mechanism's at the encoders) is below
  :data:`kinematics.PAPER_GAIN_LIMIT`, as in the nominal agreement.

* **the elastic terms' columns** (:func:`elastic_column_check`): twins whose tubes differ from the
  machine file's (E 1 % low: ``dE_rel`` = +0.01; the wall 10 um thinner: ``dwall`` = +10 um,
  :data:`ELASTIC_COLUMN_DELTA`), measured at the points under gravity and compensated with the
  machine file's frame (the nominal model, at the twin's gravity): the change of each compensated
  mode's error from the nominal twin's, ``e``, against the column times the parameter,
  ``J[:, k] delta`` (:mod:`errors.elastic`). Worst ``|e - J delta| / max(|J delta|, 0.1 max |J delta|)``
  <= :data:`ELASTIC_COLUMN_LIMIT` = 3 %: the first order's remainder (``1 / (1 - dE_rel) - 1 -
  dE_rel``, 1 % of the effect at 1 %), the twin's compliance against the closed form's (1 %,
  :data:`COMPLIANCE_LIMIT`) and the compensation's own remainder (<= 1 % of the sag, whose change
  is again ~1 % of it) added. The encoder mode's column is zero (its estimate does not use the
  frame's angles); its error is second order in the deflection, so it changes by
  ``((1 + r)^2 - 1) |e_0|`` (``r`` the relative change of the twin's deflection at the tip, ``e_0``
  the nominal twin's error, ~1 nm): ``|e| <= 1.1 ((1 + r)^2 - 1) |e_0| + 1e-12 m``, the 10 % for a
  change of the deflection that is not uniform (the bearings' share does not change with E, the
  wall moves the weight and the stiffness apart), 1e-12 m the equilibrium's limit.

The geometric checks (:mod:`.nominal`, :mod:`.columns`, :mod:`.ensemble` but its elastic-thermal
ensembles, :mod:`.points30`) run on the rigid frame: the geometric model of the paper leaves the frame's deflection out, and
the elastic twin's sag reaches the paper mode's estimate at first order (tens of um) and the
encoder mode's at second order (measured here: ``encoder_uncompensated_max_m``, ~1 nm, the
nominal agreement's limit).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from errors import (COMPENSATED_MODES, PARAMETER_GROUPS, InputModel, NominalState, ReadingModel, jacobian,
                    parameter_index, reading_covariance)
from errors.compensation import compensated_measure
from errors.compliance import FrameModel, gravity_sag, relative_difference, tip_compliance
from kinematics import (MODES, PAPER_GAIN_LIMIT, Geometry, forward, inverse, lengths_from_lasers, measure,
                        measuring_points, random_configurations)

from .. import VirtualMachine
from ..statics import equilibria, twin_compliance

__all__ = ["ElasticCheck", "elastic_check", "tubes_changed", "COMPLIANCE_LIMIT", "EQUILIBRIUM_LIMIT", "COMPENSATION_LIMIT",
           "ElasticColumnCheck", "elastic_column_check", "ELASTIC_COLUMN_DELTA", "ELASTIC_COLUMN_LIMIT"]

COMPLIANCE_LIMIT = 0.01  # twin vs closed form, relative (spectral norm), every measuring point
EQUILIBRIUM_LIMIT = 1e-12  # m (rad): loops and the remaining Newton step
COMPENSATION_LIMIT = 0.01  # compensated residual / the frame's deflection, every point and mode
#: the elastic terms injected into the twin's tubes: E 1 % low, the wall 10 um thinner (model - truth)
ELASTIC_COLUMN_DELTA = {"dE_rel": 0.01, "dwall": 10e-6}
#: worst relative difference of the twin's compensated error change from the column (module docstring)
ELASTIC_COLUMN_LIMIT = 0.03
_SECOND_ORDER_SLACK = 0.1  # the encoder mode's second-order bound: a non-uniform change of the deflection
_ABSOLUTE = EQUILIBRIUM_LIMIT  # m, the equilibrium's limit, added to the encoder mode's bound


@dataclasses.dataclass(frozen=True, eq=False)
class ElasticColumnCheck:
    """The elastic terms' columns against twins with other tubes (SI; module docstring).

    delta : {parameter: value}    the injected dE_rel (relative) and dwall (m)
    worst : {mode: {parameter: float}}   worst relative difference (compensated modes) or, in the
                                  encoder mode, worst |e| / its second-order bound
    change_max : {mode: {parameter: m}}  largest |e| (the twin's change of the compensated error)
    column_max : {mode: {parameter: m}}  largest |J delta| (0 in the encoder mode)
    points_used : {mode: int}
    """

    delta: dict
    worst: dict
    change_max: dict
    column_max: dict
    points_used: dict
    limit: float = ELASTIC_COLUMN_LIMIT

    @property
    def passed_by_parameter(self) -> dict:
        return {m: {p: (v <= self.limit if m in COMPENSATED_MODES else v <= 1.0) for p, v in w.items()}
                for m, w in self.worst.items()}

    @property
    def passed(self) -> bool:
        return all(all(v.values()) for v in self.passed_by_parameter.values())

    def to_dict(self) -> dict:
        return {"passed": self.passed, "limit": self.limit, "delta": dict(self.delta), "worst": self.worst,
                "change_max_m": self.change_max, "column_max_m": self.column_max, "points_used": self.points_used,
                "passed_by_parameter": self.passed_by_parameter}


def tubes_changed(geometry: Geometry, delta: dict) -> Geometry:
    """The machine with its tubes as the truth of the elastic terms ``delta`` ({"dE_rel": relative,
    "dwall": m}, model - truth; a missing one 0): E (1 - dE_rel), wall - dwall."""
    legs = geometry.physics.legs
    legs = dataclasses.replace(legs, youngs_modulus=legs.youngs_modulus * (1.0 - float(delta.get("dE_rel", 0.0))),
                               wall=legs.wall - float(delta.get("dwall", 0.0)))
    return geometry.with_changes(physics=dataclasses.replace(geometry.physics, legs=legs))


def _tubes_changed(geometry: Geometry, name: str, value: float) -> Geometry:
    return tubes_changed(geometry, {name: value})


def elastic_column_check(geometry: Geometry, *, points=None, delta=None, modes=MODES,
                         jacobian_fn=jacobian) -> ElasticColumnCheck:
    """The elastic terms' columns (:mod:`errors.elastic`) against twins whose tubes differ from the
    machine file's (module docstring); ``points`` default the 30 measuring points; ``jacobian_fn``
    the Jacobian under test (a test passes a wrong one; the fused mode's gets ``inputs=``)."""
    delta = dict(ELASTIC_COLUMN_DELTA if delta is None else delta)
    names = PARAMETER_GROUPS["elastic"]
    if set(delta) - set(names):
        from ..exceptions import SimInputError

        raise SimInputError(f"delta names parameters of the group elastic {names}, got {sorted(delta)}")
    tips = measuring_points(geometry) if points is None else np.asarray(points, float)
    z = inverse(geometry, tips)
    state = NominalState.from_tips(geometry, tips, motors=z)
    rm = ReadingModel(InputModel.from_table(geometry, "actual"))
    cov = _fused_covariance(geometry)
    vm0 = VirtualMachine(geometry, frame="elastic")
    g = tuple(float(v) for v in vm0.model.opt.gravity)
    frame = FrameModel.from_geometry(geometry, gravity=g)  # the nominal model, at the twin's gravity
    gain = measure(geometry, z, state.lengths, mode="paper").gain

    def errors_of(q):
        lengths = lengths_from_lasers(geometry, q.lasers)
        out = {}
        for mode in modes:
            kw = {"covariance": cov} if mode == "fused" else {}
            est = compensated_measure(geometry, q.encoders, lengths, mode=mode, frame=frame, strict=False, **kw)
            out[mode] = est.tip - q.tip
        return out

    q0 = equilibria(vm0, z)
    e0 = errors_of(q0)
    sag0 = np.linalg.norm(q0.tip - equilibria(vm0, z, gravity=False).tip, axis=-1)
    jac = {m: (jacobian_fn(state, mode=m, inputs=rm) if m == "fused" else jacobian_fn(state, mode=m)) for m in modes}
    use = {m: (gain < PAPER_GAIN_LIMIT if m == "paper" else np.ones(len(z), bool)) for m in modes}
    worst, change, column = ({m: {} for m in modes} for _ in range(3))
    for name, value in delta.items():
        q = equilibria(VirtualMachine(_tubes_changed(geometry, name, value), frame="elastic"), z)
        e1 = errors_of(q)
        r = np.linalg.norm(q.tip - q0.tip, axis=-1) / sag0  # the deflection's relative change
        k = parameter_index(name)
        for m in modes:
            u = use[m] & np.all(np.isfinite(e1[m]) & np.isfinite(e0[m]), axis=-1)
            e = (e1[m] - e0[m])[u]
            pred = jac[m][u][:, :, k] * value
            size = np.linalg.norm(pred, axis=-1)
            change[m][name] = float(np.max(np.linalg.norm(e, axis=-1)))
            column[m][name] = float(np.max(size))
            if m in COMPENSATED_MODES:
                rel = np.linalg.norm(e - pred, axis=-1) / np.maximum(size, 0.1 * size.max())
                worst[m][name] = float(np.max(rel))
            else:  # the encoder mode: a zero column, the change second order (module docstring)
                bound = (1.0 + _SECOND_ORDER_SLACK) * ((1.0 + r[u]) ** 2 - 1.0) * np.linalg.norm(e0[m][u], axis=-1)
                worst[m][name] = float(np.max(np.linalg.norm(e - pred, axis=-1) / (bound + _ABSOLUTE)))
    return ElasticColumnCheck(delta=delta, worst=worst, change_max=change, column_max=column,
                              points_used={m: int(np.sum(use[m])) for m in modes})


@dataclasses.dataclass(frozen=True, eq=False)
class ElasticCheck:
    """The elastic frame's checks (SI; module docstring)."""

    points: int
    configurations: int
    compliance_twin: np.ndarray  # (30, 3, 3) m/N, bearings rigid, gravity on
    compliance_closed_form: np.ndarray  # (30, 3, 3)
    compliance_difference: np.ndarray  # (30,) relative
    sag_twin: np.ndarray  # (30, 3) m, bearings rigid
    sag_closed_form: np.ndarray  # (30, 3) m
    loop_residual_max: float
    step_max: float
    force_residual_max: float
    iterations_max: int
    deflection: np.ndarray  # (n,) m, |loaded - unloaded weightless tip|, the physical machine
    uncompensated: dict  # mode -> (n,) m (NaN where not used)
    compensated: dict  # mode -> (n,) m
    probing_force: float
    seconds_per_configuration: float
    mj_forward_seconds: float
    states: tuple = ()  # (loaded, weightless) Equilibria at the points, bearings rigid (the Rerun log's)
    columns: "ElasticColumnCheck | None" = None  # the elastic terms' columns (elastic_column_check)
    compliance_limit: float = COMPLIANCE_LIMIT
    equilibrium_limit: float = EQUILIBRIUM_LIMIT
    compensation_limit: float = COMPENSATION_LIMIT

    @property
    def compliance_passed(self) -> bool:
        return bool(np.all(self.compliance_difference <= self.compliance_limit))

    @property
    def equilibrium_passed(self) -> bool:
        return self.loop_residual_max <= self.equilibrium_limit and self.step_max <= self.equilibrium_limit

    def compensation_ratio(self, mode: str) -> np.ndarray:
        """(n,) compensated residual / the uncompensated sag, the tip's deflection (NaN where the
        mode is not used): the check's ratio."""
        return self.compensated[mode] / self.deflection

    @property
    def compensation_passed(self) -> bool:
        return all(bool(np.nanmax(self.compensation_ratio(m)) <= self.compensation_limit) for m in self.compensated)

    @property
    def columns_passed(self) -> bool:
        return self.columns is None or self.columns.passed

    @property
    def passed(self) -> bool:
        return self.compliance_passed and self.equilibrium_passed and self.compensation_passed and self.columns_passed

    def to_dict(self) -> dict:
        sag = np.linalg.norm(self.sag_twin, axis=-1)
        modes = {m: {"uncompensated_max_m": float(np.nanmax(self.uncompensated[m])),
                     "compensated_max_m": float(np.nanmax(self.compensated[m])),
                     "compensated_over_deflection_max": float(np.nanmax(self.compensation_ratio(m))),
                     "configurations_over_limit": int(np.sum(self.compensation_ratio(m) > self.compensation_limit)),
                     "compensated_over_uncompensated_error_max": float(np.nanmax(self.compensated[m]
                                                                                / self.uncompensated[m])),
                     "points_used": int(np.sum(np.isfinite(self.compensated[m])))} for m in self.compensated}
        return {
            "passed": self.passed, "points": self.points, "configurations": self.configurations,
            "compliance": {"passed": self.compliance_passed, "limit": self.compliance_limit,
                           "twin_vs_closed_form_max": float(self.compliance_difference.max()),
                           "twin_m_per_N": self.compliance_twin.tolist(),
                           "closed_form_m_per_N": self.compliance_closed_form.tolist()},
            "gravity_sag": {"twin_norm_range_m": [float(sag.min()), float(sag.max())],
                            "twin_vs_closed_form_max_rel": float(np.max(
                                np.linalg.norm(self.sag_twin - self.sag_closed_form, axis=-1)
                                / np.linalg.norm(self.sag_closed_form, axis=-1))),
                            "twin_m": self.sag_twin.tolist()},
            "equilibrium": {"passed": self.equilibrium_passed, "limit_m": self.equilibrium_limit,
                            "loop_residual_max_m": self.loop_residual_max, "step_max": self.step_max,
                            "force_residual_max_N": self.force_residual_max, "iterations_max": self.iterations_max},
            "compensation": {"passed": self.compensation_passed, "limit": self.compensation_limit,
                             "probing_force_N": self.probing_force,
                             "deflection_range_m": [float(self.deflection.min()), float(self.deflection.max())],
                             "modes": modes},
            "elastic_columns": self.columns.to_dict() if self.columns is not None else None,
            "seconds_per_configuration": self.seconds_per_configuration,
            "mj_forward_seconds": self.mj_forward_seconds,
        }


def _fused_covariance(geometry):
    rm = ReadingModel(InputModel.from_table(geometry, "actual"))
    return lambda motors: reading_covariance(NominalState.from_motors(geometry, motors), rm)


def _mj_forward_seconds(vm, repeat: int = 200) -> float:
    import mujoco

    m, d = vm.model, vm.data
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeat):
            mujoco.mj_forward(m, d)
        best = min(best, (time.perf_counter() - t0) / repeat)
    return float(best)


def elastic_check(geometry: Geometry, *, configurations: int = 200, seed: int = 0, points=None,
                  modes=MODES, columns: bool = True) -> ElasticCheck:
    """Run the elastic frame's checks (module docstring); ``points`` default the 30 measuring points;
    ``columns``: with the elastic terms' columns (:func:`elastic_column_check`)."""
    tips = measuring_points(geometry) if points is None else np.asarray(points, float)
    z30 = inverse(geometry, tips)
    rigid_b = VirtualMachine(geometry, frame="elastic", bearings=False)
    g = tuple(float(v) for v in rigid_b.model.opt.gravity)
    frame0 = FrameModel.from_geometry(geometry, bearings=False, gravity=g)
    poses = forward(geometry, z30)
    c_twin = twin_compliance(rigid_b, z30)
    c_cf = tip_compliance(frame0, poses)
    loaded0 = equilibria(rigid_b, z30)
    weightless0 = equilibria(rigid_b, z30, gravity=False)
    sag = loaded0.tip - weightless0.tip
    # the physical machine: bearings as the machine file says, gravity and the probing force
    vm = VirtualMachine(geometry, frame="elastic")
    frame = FrameModel.from_geometry(geometry, gravity=g)
    rng = np.random.default_rng(seed)
    z = np.concatenate([z30, random_configurations(geometry, rng, configurations)])
    direction = rng.standard_normal((len(z), 3))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    f_probe = geometry.probe.probing_force if geometry.probe is not None else 0.0
    force = f_probe * direction
    loaded = equilibria(vm, z, tip_force=force)
    free = equilibria(vm, z, gravity=False)
    deflection = np.linalg.norm(loaded.tip - free.tip, axis=-1)
    lengths = lengths_from_lasers(geometry, loaded.lasers)
    # the paper mode's gain is the configuration's (the rigid mechanism at the encoders): where it
    # is singular (a pivot level with the reference) the sag's angle change alone moves the
    # computed height by sqrt(dz^2) ~ mm, and the gain at that wrong estimate looks moderate
    rigid = forward(geometry, loaded.encoders, strict=False, check_limits=False)
    gain = measure(geometry, rigid.motors, rigid.lengths, mode="paper", strict=False).gain
    unc, comp = {}, {}
    for mode in modes:
        kw = {"covariance": _fused_covariance(geometry)} if mode == "fused" else {}
        est = measure(geometry, loaded.encoders, lengths, mode=mode, strict=False, **kw)
        fixed = compensated_measure(geometry, loaded.encoders, lengths, mode=mode, frame=frame, tip_force=force,
                                    strict=False, **kw)
        use = est.ok & fixed.ok & ((gain < PAPER_GAIN_LIMIT) if mode == "paper" else True)
        unc[mode] = np.where(use, np.linalg.norm(est.tip - loaded.tip, axis=-1), np.nan)
        comp[mode] = np.where(use, np.linalg.norm(fixed.tip - loaded.tip, axis=-1), np.nan)
    runs = (loaded0, loaded, free)
    return ElasticCheck(
        points=len(z30), configurations=int(configurations), compliance_twin=c_twin, compliance_closed_form=c_cf,
        compliance_difference=relative_difference(c_twin, c_cf), sag_twin=sag, sag_closed_form=gravity_sag(frame0, poses),
        loop_residual_max=float(max(r.loop_residual.max() for r in runs)),
        step_max=float(max(r.step.max() for r in runs)),
        force_residual_max=float(max(r.force_residual.max() for r in runs)),
        iterations_max=int(max(r.iterations.max() for r in runs)),
        deflection=deflection, uncompensated=unc, compensated=comp, probing_force=float(f_probe),
        seconds_per_configuration=float(loaded.seconds), mj_forward_seconds=_mj_forward_seconds(vm),
        states=(loaded0, weightless0), columns=elastic_column_check(geometry, points=tips, modes=modes) if columns else None)
