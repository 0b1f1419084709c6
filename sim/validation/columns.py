"""Check: the analytic Jacobian column by column against the physics.

Each parameter injected alone into the physics with a small size, at every measuring point:
the simulated estimation error e against ``J[:, k] delta``, where ``delta`` is the input error
the physics realised (the model's input minus the truth, read off the simulator's true
pivots, tip and frame). Worst relative difference per parameter <= 2 %, and |e| <= 1e-12 m
where the analytic column is zero.

The bore offsets (eb1_i, eb2_i; Table 1's eb, 1 um along one axis across leg i). Paper mode:
a first-order column (through Eq 6's angle), judged as the others. Encoder mode: zero to
first order. The line pivot-tip is ``L_i = sqrt(l_i^2 + |o|^2)`` long where the laser
measures l_i, so the estimate trilaterates with a radius short by
``L_i - l_i = |o|^2 / (l_i + L_i) <= |o|^2 / 2 l_i``, and
``|e| <= |d tip / d l_i| |o|^2 / (2 l_i)`` (the second-order bound: 2.4e-12 m times the length
gain at 1 um). The check asserts |e| below that bound (with the 2 % the other columns get,
for rounding) and reports |e| / bound.

The thermal terms (dT, dTdx, dTdy, dTdz): the twin at a uniform offset of 1 K or a gradient of
1 K/m along one axis (:data:`THERMAL_DELTA`; every part expands by alpha L dT, :mod:`sim.thermal`):
``e`` against ``J[:, k] theta``, the injected field itself being the parameter's value.
The real guides, joints and lasers (the parameter group ``components``: gsr_i, gst_i, gp_i, gy_i,
rox_i..roz_i, lin_i): each injected alone as its seeded profile (:class:`sim.ComponentErrors`, seed
:data:`COMPONENT_SEED`) on one leg and one component, scaled to an rms effect of delta (the pitch
and yaw to an rms angle delta / |a_i|, a_i the Abbe arm), the others zero; the realised input at
each point is the profile's value where the twin evaluated it: the straightness and the angles at
the point's motor coordinates, the run-out at the joint's solved rotation (read off the twin's
true pivots and tip), the linearity at the true reading. So the check covers the twin's
per-configuration hook (the run-out's fixed point too) and the columns' geometry (the guide
frames, the Abbe arm) at once. Paper mode, the pitch and yaw of a computed (non-reference)
pivot: the first order moves it along its own motor path, which the computed height follows
exactly (a zero column); the twin's exact rotation ``(R - I) a`` adds ``theta x (theta x a) / 2``
across the path, so |e| is held to the second-order bound ``|d tip / d p_i| |theta|^2 |a| / 2``
(reported as |e| / bound, as for the bore offsets).
The four measuring modes (:data:`kinematics.MODES`): the fused mode weighted by the readings'
covariance of ``weights`` (Table 1's actual values by default) at the nominal state, in the
Jacobian and in the estimate alike. The frame modes (mechanism, fused) use all three pair angles:
etheta is injected as a common change of the three (every leg turned about the apex, the
rotations of least norm that grow the three angles by the same amount, found on the twin), and
each leg's rotation (er1_i, er2_i) on its own; the mechanism mode does not read the lasers
(zero columns l_i, ecos, eab: |e| <= 1e-12 m).

The elastic terms (dE_rel, dwall, :mod:`errors.elastic`) are the compensation's error on the
elastic frame: the rigid twin of this check has no deflection to compensate, so they are not
injected here (:data:`CHECKED_PARAMETERS`); their columns are judged on the elastic twin by
:func:`sim.validation.elastic.elastic_column_check`.

Sign convention: ``delta = model input - truth``, so ``e = estimate - truth ~ J delta``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from errors import (INDEX, N_PARAMETERS, PARAMETER_GROUPS, PARAMETER_NAMES, THERMAL_PARAMETER_NAMES, InputModel,
                    NominalState, jacobian, reading_covariance, reading_model)
from kinematics import (LEGS, MODES, Geometry, Profile, TemperatureField, home_pose, inverse, laser_readings,
                        lengths_from_lasers, measure)

from .. import ComponentErrors, Perturbation, SimInputError, inject, measure_perturbed
from .nominal import PAPER_GAIN_LIMIT

__all__ = ["ColumnCheck", "column_check", "column_task", "COLUMN_DELTA", "COLUMN_TOLERANCE", "ZERO_COLUMN_LIMIT",
           "THERMAL_DELTA", "COMPONENT_SEED", "CHECKED_PARAMETERS", "realised_inputs", "bore_offsets", "leg_rotations",
           "component_parameter", "single_component"]

COLUMN_DELTA = 1e-6  # m (angles: the equivalent over the home leg length)
#: the thermal terms' injected sizes: dT 1 K, each gradient component 1 K/m (they move the tip by
#: up to ~1 um, as COLUMN_DELTA does the geometric parameters)
THERMAL_DELTA = {"dT": 1.0, "dTdx": 1.0, "dTdy": 1.0, "dTdz": 1.0}
COLUMN_TOLERANCE = 0.02  # worst relative difference allowed
ZERO_COLUMN_LIMIT = 1e-12  # m, |e| where the analytic column is zero
COMPONENT_SEED = 2024  # the seeded profiles the components' columns are checked with
COMPONENT_NAMES = PARAMETER_GROUPS["components"]
#: the parameters this check injects into the rigid twin: every one but the elastic terms
#: (module docstring)
CHECKED_PARAMETERS = tuple(n for n in PARAMETER_NAMES if n not in PARAMETER_GROUPS["elastic"])


def _pair_angles(pivots, tip):
    u = pivots - tip[..., None, :]
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return np.arccos(np.clip(np.sum(u[..., [0, 1, 2], :] * u[..., [1, 2, 0], :], -1), -1.0, 1.0))


def realised_inputs(geometry: Geometry, qs, perturbation: Perturbation | None = None) -> np.ndarray:
    """The input errors (model input - truth) the physics realised at each configuration, (n, N).

    Pivots: the model's pivots (nominal paths at the encoder readings) minus the simulator's
    true pivot centres; lengths: ``d_i + r_i`` minus the true ``|p_i - tip|``; etheta: the
    nominal beta minus the true angle between the lines pivot-tip (the paper mode's Eq (6)
    input). ``ecos`` and ``eab`` are length errors: they appear in the
    l_i entries (their columns are the sum of the l_i columns). ``etheta`` is averaged over
    the pairs that contain the paper mode's reference leg b, (a,b) and (b,c), the angles its
    Eq (6) uses. Bore offsets: minus ``perturbation``'s eb offsets (the model assumes none; the
    offset is a site fixed on the rigid runner, so the physics realises exactly what was injected);
    the legs' rotations likewise minus its etheta rotations (a body's orientation, exact).
    """
    model_pivots = geometry.pivots(qs.encoders)
    dp = model_pivots - qs.pivots_true  # (n, leg, coord)
    true_l = np.linalg.norm(qs.pivots_true - qs.tip_true[:, None, :], axis=-1)
    dl = lengths_from_lasers(geometry, qs.lasers) - true_l
    dbeta = geometry.leg_angles - _pair_angles(qs.pivots_true, qs.tip_true)
    out = np.zeros((len(qs.encoders), N_PARAMETERS))
    out[:, INDEX.pivot] = dp
    out[:, INDEX.length] = dl
    out[:, INDEX.etheta] = dbeta[:, :2].mean(axis=-1)  # pairs (a,b), (b,c)
    if perturbation is not None:
        out[:, INDEX.bore] = -bore_offsets(perturbation)
        comp = perturbation.components
        if comp is not None:  # the profiles where the twin evaluated them (module docstring)
            vals = comp.guide_values(qs.encoders)
            if "straightness" in vals:
                out[:, INDEX.straightness] = -vals["straightness"]
            if "pitch_yaw" in vals:
                out[:, INDEX.angles] = -vals["pitch_yaw"]
            out[:, INDEX.runout] = -comp.runout(_joint_rotations(geometry, qs))
            out[:, INDEX.linearity] = comp.linearity(true_l - geometry.dead_distance)
        out[:, INDEX.rotation] = -leg_rotations(perturbation)
    return out


def leg_rotations(perturbation: Perturbation) -> np.ndarray:
    """The legs' rotations (3, 2) rad a perturbation injects (its ``etheta`` injections, summed)."""
    return _per_leg(perturbation, "etheta", "rotation")


