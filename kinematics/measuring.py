"""The micro-CMM's measuring models: the tip from the sensors (paper §4, Eqs 1-9).

Two modes behind :func:`measure`:

``encoder``
    Pivots from all three motor encoders along the (calibrated) motor paths, lengths from
    the lasers (l_i = d_i + r_i, §5.6), tip by trilateration (Eqs 1-3 / 7-9).
``paper``
    The paper's model exactly: one reference motor's encoder (b, as in Fig 4); the other
    two pivot heights from the leg lengths and the leg angles (Eqs 4-6), then Eqs 7-9.
    Eq (5) gives the height difference only as a square, ``dz^2 = d^2 - b^2``: its sign is
    taken from the other motors' encoders (a coarse reading is enough). The mode is exact
    on consistent data, but its gain from length errors to the tip grows without bound as
    a pivot height approaches the reference's (``dz -> 0``): :attr:`Measurement.gain`
    reports it per point.
``mechanism``
    The tip from the three encoders and the frame alone (:func:`kinematics.forward`): the
    pivots on the motor paths, the leg lengths from the leg angles, the lasers unused.
``fused``
    All six readings under the frame's constraints by weighted least squares
    (:func:`kinematics.fuse`, which also gives the covariance and the residual); needs the
    readings' covariance (``covariance=``; :mod:`errors.fused` builds it from Table 1).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .exceptions import InputError, NoIntersection
from .geometry import LEGS, Geometry, pair_index
from .trilateration import trilaterate, trilateration_jacobians

__all__ = ["MODES", "PAPER_GAIN_LIMIT", "Measurement", "measure", "pivot_heights", "lengths_from_lasers",
           "laser_readings", "leg_index"]

MODES = ("encoder", "paper", "mechanism", "fused")
#: an estimate whose gain (:attr:`Measurement.gain`) exceeds this is flagged: near level pivots the
#: paper mode turns a 1 nm length error into more than 100 nm at the tip, and its first-order
#: error model no longer holds (the encoder mode's gain is about 1.3)
PAPER_GAIN_LIMIT = 100.0


def leg_index(leg) -> int:
    """0, 1, 2 for ``"a"``, ``"b"``, ``"c"`` (or the index itself)."""
    if isinstance(leg, str) and leg in LEGS:
        return LEGS.index(leg)
    if isinstance(leg, (int, np.integer)) and 0 <= leg < 3:
        return int(leg)
    raise InputError(f"leg must be one of {LEGS}, got {leg!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Measurement:
    """A measured tip and what it was computed from (batched).

    Attributes
    ----------
    tip : (..., 3) m
    pivots : (..., 3, 3) m       pivots the model used
    lengths : (..., 3) m         leg lengths the model used
    motors : (..., 3) m          motor coordinates the model used (paper mode: computed a, c)
    gain : (...,)                largest tip error per unit leg-length error (spectral norm
                                 of d tip / d l), the paper mode's warning light
    ok : (...,) bool             False where the model has no answer (non-strict calls)
    mode : str
    """

    tip: np.ndarray
    pivots: np.ndarray
    lengths: np.ndarray
    motors: np.ndarray
    gain: np.ndarray
    ok: np.ndarray
    mode: str


def lengths_from_lasers(geometry: Geometry, readings) -> np.ndarray:
    """Leg lengths l_i = d_i + r_i from laser readings r_i (§5.6), (..., 3) m."""
    return geometry.dead_distance + np.asarray(readings, dtype=float)


def laser_readings(geometry: Geometry, lengths) -> np.ndarray:
    """Laser readings r_i = l_i - d_i for leg lengths l_i, (..., 3) m."""
    return np.asarray(lengths, dtype=float) - geometry.dead_distance


def _pair_angle(leg_angles, i, j):
    """The angle between legs i and j from the (a,b), (b,c), (c,a) triple."""
    return leg_angles[..., pair_index(i, j)]


def pivot_heights(geometry: Geometry, lengths, reference_motor, hint, *, reference="b",
                  leg_angles=None, path_offsets=None, strict: bool = True):
    """Motor coordinates of the two other pivots from the lengths and the leg angles, Eqs (4)-(6).

    For the reference pivot i and another pivot j: the law of cosines gives their distance
    ``d_ij^2 = l_i^2 + l_j^2 - 2 l_i l_j cos(beta_ij)`` (Eq 6); pivot j lies on its motor path
    ``p_j(z) = h_j + z s_j`` at that distance from p_i, a quadratic in z whose two roots are
    ``z_i +- dz`` for vertical paths (Eqs 4-5, ``dz^2 = d^2 - b^2``, b the horizontal distance).
    The root nearer ``hint[j]`` is taken.

    Parameters
    ----------
    lengths : (..., 3) m
    reference_motor : (...,) m
        Encoder reading of the reference motor.
    hint : (..., 3) m
        Coarse motor coordinates choosing the sign of each dz (entry ``reference`` unused).
    reference : "a" | "b" | "c"
    leg_angles : (..., 3) rad, optional
        beta of Eq (6); the geometry's frame angles by default.
    path_offsets : (..., 3, 3) m, optional
        Shifts of the motor paths' home points ``h_j`` (e.g. pivot errors, per sample).
    strict : bool
        True: raise :class:`NoIntersection` where ``dz^2 < 0``. False: return ``(motors, ok)``.

    Inputs may be complex (complex-step derivatives): the root is then not clamped and the
    choices (which root, which points fail) follow the real parts.

    Returns
    -------
    motors : (..., 3) m
        With ``motors[..., reference] = reference_motor``.
    """
    l, zr, hint = np.asarray(lengths), np.asarray(reference_motor), np.asarray(hint)
    beta = geometry.leg_angles if leg_angles is None else np.asarray(leg_angles)
    home = geometry.pivot_home if path_offsets is None else geometry.pivot_home + np.asarray(path_offsets)
    cplx = any(np.iscomplexobj(a) for a in (l, zr, beta, home))
    i = leg_index(reference)
    batch = np.broadcast_shapes(l.shape[:-1], zr.shape, hint.shape[:-1], beta.shape[:-1], home.shape[:-2])
    motors = np.empty(batch + (3,), dtype=complex if cplx else float)
    motors[..., i] = zr
    ok = np.ones(batch, dtype=bool)
    p_i = home[..., i, :] + zr[..., None] * geometry.motor_direction[i]
    for j in (x for x in range(3) if x != i):
        d2 = l[..., i] ** 2 + l[..., j] ** 2 - 2 * l[..., i] * l[..., j] * np.cos(_pair_angle(beta, i, j))
        s = geometry.motor_direction[j]
        w = home[..., j, :] - p_i  # p_j(z) - p_i = w + z s
        a = s @ s
        bq = np.sum(w * s, -1)
        ww = np.sum(w * w, -1)
        disc = bq * bq - a * (ww - d2)  # (dz^2 of Eq 5) * a^2
        # level pivots: dz^2 = 0 exactly, which rounding can leave a few ulps below zero
        ok &= np.real(disc) >= -64 * np.finfo(float).eps * np.real(bq * bq + a * (ww + d2))
        root = np.sqrt(disc) if cplx else np.sqrt(np.maximum(disc, 0.0))
        z_plus, z_minus = (-bq + root) / a, (-bq - root) / a
        near_plus = np.abs(np.real(z_plus) - np.real(hint[..., j])) <= np.abs(np.real(z_minus) - np.real(hint[..., j]))
        motors[..., j] = np.where(near_plus, z_plus, z_minus)
    if strict:
        if not np.all(ok):
            raise NoIntersection("Eq (5) has dz^2 < 0: the leg lengths and angles do not fit the motor paths")
        return motors
    motors[~ok] = np.nan
    return motors, ok


def _paper_height_jacobian(geometry, pivots, lengths, motors, i, beta):
    """d motors / d lengths (..., 3, 3) of :func:`pivot_heights` (reference row zero)."""
    out = np.zeros(lengths.shape[:-1] + (3, 3))
    for j in (x for x in range(3) if x != i):
        c = np.cos(_pair_angle(beta, i, j))
        s = geometry.motor_direction[j]
        g_z = 2.0 * np.sum((pivots[..., j, :] - pivots[..., i, :]) * s, -1)  # d|p_j - p_i|^2 / dz_j
        out[..., j, i] = (2 * lengths[..., i] - 2 * c * lengths[..., j]) / g_z
        out[..., j, j] = (2 * lengths[..., j] - 2 * c * lengths[..., i]) / g_z
    return out


def _measure_frame(geometry, encoders, lengths, mode, leg_angles, covariance, strict):
    """The mechanism and fused modes of :func:`measure`."""
    from .exceptions import InvalidReadings, SingularConfiguration
    from .frame import frame_tip
    from .fusion import fuse  # fusion imports this module

    enc = np.asarray(encoders, dtype=float)
    l = np.asarray(lengths, dtype=float)
    if enc.shape[-1:] != (3,) or l.shape[-1:] != (3,):
        raise InputError(f"encoders and lengths must have shape (..., 3), got {enc.shape} and {l.shape}")
    enc, l = np.broadcast_arrays(enc, l)
    if mode == "fused":
        if covariance is None:
            raise InvalidReadings("the fused mode needs the readings' covariance (covariance=...)")
        est = fuse(geometry, enc, l, covariance, leg_angles=leg_angles, strict=strict, statistics=("sensitivity",))
        with np.errstate(invalid="ignore"):
            gain = _gain(np.nan_to_num(est.sensitivity[..., 3:]))
        return Measurement(tip=est.tip, pivots=est.pivots, lengths=est.lengths, motors=est.motors,
                           gain=np.where(est.ok, gain, np.nan), ok=est.ok, mode=mode)
    pivots = geometry.pivots(enc)
    tip, lm, ok = frame_tip(pivots, geometry.leg_angles if leg_angles is None else leg_angles)
    if strict and not np.all(ok):
        raise SingularConfiguration(f"no mechanism solution for encoders {enc[~ok][0].tolist()} m")
    return Measurement(tip=tip, pivots=pivots, lengths=lm, motors=enc,
                       gain=np.where(ok, 0.0, np.nan), ok=ok, mode=mode)


def _gain(d_tip_dl):
    return np.linalg.norm(d_tip_dl, ord=2, axis=(-2, -1))


def measure(geometry: Geometry, encoders, lengths, *, mode: str = "encoder", reference="b",
            leg_angles=None, strict: bool = True, covariance=None) -> Measurement:
    """The tip from the sensors: encoders (..., 3) m and leg lengths (..., 3) m.

    ``mode="encoder"`` uses all three encoders; ``mode="paper"`` uses the ``reference``
    encoder and Eqs (4)-(6) for the other two heights (their encoders only choose the sign
    of dz). Leg lengths come from the lasers by :func:`lengths_from_lasers`.
    ``mode="mechanism"``: the encoders and the frame; ``mode="fused"``: all six readings,
    weighted by ``covariance`` (..., 6, 6) m^2 (or a function of the motors, see
    :func:`kinematics.fuse`). ``strict=False`` marks points without an answer in ``ok``
    (NaN) instead of raising.
    """
    if mode not in MODES:
        raise InputError(f"mode must be one of {MODES}, got {mode!r}")
    if mode in ("mechanism", "fused"):
        return _measure_frame(geometry, encoders, lengths, mode, leg_angles, covariance, strict)
    enc = np.asarray(encoders, dtype=float)
    l = np.asarray(lengths, dtype=float)
    if enc.shape[-1:] != (3,) or l.shape[-1:] != (3,):
        raise InputError(f"encoders and lengths must have shape (..., 3), got {enc.shape} and {l.shape}")
    enc, l = np.broadcast_arrays(enc, l)
    ok = np.ones(l.shape[:-1], dtype=bool)
    i = leg_index(reference)
    beta = geometry.leg_angles if leg_angles is None else np.asarray(leg_angles, dtype=float)
    if mode == "encoder":
        motors = enc
    else:
        heights = pivot_heights(geometry, l, enc[..., i], enc, reference=i, leg_angles=beta,
                                strict=strict)
        if strict:
            motors = heights
        else:
            motors, ok_h = heights
            ok = ok & ok_h
    pivots = geometry.pivots(np.where(ok[..., None], motors, 0.0))
    if strict:
        tip = trilaterate(pivots, l)
    else:
        tip, ok_t = trilaterate(pivots, np.where(ok[..., None], l, 1.0), strict=False)
        ok = ok & ok_t
    with np.errstate(divide="ignore", invalid="ignore"):  # level pivots: paper-mode gain is inf
        d_dl, d_dp = trilateration_jacobians(tip, pivots, l)
        if mode == "paper":
            dz_dl = _paper_height_jacobian(geometry, pivots, l, motors, i, beta)
            d_dz = np.einsum("...kij,ij->...ki", d_dp, geometry.motor_direction)
            d_dl = d_dl + d_dz @ dz_dl
        d_dl = np.where(ok[..., None, None] & np.all(np.isfinite(d_dl), axis=(-2, -1))[..., None, None],
                        d_dl, np.inf)
        gain = np.where(np.all(np.isfinite(d_dl), axis=(-2, -1)),
                        _gain(np.where(np.isfinite(d_dl), d_dl, 0.0)), np.inf)
    if not strict:
        tip = np.where(ok[..., None], tip, np.nan)
        gain = np.where(ok, gain, np.nan)
    return Measurement(tip=tip, pivots=pivots, lengths=l, motors=motors, gain=gain, ok=ok, mode=mode)
