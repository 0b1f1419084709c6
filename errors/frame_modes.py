"""The frame's natural vibrations in closed form: a rigid hub on the tripod's springs (issue 11).

The independent model the dynamic twin's modes are checked against. The coordinates are the
hub's small rigid motion ``x = (t, w)`` (the apex's translation and the hub's rotation, world),
the stiffness is the closed-form tripod's (:mod:`errors.compliance`): runner ``ik`` pushes on
its leg with ``f = -D^-1 A^T x`` (``D = diag(L^3 / (3 EI) + c_b)``), so::

    K = A D^-1 A^T          (6 x 6, N/m, N, N m about the apex)

the inverse of the tripod's 6 x 6 compliance. The runner blocks ride on their pivots (the
motors are held), not with the frame. The mass is the hub's (hub and stylus at their centre of
mass, with their own rotary inertia if given) and the legs', each leg in one of two ways:

``"ritz"`` (default)
    The tube's mass moves with the tripod's own static deflection shape: the hub's rigid
    motion plus the cantilever's elastic line under the runner force ``f`` (root clamped to the
    hub, ``phi(x) = f x^2 (3L - x) / (6 EI)``, its linear continuation past the runner), so that
    the runner point stays on the runner's line. Rayleigh-Ritz with the static shapes: exact
    stiffness, consistent mass; it matches a 3-D beam FE model's lowest three frequencies to
    ~0.1 % (``tests/test_dynamics_model.py``).
``"rigid"``
    The legs move rigidly with the hub: the frame as one rigid body. With the machine file's
    steel legs (3.3 of the frame's 3.65 kg) this misses the third frequency by ~15 %: most of a
    leg's mass does not move with the hub (the part at the runner is held by it).
``"hinge"``
    Each leg a rigid bar turning about its root (the twin's realisation, :mod:`sim.elastic`):
    its elastic line is straight, ``phi(x) = f x L^2 / (3 EI)``, the runner point's deflection
    the cantilever's. The closed form of the twin's own discretisation (not a model of the tube).
``"none"``
    Massless legs (the hub alone).

:func:`coupled_modes`: the same frame on the servo-held motors (issue 11), the coordinates the
hub's motion and the three motor coordinates: the pivots move with the motors, the legs'
deflection is the hub's motion against the pivots', the motors are position loops (kp, kv) on
their own mass (armature + carriage) and on the runners riding the pivots.

The gravity's geometric stiffness (a pendulum term, ``~ m g / l``) is left out. numpy only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .compliance import FrameModel, _setup
from .exceptions import InputError

__all__ = ["TripodModes", "tripod_stiffness", "tripod_mass", "tripod_modes", "LEG_MASS_MODELS", "CoupledModes",
           "coupled_modes"]

LEG_MASS_MODELS = ("ritz", "rigid", "hinge", "none")
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(6)  # exact for the degree-8 integrands here


@dataclasses.dataclass(frozen=True, eq=False)
class TripodModes:
    """The modes of the rigid hub on the tripod at a batch of poses (SI).

    Attributes
    ----------
    frequencies : (..., 6) Hz       undamped natural frequencies, ascending
    shapes : (..., 6, 6)            mode shapes (columns), mass-normalised (x^T M x = 1): rows
                                    tip translation (m) then hub rotation (rad), per sqrt(kg)
    stiffness : (..., 6, 6)         K about the apex (world)
    mass : (..., 6, 6)              M about the apex (world)
    """

    frequencies: np.ndarray
    shapes: np.ndarray
    stiffness: np.ndarray
    mass: np.ndarray


def _skew(v):
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1), np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def _rigid(r):
    """(..., 3, 6): the displacement of a point at ``r`` from the apex for hub motion (t, w)."""
    eye = np.broadcast_to(np.eye(3), r.shape[:-1] + (3, 3))
    return np.concatenate([eye, -_skew(r)], axis=-1)


def tripod_stiffness(model: FrameModel, pose, *, stiffness_factor: float = 1.0) -> np.ndarray:
    """K = A D^-1 A^T (..., 6, 6) about the apex; ``stiffness_factor`` scales EI (a deliberately
    wrong model for the tests)."""
    _, _, l, _, _, a = _setup(model, pose)
    d = np.repeat((l - model.hub_radius) ** 3 / (3.0 * model.tube.bending_stiffness * stiffness_factor)
                  + model.bearing_compliance, 2, axis=-1)
    return np.einsum("...ik,...k,...jk->...ij", a, 1.0 / d, a)


def _quadrature(lo, hi):
    """Gauss nodes (..., q) and weights (..., q) on [lo, hi] (broadcast arrays)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    half = 0.5 * (hi - lo)[..., None]
    return 0.5 * (hi + lo)[..., None] + half * _NODES, half * _WEIGHTS