def _per_leg(perturbation: Perturbation, source: str, key: str) -> np.ndarray:
    """(3, 2): the systematic ``key`` of ``perturbation``'s ``source`` injections, summed per leg."""
    out = np.zeros((3, 2))
    for inj in perturbation.injections:
        if inj.source == source:
            out[LEGS.index(inj.leg)] += inj.systematic[key]
    return out


def _joint_rotations(geometry: Geometry, qs) -> np.ndarray:
    """The frame's rotation vectors from home (n, 3) rad, from the true pivots and tip (the body
    points l_i v_i fitted onto p_i - tip: Kabsch)."""
    legs = qs.pivots_true - qs.tip_true[:, None, :]
    body = np.linalg.norm(legs, axis=-1)[..., None] * geometry.leg_directions  # (n, 3, 3)
    u, _, vt = np.linalg.svd(np.einsum("nli,nlj->nij", legs, body))
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ (np.eye(3) * np.stack([np.ones_like(d), np.ones_like(d), d], -1)[:, None, :]) @ vt
    rel = r @ home_pose(geometry).rotation.T
    angle = np.arccos(np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0))
    axis = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]], -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(angle > 0, angle / (2 * np.sin(angle)), 0.5)
    return axis * scale[:, None]


def component_parameter(name: str) -> tuple:
    """``(source, leg index, component)`` of a component parameter (e.g. "gy_b" -> ("pitch_yaw", 1, 1))."""
    k = PARAMETER_NAMES.index(name)
    for source, index in (("straightness", INDEX.straightness), ("pitch_yaw", INDEX.angles),
                          ("runout", INDEX.runout), ("linearity", INDEX.linearity[:, None])):
        hit = np.argwhere(index == k)
        if hit.size:
            return source, int(hit[0, 0]), int(hit[0, 1])
    raise SimInputError(f"{name!r} is not a component parameter; expected one of {COMPONENT_NAMES}")


