"""Compensation of the elastic frame's deflection in the measuring models (issue 10, 5a).

Gravity and a known tip force (the probing force) bend the legs: each chord apex -> pivot turns
by the leg's deflection at its runner relative to the hub, ``delta_i`` (and the bearings' yield
``c_b F_i``), which :func:`errors.compliance.respond` gives in closed form. What each measuring
mode sees of it, to first order:

``encoder``
    Pivots from the encoders, lengths from the lasers, trilateration: no frame angle enters, and
    the laser measures the leg along its axis, so the deflection enters only at second order
    (the chord's length differs from the leg's by ``|delta|^2 / 2l``-sized terms: on the twin's
    hinge legs ``h L theta^2 / 2 l``, about 1 nm). Nothing to compensate.
``paper``, ``mechanism``, ``fused``
    They take the frame's pairwise leg angles (Eqs 4-6, the mechanism's apex, the fused
    constraints), which the deflection changes by ``dgamma_ij = -(u_i . delta_j / l_j + u_j .
    delta_i / l_i) / sin beta_ij`` (tens of urad, the sag's tens of um at the tip). The
    compensation gives the mode the deflected frame's angles, ``beta + dgamma``, evaluated at
    the estimate (a fixed point, iterated to convergence: :func:`compensated_measure`).

The rigid motion of the hub (its translation and small rotation) changes no angle.

For uncertainty terms of the compensation (issue 10, 5b; not yet a parameter group in
:mod:`errors.parameters`), what it does not know: ``eyoung = (E_model - E_true) / E`` (relative) and
``ewall = wall_model - wall_true`` (m) of the leg tubes. They reach the tip through the angles,
``dgamma(E, wall) - dgamma(E (1 - eyoung), wall - ewall)`` (:func:`elastic_angle_error`,
nonlinear; :func:`elastic_angle_jacobian`, its first order), in the three angle modes only.

The deflections are bilinear in ``1 / EI`` and the tube's mass per length ``mu`` (the frame is
statically determinate: its runner forces come from statics alone, ``F = F_0 + mu F_1``)::

    delta = (A_0 + mu A_1) / EI + c_b (F_0 + mu F_1)

so two closed-form solves give them for any modulus and wall (:func:`deflection_basis`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kinematics import PAIRS, Geometry, LegTubes, measure

from .compliance import STANDARD_GRAVITY, FrameModel, respond
from .exceptions import InputError

__all__ = ["DeflectionBasis", "deflection_basis", "angle_changes", "frame_rotation", "compensated_measure",
           "COMPENSATION_TOL", "MAX_COMPENSATION_PASSES",
           "elastic_angle_error", "elastic_angle_jacobian", "COMPENSATED_MODES"]

#: the modes whose estimate the deflection reaches at first order (through the frame's angles)
COMPENSATED_MODES = ("paper", "mechanism", "fused")
_I, _J = np.array(PAIRS).T


@dataclasses.dataclass(frozen=True, eq=False)
class DeflectionBasis:
    """The chords' deflections of one load case as functions of the tubes' EI and mu (SI).

    a0, a1 : (..., 3, 3)  ``delta_bend = (a0 + mu a1) / EI`` per leg (world, across each leg)
    f0, f1 : (..., 3, 3)  the runner forces ``F = f0 + mu f1`` (N)
    chords : (..., 3, 3)  the pose's chords apex -> pivot (m)
    tube : LegTubes       the tube of the frame model (its EI, mu: the model's values)
    bearing_compliance : m/N
    """

    a0: np.ndarray
    a1: np.ndarray
    f0: np.ndarray
    f1: np.ndarray
    chords: np.ndarray
    tube: LegTubes
    bearing_compliance: float

    def deflection(self, bending_stiffness=None, mass_per_length=None):
        """The chords' deflections (..., 3, 3) m for ``EI`` and ``mu`` (default the model's; real
        or complex, broadcasting against the batch)."""
        ei = self.tube.bending_stiffness if bending_stiffness is None else bending_stiffness
        mu = self.tube.mass_per_length if mass_per_length is None else mass_per_length
        ei, mu = np.asarray(ei)[..., None, None], np.asarray(mu)[..., None, None]
        return (self.a0 + mu * self.a1) / ei + self.bearing_compliance * (self.f0 + mu * self.f1)


def _tube(tube: LegTubes, density: float) -> LegTubes:
    return dataclasses.replace(tube, density=density)


def deflection_basis(frame: FrameModel, pose, *, tip_force=None, gravity: bool = True) -> DeflectionBasis:
    """The :class:`DeflectionBasis` of ``frame`` at ``pose`` (tip, pivots, rotation) under gravity
    (or not) and ``tip_force`` (..., 3) N at the tip: two closed-form solves."""
    ei = frame.tube.bending_stiffness
    rho = frame.tube.density if frame.tube.density > 0 else 1000.0
    light = dataclasses.replace(frame, tube=_tube(frame.tube, 0.0), bearing_compliance=0.0)
    heavy = dataclasses.replace(frame, tube=_tube(frame.tube, rho), bearing_compliance=0.0)
    r0 = respond(light, pose, tip_force, gravity=gravity)
    r1 = respond(heavy, pose, tip_force, gravity=gravity)
    mu1 = heavy.tube.mass_per_length
    chords = np.asarray(pose.pivots, float) - np.asarray(pose.tip, float)[..., None, :]
    return DeflectionBasis(a0=r0.deflection * ei, a1=(r1.deflection - r0.deflection) * ei / mu1, f0=r0.forces,
                           f1=(r1.forces - r0.forces) / mu1, chords=chords, tube=frame.tube,
                           bearing_compliance=frame.bearing_compliance)


def _angles(chords):
    """The pairwise angles (..., 3) of chords (..., 3, 3) (complex-safe)."""
    a, b = chords[..., _I, :], chords[..., _J, :]
    dot = np.sum(a * b, -1)
    return np.arccos(dot / np.sqrt(np.sum(a * a, -1) * np.sum(b * b, -1)))


def angle_changes(basis: DeflectionBasis, deflection=None):
    """The pairwise angle changes (..., 3) rad, pairs (a,b), (b,c), (c,a), of the pose's chords
    under ``deflection`` (default the basis' own, the model's EI and mu). The chords of the
    pose are the undeformed frame (first order: the deformed ones differ by the deflection)."""
    d = basis.deflection() if deflection is None else deflection
    return _angles(basis.chords + d) - _angles(basis.chords + 0.0 * d)


def frame_rotation(geometry: Geometry, tip, pivots) -> np.ndarray:
    """The frame's rotation (..., 3, 3) (world = R body) that best turns its leg directions onto
    the chords ``pivots - tip`` (least squares, Kabsch)."""
    chords = np.asarray(pivots, float) - np.asarray(tip, float)[..., None, :]
    u = chords / np.linalg.norm(chords, axis=-1, keepdims=True)
    h = np.einsum("...ia,ib->...ab", u, geometry.leg_directions)  # sum_i u_i v_i^T
    w, _, vt = np.linalg.svd(h)
    sign = np.sign(np.linalg.det(w @ vt))
    w[..., :, -1] *= sign[..., None]
    return w @ vt


@dataclasses.dataclass(frozen=True)
class _Pose:
    tip: np.ndarray
    pivots: np.ndarray
    rotation: np.ndarray


def _pose(geometry, tip, pivots):
    return _Pose(np.asarray(tip, float), np.asarray(pivots, float), frame_rotation(geometry, tip, pivots))


#: m: the compensation's fixed point stops when a pass moves no estimate by more (1e-7 of the sag)
COMPENSATION_TOL = 1e-11
#: passes of the fixed point at most (its contraction per pass is ~ the mode's gain times the angle
#: change, ~1e-2 for the paper mode at gain 100: six passes reach 1e-11 m of a 0.1 mm sag)
MAX_COMPENSATION_PASSES = 12


def compensated_measure(geometry: Geometry, encoders, lengths, *, mode: str = "encoder", frame: FrameModel | None = None,
                        tip_force=None, gravity: bool = True, iterations: int | None = None, **kwargs):
    """:func:`kinematics.measure` with the elastic frame's deflection compensated (module docstring).

    The deflected angles are evaluated at the estimate, which they move: a fixed point. Each pass
    moves the estimate by the last pass' change times ~ the mode's gain times the angle change
    (~2.6e-4 rad): in the mechanism and fused modes the second pass is already within ~1e-8 of the
    sag, but the paper mode's gain (up to :data:`kinematics.PAPER_GAIN_LIMIT` = 100 where it is
    used) slows it to ~1e-2 per pass: two passes left 2.0 % of the tip's deflection at a
    configuration of gain 91 (the first pass starts from the uncompensated estimate, millimetres
    off), converged 0.22 % (the closed form's angle remainder, ~7e-5, times the gain).

    Parameters
    ----------
    geometry, encoders (..., 3) m, lengths (..., 3) m, mode, ``**kwargs``: as :func:`kinematics.measure`
        (``leg_angles`` the undeformed frame's, default the geometry's)
    frame : FrameModel, optional
        The frame the measuring model knows (default :meth:`FrameModel.from_geometry`: the
        machine file's tubes, bearings as it says, standard gravity; pass the machine's local
        gravity when known).
    tip_force : (..., 3) N, optional
        A known force on the tip (world), e.g. the probing force's reaction.
    gravity : bool
        Compensate the frame's own weight.
    iterations : int, optional
        Passes of the angles' evaluation at the estimate; None (default): until no finite estimate
        moves by more than :data:`COMPENSATION_TOL` in a pass, at most :data:`MAX_COMPENSATION_PASSES`.

    Returns
    -------
    kinematics.Measurement
    """
    if iterations is not None and not (isinstance(iterations, (int, np.integer)) and iterations >= 1):
        raise InputError(f"iterations must be None or an integer >= 1, got {iterations!r}")
    beta = np.asarray(kwargs.pop("leg_angles", geometry.leg_angles), dtype=float)
    est = measure(geometry, encoders, lengths, mode=mode, leg_angles=beta, **kwargs)
    if mode not in COMPENSATED_MODES:
        return est
    frame = FrameModel.from_geometry(geometry) if frame is None else frame
    strict = kwargs.get("strict", True)
    passes = MAX_COMPENSATION_PASSES if iterations is None else int(iterations)
    prev = None
    for _ in range(passes):
        tip = np.where(np.isfinite(est.tip), est.tip, 0.0) if not strict else est.tip
        piv = np.where(np.isfinite(est.pivots), est.pivots, 0.0) if not strict else est.pivots
        pose = _pose(geometry, tip, piv)
        dgamma = angle_changes(deflection_basis(frame, pose, tip_force=tip_force, gravity=gravity))
        est = measure(geometry, encoders, lengths, mode=mode, leg_angles=beta + dgamma, **kwargs)
        if iterations is None:
            if prev is not None:
                change = np.abs(est.tip - prev)
                change = change[np.isfinite(change)]
                if change.size == 0 or float(change.max()) <= COMPENSATION_TOL:
                    break
            prev = est.tip
    return est


def _section(tube: LegTubes, wall):
    """EI and mu of ``tube`` with ``wall`` (real or complex)."""
    d = tube.outer_diameter
    inner = d - 2.0 * wall
    return (tube.youngs_modulus * math.pi * (d ** 4 - inner ** 4) / 64.0,
            tube.density * math.pi * (d * d - inner * inner) / 4.0)


def elastic_angle_error(basis: DeflectionBasis, eyoung, ewall):
    """The compensated angles' error (..., 3) rad: the model's deflected angles (its E and wall)
    minus the true frame's (``E (1 - eyoung)``, ``wall - ewall``); real or complex."""
    tube = basis.tube
    ei_true, mu_true = _section(tube, tube.wall - np.asarray(ewall))
    ei_true = ei_true * (1.0 - np.asarray(eyoung))
    d_true = basis.deflection(ei_true, mu_true)
    d_model = basis.deflection()
    return _angles(basis.chords + d_model) - _angles(basis.chords + d_true)


def elastic_angle_jacobian(basis: DeflectionBasis) -> np.ndarray:
    """First order of :func:`elastic_angle_error`: (..., 3 pairs, 2) rad per (eyoung, ewall [m]).

    ``d dgamma / d eyoung = -EI d dgamma / d EI`` and ``d dgamma / d ewall = -d dgamma / d wall``
    of the true frame, by the chain rule through the deflection (bilinear in 1/EI and mu) and
    the pairs' first-order angle change ``-(u_i . d_j / l_j + u_j . d_i / l_i) / sin gamma_ij``."""
    tube = basis.tube
    ei, mu = tube.bending_stiffness, tube.mass_per_length
    d, inner = tube.outer_diameter, tube.inner_diameter
    dei_dw = tube.youngs_modulus * math.pi * 4.0 * inner ** 3 * 2.0 / 64.0  # d EI / d wall
    dmu_dw = tube.density * math.pi * 2.0 * inner * 2.0 / 4.0
    bend = (basis.a0 + mu * basis.a1) / ei
    # true deflection d(E(1 - e), w - ew): dd/de = +bend (EI falls), dd/dew = dei_dw bend / EI - dmu_dw (a1 / EI + c_b f1)
    dd_de = bend
    dd_dw = dei_dw * bend / ei - dmu_dw * (basis.a1 / ei + basis.bearing_compliance * basis.f1)
    chords = basis.chords + basis.deflection()
    length = np.linalg.norm(chords, axis=-1)
    u = chords / length[..., None]
    cos = np.sum(u[..., _I, :] * u[..., _J, :], -1)
    sin = np.sqrt(np.maximum(1.0 - cos * cos, 0.0))

    def dgamma(dd):  # the pairs' angle change per chord change dd, first order
        ui, uj = u[..., _I, :], u[..., _J, :]
        di, dj = dd[..., _I, :], dd[..., _J, :]
        li, lj = length[..., _I], length[..., _J]
        dcos = (np.sum(ui * dj, -1) - cos * np.sum(uj * dj, -1)) / lj + (np.sum(uj * di, -1) - cos * np.sum(ui * di, -1)) / li
        return -dcos / sin

    # the model's angles minus the truth's: minus the truth's change
    return -np.stack([dgamma(dd_de), dgamma(dd_dw)], axis=-1)


def standard_frame(geometry: Geometry) -> FrameModel:
    """The error model's frame: the machine file's, bearings as it says, standard gravity."""
    return FrameModel.from_geometry(geometry, gravity=(0.0, 0.0, -STANDARD_GRAVITY))