def tripod_mass(model: FrameModel, pose, *, legs: str = "ritz", hub_inertia=None, pivot_motion=None) -> np.ndarray:
    """M (..., 6, 6) about the apex (module docstring); ``hub_inertia`` (3, 3) kg m^2 about the
    hub's centre of mass in the frame's body coordinates (default none: a point mass).
    ``pivot_motion`` (..., 6, c): the runners' transverse displacements ``e_ik . dp_i`` per unit
    of ``c`` further coordinates (the motors'): M is then (..., 6 + c, 6 + c) over (hub, them),
    each leg's elastic line driven by ``f = D^-1 (pivot_motion y - A^T x)``."""
    if legs not in LEG_MASS_MODELS:
        raise InputError(f"legs must be one of {LEG_MASS_MODELS}, got {legs!r}")
    tip, r, l, u, e, a = _setup(model, pose)
    rot = np.asarray(pose.rotation, float)
    com = np.einsum("...ij,j->...i", rot, np.asarray(model.hub_com))
    nh = _rigid(com)
    m = model.hub_mass * np.einsum("...ki,...kj->...ij", nh, nh)
    if hub_inertia is not None:
        i_body = np.asarray(hub_inertia, float)
        if i_body.shape != (3, 3) or not np.all(np.isfinite(i_body)):
            raise InputError(f"hub_inertia must be a finite (3, 3) matrix, got shape {i_body.shape}")
        m[..., 3:, 3:] += np.einsum("...ij,jk,...lk->...il", rot, i_body, rot)
    extra = 0 if pivot_motion is None else np.shape(pivot_motion)[-1]
    if extra:
        m = np.concatenate([np.concatenate([m, np.zeros(m.shape[:-1] + (extra,))], -1),
                            np.zeros(m.shape[:-2] + (extra, 6 + extra))], -2)
    if legs == "none":
        return m
    mu, ei, h = model.tube.mass_per_length, model.tube.bending_stiffness, model.hub_radius
    s0, s1 = model.tube_extent
    length = l - h  # (..., 3)
    d = np.repeat(length ** 3 / (3.0 * ei) + model.bearing_compliance, 2, axis=-1)
    runner = -np.swapaxes(a, -1, -2) / d[..., :, None]  # (..., 6, 6): f per unit hub motion, rows (leg, k)
    if extra:
        runner = np.concatenate([runner, np.asarray(pivot_motion, float) / d[..., :, None]], axis=-1)
    for i in range(3):
        ui = u[..., i, :]
        pieces = [(s0, min(h, s1), False)] if s0 < h else []
        if legs == "rigid":
            pieces = [(s0, s1, False)]
        else:  # the free part, split at the runner (the elastic line is piecewise there)
            lo = max(s0, h)
            li = l[..., i]
            pieces += [(lo, np.minimum(np.maximum(li, lo), s1), True), (np.minimum(np.maximum(li, lo), s1), s1, True)]
        for lo, hi, elastic in pieces:
            s, w = _quadrature(np.broadcast_to(lo, l.shape[:-1]), np.broadcast_to(hi, l.shape[:-1]))
            n = _rigid(s[..., None] * ui[..., None, :])  # (..., q, 3, 6)
            if extra:
                n = np.concatenate([n, np.zeros(n.shape[:-1] + (extra,))], axis=-1)
            if elastic:
                x = s - h
                li = length[..., i, None]
                if legs == "hinge":
                    phi = x * li * li / (3.0 * ei)
                else:
                    phi = np.where(x <= li, x * x * (3.0 * li - x), li * li * (3.0 * x - li)) / (6.0 * ei)  # (..., q)
                # (..., 3, 6 + extra)
                shape = np.einsum("...kc,...kj->...cj", e[..., i, :, :], runner[..., 2 * i:2 * i + 2, :])
                n = n + phi[..., None, None] * shape[..., None, :, :]
            m = m + mu * np.einsum("...q,...qki,...qkj->...ij", w, n, n)
    return m


def tripod_modes(model: FrameModel, pose, *, legs: str = "ritz", hub_inertia=None,
                 stiffness_factor: float = 1.0) -> TripodModes:
    """Natural frequencies and mode shapes of the rigid hub on the tripod (module docstring)."""
    k = tripod_stiffness(model, pose, stiffness_factor=stiffness_factor)
    m = tripod_mass(model, pose, legs=legs, hub_inertia=hub_inertia)
    try:
        c = np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        raise InputError("the frame's mass matrix is not positive definite (a hub without mass and legs "
                         "without density?)") from None
    ci = np.linalg.inv(c)
    w2, v = np.linalg.eigh(ci @ k @ np.swapaxes(ci, -1, -2))
    shapes = np.swapaxes(ci, -1, -2) @ v
    return TripodModes(frequencies=np.sqrt(np.maximum(w2, 0.0)) / (2.0 * math.pi), shapes=shapes, stiffness=k,
                       mass=m)