def single_component(geometry: Geometry, name: str, delta: float, seed: int = COMPONENT_SEED) -> ComponentErrors:
    """The seeded profile of component parameter ``name`` alone (one leg, one component; the others
    zero), scaled so that its rms effect is ``delta`` m (module docstring)."""
    source, leg, c = component_parameter(name)
    full = ComponentErrors.draw(geometry, seed, (source,))
    spec = geometry.components
    sigma = {"straightness": lambda: spec.guides.straightness / 3,
             "pitch_yaw": lambda: (spec.guides.pitch, spec.guides.yaw)[c] / 3,
             "runout": lambda: spec.joints.runout / 3, "linearity": lambda: spec.linearity.linearity / 3}[source]()
    target = delta / np.linalg.norm(full.abbe[leg]) if source == "pitch_yaw" else delta
    mask = np.zeros(full.profiles[source][leg].dim_out)
    mask[c] = target / sigma
    profiles = tuple(p.scaled(mask) if i == leg else Profile.zero(p.dim_in, p.dim_out)
                     for i, p in enumerate(full.profiles[source]))
    return dataclasses.replace(full, profiles={source: profiles}, scale={source: float(mask[c])})


def bore_offsets(perturbation: Perturbation) -> np.ndarray:
    """The runner-bore offsets (3, 2) m a perturbation injects (its ``eb`` injections, summed)."""
    return _per_leg(perturbation, "eb", "offset")


@dataclasses.dataclass(frozen=True, eq=False)
class ColumnCheck:
    """Per parameter and mode: the worst relative difference |e - J delta| / |J delta| over
    the points (non-zero columns) or the largest |e| (zero columns)."""

    delta: float
    worst: dict  # mode -> {parameter: relative difference or |e| m}
    zero_column: dict  # mode -> {parameter: bool}
    points_used: dict  # mode -> list of 1-based point numbers
    notes: dict  # parameter -> str (what was injected, what the physics realised)
    assumption_gap: dict  # mode -> {ecos, eab: worst |e - J_k delta| / |J_k delta|, delta as injected}
    second_order: dict  # mode -> {bore parameter with a zero column: worst |e| / second-order bound}
    second_order_bound: dict  # mode -> {bore parameter with a zero column: largest bound m}
    passed_by_parameter: dict  # mode -> {parameter: bool}
    passed: bool

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _injections(geometry: Geometry, delta: float, only=None):
    """parameter -> (Perturbation, note): a physical change realising that one parameter (only those
    in ``only`` when given: a component's seeded profile costs a draw)."""
    out = {}

    def want(name):
        return only is None or name in only

    for c, axis in enumerate("xyz"):
        for i, leg in enumerate(LEGS):
            off = np.zeros(3)
            off[c] = delta
            where = axis
            if axis == "z":  # along the motor path (z component 1): its height, as the models mean
                off = delta * geometry.motor_direction[i]
                where = "its motor path (z)"
            if want(f"{axis}_{leg}"):
                out[f"{axis}_{leg}"] = (Perturbation.of(inject("es", leg, offset=off)),
                                        f"spherical joint {leg} centre moved {delta * 1e6:g} um along {where}")
    for leg in (leg for leg in LEGS if want(f"l_{leg}")):
        out[f"l_{leg}"] = (Perturbation.of(inject("ed", leg, bias=delta)),
                           f"laser {leg} bias {delta * 1e6:g} um")
    r_home = float(np.mean(laser_readings(geometry, home_pose(geometry).lengths)))
    phi = math.acos(r_home / (r_home + delta))
    out["ecos"] = (Perturbation.of(*[inject("ecos", leg, tilt=[phi, 0.0]) for leg in LEGS]),
                   f"every laser beam tilted {phi * 1e3:.3f} mrad: r (1/cos phi - 1) = {delta * 1e6:g} um "
                   f"at the home reading; the physics scales it with each reading r_i")
    offset = geometry.error_table("actual").eab_offset  # the beam offset of Table 1 (actual values)
    angle = math.atan(delta / offset)
    out["eab"] = (Perturbation.of(*[inject("eab", leg, offset=offset, angle=angle) for leg in LEGS]),
                  f"every beam offset {offset * 1e3:g} mm, reflectors tilted {angle * 1e3:.3f} mrad: "
                  f"offset x tan(angle) = {delta * 1e6:g} um on each length")
    l_home = geometry.home_leg_length
    out["etheta"] = (None, "every leg turned about the apex (the rotations of least norm) so that the three "
                           f"angles a-b, b-c, c-a grow by {delta / l_home * 1e6:.3f} urad ({delta * 1e6:g} um over "
                           f"{l_home * 1e3:.4g} mm)")
    for i, leg in enumerate(LEGS):
        for k in range(2):
            rot = np.zeros(2)
            rot[k] = delta / l_home
            if not want(PARAMETER_NAMES[INDEX.rotation[i, k]]):
                continue
            out[PARAMETER_NAMES[INDEX.rotation[i, k]]] = (
                Perturbation.of(inject("etheta", leg, rotation=rot)),
                f"leg {leg} turned about the apex by {rot[k] * 1e6:.3f} urad about its frame's {'xy'[k]} "
                "(the angles of its two pairs change)")
    for i, leg in enumerate(LEGS):
        for k in range(2):
            off = np.zeros(2)
            off[k] = delta
            if not want(PARAMETER_NAMES[INDEX.bore[i, k]]):
                continue
            out[PARAMETER_NAMES[INDEX.bore[i, k]]] = (
                Perturbation.of(inject("eb", leg, offset=off)),
                f"runner {leg}'s bore {delta * 1e6:g} um off the pivot along the leg frame's {'xy'[k]} "
                "(the leg axis misses the pivot; the laser measures along the axis)")
    for k, name in enumerate(THERMAL_PARAMETER_NAMES):
        v = THERMAL_DELTA[name]
        out[name] = (Perturbation.none(), f"the machine {v:g} K above the reference temperature" if k == 0 else
                     f"a temperature gradient of {v:g} K/m along {'xyz'[k - 1]} about O: every part expands by "
                     "alpha L dT at its temperature")
    what = {"straightness": "guide {leg}'s straightness along {axis} (its seeded profile, rms {rms})",
            "pitch_yaw": "carriage {leg}'s {axis} (its seeded profile, rms {rms} about the read head: "
                         "the pivot moves (R - I) a along the motor path)",
            "runout": "joint {leg}'s run-out along world {axis} (its seeded profile, rms {rms}, at the solved "
                      "rotation)",
            "linearity": "laser {leg}'s linearity error (its seeded profile, rms {rms}, at the reading)"}
    for name in COMPONENT_NAMES:
        if not want(name):
            continue
        source, i, c = component_parameter(name)
        comp = single_component(geometry, name, delta)
        axis = {"straightness": ("e_r", "e_t"), "pitch_yaw": ("pitch", "yaw"), "runout": "xyz",
                "linearity": ("",)}[source][c]
        rms = (f"{delta / np.linalg.norm(comp.abbe[i]) * 1e6:.3g} urad" if source == "pitch_yaw"
               else f"{delta * 1e6:g} um")
        out[name] = (Perturbation.none().with_components(comp), what[source].format(leg=LEGS[i], axis=axis, rms=rms))
    return out