@dataclasses.dataclass(frozen=True, eq=False)
class CoupledModes:
    """The servo-held mechanism with the elastic frame at one pose (SI): the damped system's
    oscillating eigenvalues ``s``, ascending ``|s|``.

    frequencies : (k,) Hz        |s| / 2 pi (the twin's :func:`sim.linear_modes` reports the same)
    damping_ratios : (k,)        -Re(s) / |s|
    mass, stiffness, damping : (9, 9)   over (hub translation, hub rotation, motor coordinates)
    """

    frequencies: np.ndarray
    damping_ratios: np.ndarray
    mass: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray


def coupled_modes(model: FrameModel, pose, motor_direction, *, motor_mass: float, runner_mass: float,
                  kp: float, kv: float, structural_damping: float = 0.0, legs: str = "ritz", hub_inertia=None,
                  runner_inertia: float = 0.0, stiffness_factor: float = 1.0) -> CoupledModes:
    """The modes of the frame (``model`` at ``pose``, one pose) on the motors' position loops.

    Coordinates ``y = (x, z)``: the hub's small motion about the apex (translation, rotation;
    world) and the three motor coordinates; pivot ``i`` moves by ``z_i motor_direction[i]``.
    Each runner's transverse deflection ``delta = A^T x - B z`` (``B_ik,i = e_ik . motor_direction[i]``)
    is carried by the leg and its bearings in series, ``f = -D^-1 delta`` (:func:`tripod_stiffness`'s
    D, EI scaled by ``stiffness_factor``): ``K = G^T D^-1 G + kp I_z``, ``G = [A^T, -B]``. The mass:
    :func:`tripod_mass` with the pivots' motion (the legs' elastic lines as ``legs`` says), the
    motors' own ``motor_mass`` (armature and carriage) and each runner's ``runner_mass`` at its
    pivot (``runner_inertia`` kg m^2 about each axis, turning with the hub). The damping: ``kv`` on
    the motors and the legs' stiffness-proportional structural damping ``beta = structural_damping``
    (s) on the hinges' share of each deflection (``beta D_leg / D^2``). Gravity's geometric
    stiffness is left out."""
    tip, r, l, u, e, a = _setup(model, pose)
    if np.ndim(tip) != 1:
        raise InputError("coupled_modes takes one pose")
    dirs = np.asarray(motor_direction, float)
    if dirs.shape != (3, 3) or not np.all(np.isfinite(dirs)):
        raise InputError(f"motor_direction must be a finite (3, 3) array, got shape {dirs.shape}")
    for name, v in (("motor_mass", motor_mass), ("runner_mass", runner_mass), ("kp", kp), ("kv", kv),
                    ("structural_damping", structural_damping), ("runner_inertia", runner_inertia)):
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"{name} must be >= 0, got {v}")
    b = np.zeros((6, 3))
    for i in range(3):
        b[2 * i:2 * i + 2, i] = e[i] @ dirs[i]
    ei = model.tube.bending_stiffness * stiffness_factor
    d_leg = np.repeat((l - model.hub_radius) ** 3 / (3.0 * ei), 2)
    d = d_leg + model.bearing_compliance
    g = np.concatenate([a.T, -b], axis=1)  # (6, 9): the runners' deflections
    k = g.T @ (g / d[:, None])
    k[6:, 6:] += kp * np.eye(3)
    c = structural_damping * g.T @ (g * (d_leg / d ** 2)[:, None])
    c[6:, 6:] += kv * np.eye(3)
    mass = tripod_mass(model, pose, legs=legs, hub_inertia=hub_inertia, pivot_motion=b)
    mass[6:, 6:] += np.diag(motor_mass + runner_mass * np.sum(dirs * dirs, axis=1))
    mass[3:6, 3:6] += 3.0 * runner_inertia * np.eye(3)
    mi = np.linalg.inv(mass)
    state = np.block([[np.zeros((9, 9)), np.eye(9)], [-mi @ k, -mi @ c]])
    lam = np.linalg.eigvals(state)
    lam = lam[lam.imag > 1e-9 * np.abs(lam).max()]
    lam = lam[np.argsort(np.abs(lam))]
    return CoupledModes(frequencies=np.abs(lam) / (2.0 * math.pi), damping_ratios=-lam.real / np.abs(lam), mass=mass,
                        stiffness=k, damping=c)