def _thermal_field(name: str) -> TemperatureField | None:
    """The temperature field injected for a thermal parameter (None for the others)."""
    if name not in THERMAL_PARAMETER_NAMES:
        return None
    theta = np.zeros(4)
    theta[THERMAL_PARAMETER_NAMES.index(name)] = THERMAL_DELTA[name]
    return TemperatureField(offset=float(theta[0]), gradient=tuple(float(v) for v in theta[1:]))


def _etheta_perturbation(geometry, motors, dbeta):
    """Rotations of the three legs (about their body x and y) that grow the three pair angles by
    dbeta: the pair angles respond linearly to the six rotation components, measured on the twin;
    the rotations of least norm (no turn of the whole frame, which changes no angle)."""
    base = measure_perturbed(geometry, Perturbation.none(), motors[:1], random=False)
    b0 = _pair_angles(base.pivots_true, base.tip_true)[0]
    h = 1e-5
    cols = []
    for i, leg in enumerate(LEGS):
        for e in np.eye(2) * h:
            qs = measure_perturbed(geometry, Perturbation.of(inject("etheta", leg, rotation=e)), motors[:1],
                                   random=False)
            cols.append((_pair_angles(qs.pivots_true, qs.tip_true)[0] - b0) / h)
    rot = np.linalg.lstsq(np.stack(cols, -1), np.full(3, dbeta), rcond=None)[0].reshape(3, 2)
    return Perturbation.of(*[inject("etheta", leg, rotation=rot[i]) for i, leg in enumerate(LEGS)])


def column_task(name: str, geometry: Geometry, motors, delta: float, jac: dict, use: dict, tolerance: float,
                covariance=None) -> dict:
    """One parameter of the column check (a task): inject it, measure every point, and judge each
    mode's column (``jac`` {mode: (n, 3, N)}, ``use`` {mode: (n,) bool}; ``covariance`` (n, 6, 6)
    m^2 the fused mode's weights, as in its Jacobian). Returns the
    parameter's ``worst``, ``zero``, ``ok``, ``gap`` and (bore offsets in encoder mode, zero to
    first order) ``second`` / ``second_bound`` per mode, and its ``note``."""
    pert, note = _injections(geometry, delta, only=(name,))[name]
    if pert is None:
        pert = _etheta_perturbation(geometry, motors, delta / geometry.home_leg_length)
    field = _thermal_field(name)
    # on the process's shared engine (no model copy per task): VirtualMachine(geometry, pert,
    # temperature=field).measure(motors, random=False, approach=1)'s numbers (tested)
    qs = measure_perturbed(geometry, pert, motors, random=False, approach=1, temperature=field)
    real = realised_inputs(geometry, qs, pert)
    if field is not None:  # the parameter is the field itself (its input errors are in real's pivots, lengths)
        real[:, PARAMETER_NAMES.index(name)] = THERMAL_DELTA[name]
    k = PARAMETER_NAMES.index(name)
    bore_leg = {PARAMETER_NAMES[INDEX.bore[i, c]]: i for i in range(3) for c in range(2)}
    angle_leg = {PARAMETER_NAMES[INDEX.angles[i, c]]: i for i in range(3) for c in range(2)}
    out = {"note": note, "worst": {}, "zero": {}, "ok": {}, "gap": {}, "second": {}, "second_bound": {}}
    for mode in jac:
        est = measure(geometry, qs.encoders, lengths_from_lasers(geometry, qs.lasers), mode=mode, strict=False,
                      covariance=covariance if mode == "fused" else None)
        e = (est.tip - qs.tip_true)[use[mode]]
        j = jac[mode][use[mode]]
        d = real[use[mode]]
        if name in ("ecos", "eab"):  # length errors: the column is the sum of the l_i columns
            pred = np.einsum("nki,ni->nk", j[..., INDEX.length], d[:, INDEX.length])
            # the analytic model's assumption: one common length error of the injected size
            common = j[:, :, k] * delta
            if np.any(common != 0):  # (the mechanism mode reads no laser: a zero column, no gap)
                out["gap"][mode] = float(np.max(np.linalg.norm(e - common, axis=-1)
                                                / np.linalg.norm(common, axis=-1)))
        else:
            pred = j[:, :, k] * d[:, k, None]
        col_zero = bool(np.all(np.abs(j[:, :, k]) == 0.0))
        out["zero"][mode] = col_zero
        if col_zero and name in bore_leg:  # zero to first order: the second-order bound (module docstring)
            i = bore_leg[name]
            o2 = float(np.sum(bore_offsets(pert) ** 2))
            axial = lengths_from_lasers(geometry, qs.lasers)[use[mode], i]
            bound = np.linalg.norm(j[:, :, INDEX.length[i]], axis=-1) * o2 / (2.0 * axial)
            out["worst"][mode] = float(np.max(np.linalg.norm(e, axis=-1)))
            out["second"][mode] = float(np.max(np.linalg.norm(e, axis=-1) / bound))
            out["second_bound"][mode] = float(np.max(bound))
            out["ok"][mode] = out["second"][mode] <= 1.0 + tolerance
        elif col_zero and name in angle_leg:  # paper mode, a computed height: the second-order bound
            i = angle_leg[name]
            arm = float(np.linalg.norm(pert.components.abbe[i]))
            block = np.linalg.norm(j[..., INDEX.pivot[i]], axis=(-2, -1))  # |d tip / d p_i| (Frobenius)
            bound = block * d[:, k] ** 2 * arm / 2  # (R - I) a - theta x a: |theta|^2 |a| / 2
            out["worst"][mode] = float(np.max(np.linalg.norm(e, axis=-1)))
            out["second"][mode] = float(np.max(np.linalg.norm(e, axis=-1) / np.maximum(bound, ZERO_COLUMN_LIMIT)))
            out["second_bound"][mode] = float(np.max(bound))
            out["ok"][mode] = out["second"][mode] <= 1.0 + tolerance
        elif col_zero:
            out["worst"][mode] = float(np.max(np.linalg.norm(e, axis=-1)))
            out["ok"][mode] = out["worst"][mode] <= ZERO_COLUMN_LIMIT
        else:
            size = np.linalg.norm(pred, axis=-1)
            # where a column vanishes at a point (e.g. d tip/d y_a on the plane y = 0) what
            # is left is second order: judge it against a tenth of the column's largest
            rel = np.linalg.norm(e - pred, axis=-1) / np.maximum(size, 0.1 * size.max())
            out["worst"][mode] = float(np.max(rel))
            out["ok"][mode] = out["worst"][mode] <= tolerance
    return out


def column_check(geometry: Geometry, points, *, delta: float = COLUMN_DELTA, modes=MODES,
                 jacobian_fn=jacobian, tolerance: float = COLUMN_TOLERANCE, weights=None, executor=None,
                 progress=None) -> ColumnCheck:
    """Validate the analytic Jacobian column by column against the physics (module docstring).

    ``jacobian_fn(state, mode=...)`` is the Jacobian under test (``errors.jacobian``; a test
    passes a deliberately wrong one to show the check can fail; the fused mode's gets
    ``inputs=`` its weights too). Paper-mode points whose gain is at least
    :data:`PAPER_GAIN_LIMIT` are left out (δ = 1 um is not small there). ``weights``: the fused
    mode's :class:`~errors.ReadingModel` (or InputModel; default Table 1's actual values). The
    parameters are independent tasks (:func:`column_task`), on ``executor`` when given.
    """
    tips = np.asarray(points, float)
    motors = inverse(geometry, tips)
    state = NominalState.from_tips(geometry, tips, motors=motors)
    rm = reading_model(InputModel.from_table(geometry, "actual") if weights is None else weights)
    jac = {mode: (jacobian_fn(state, mode=mode, inputs=rm) if mode == "fused" else jacobian_fn(state, mode=mode))
           for mode in modes}
    cov = reading_covariance(state, rm) if "fused" in modes else None
    gain = measure(geometry, motors, state.lengths, mode="paper").gain
    use = {mode: (gain < PAPER_GAIN_LIMIT if mode == "paper" else np.ones(len(tips), bool)) for mode in modes}
    args = (geometry, motors, delta, jac, use, tolerance, cov)
    if executor is None:
        parts = []
        for n, name in enumerate(CHECKED_PARAMETERS, 1):
            parts.append(column_task(name, *args))
            if progress is not None:
                progress(n, len(CHECKED_PARAMETERS))
    else:
        parts = executor.map(column_task, CHECKED_PARAMETERS, *args, progress=progress)
    worst = {m: {} for m in modes}
    zero = {m: {} for m in modes}
    ok = {m: {} for m in modes}
    gap = {m: {} for m in modes}
    second, second_bound = {m: {} for m in modes}, {m: {} for m in modes}
    notes = {}
    for name, part in zip(CHECKED_PARAMETERS, parts):
        notes[name] = part["note"]
        for mode in modes:
            worst[mode][name] = part["worst"][mode]
            zero[mode][name] = part["zero"][mode]
            ok[mode][name] = part["ok"][mode]
            for key, into in (("gap", gap), ("second", second), ("second_bound", second_bound)):
                if mode in part[key]:
                    into[mode][name] = part[key][mode]
    return ColumnCheck(delta=delta, worst=worst, zero_column=zero,
                       points_used={m: (np.flatnonzero(use[m]) + 1).tolist() for m in modes},
                       notes=notes, assumption_gap=gap, second_order=second, second_order_bound=second_bound,
                       passed_by_parameter=ok,
                       passed=all(all(v.values()) for v in ok.values()))
