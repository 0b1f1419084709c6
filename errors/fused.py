"""The ``mechanism`` and ``fused`` modes in the error model, the readings' covariance and the
Cramer-Rao bound of the tip (issue 13).

The parameters keep the encoder mode's physical meaning and sign (``delta = model input
- truth``, :mod:`errors.model`, :func:`sim.validation.realised_inputs`): x_i, y_i, z_i are
the pivot the model places at the encoder reading on its motor path minus the true pivot
centre (z_i, along the path, is the encoder's error; x_i, y_i shift the path where the
model does not know it); l_i the model's length ``d_i + r_i`` minus the true ``|p_i - tip|``;
ecos and eab one such error common to the three lengths; etheta the model's frame angle
minus the true one, common to the three pairs (a,b), (b,c), (c,a) (all three enter both
new modes; the paper mode uses the two with its reference leg); the bore offsets change the
angles of the lines pivot-tip (:func:`errors.model.line_geometry`, first order
:func:`errors.model.line_angle_jacobian`) and the lengths only to second order; the legs'
rotations about the apex (er1_i, er2_i) change each pair's angle on its own
(:func:`errors.model.rotation_angle_jacobian`); the elastic terms (dE_rel, dwall) change the three
compensated angles by :func:`errors.elastic.elastic_angle_map` (their first order).

``mechanism``
    The tip from the three encoders and the frame (:func:`kinematics.forward`): the apex of
    the frame with angles ``beta + etheta + dgamma(bore)`` through the pivots ``p_i + dp_i``
    (:func:`kinematics.frame_tip`). The lasers are not used: zero columns l_i, ecos, eab.
``fused``
    :func:`kinematics.fuse` on the encoders ``z + dp_z``, the lengths ``l + dl``, the paths
    shifted by ``w_i = dp_i - dp_iz s_i`` (horizontal) and the angles ``beta + etheta``, so
    the model's pivot at the encoder reading is again ``p_i + dp_i``; weighted by ``W = C^-1``,
    C the readings' covariance of a :class:`ReadingModel` at the nominal state. (On readings,
    :func:`fused_estimate` evaluates C at its own state with the nominal geometry, as the
    machine must; the two differ by the change of C over the micrometres between the states,
    a relative 1e-5 of C, which moves the estimate by a second-order amount: tested.)

The readings' covariance. G (6 x N) maps the parameters onto the six readings: ``G q`` is
what the readings differ by from those the model predicts at the same true tip, first order.
With M = d tip / d z, J_mech the mechanism mode's Jacobian, L_mech = d L / d q of the
frame's lengths through the perturbed pivots and angles, L_z = d L / d z and E_L the direct
length errors (the encoder mode's dL/dq)::

    G = [ M^-1 J_mech ;  E_L - L_mech + L_z M^-1 J_mech ]

(the encoder rows: the motor coordinates the nominal mechanism would need to put its tip
where the perturbed one is). ``C = G A_p G^T + R`` with R the per-reading noise.

Bound. The readings are ``y ~ N(h(x), C)``; the nuisance parameters marginalised, the Fisher
information of the tip is ``H_x^T C^-1 H_x`` with ``H_x = H M^-1``, H = dh/dz = [I; L_z]
(the term from C's dependence on x, ``tr(C^-1 dC C^-1 dC) / 2``, is of relative size
``(sigma / 0.3 m)^2 < 1e-8`` here and left out), so ``CRB = M N^-1 M^T``, N = H^T W H, plus the
probe term when it is on. To first order the fused estimate's error is ``J q`` with
``J = K G``, ``K = M N^-1 H^T W`` (d tip / d y), and ``J A_p J^T + K R K^T = CRB``: it attains
the bound. Every other mode is a function of the same six readings, ``J_mode = K_mode G``,
hence its covariance is at least the bound (tested).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinematics import FusedEstimate, frame_tip, fuse, inv3, readonly, trilateration_jacobians

from .jacobian import _input_maps_skipping, _length_map, skipped_groups
from .elastic import angle_errors, elastic_angle_map
from .model import NominalState, line_angle_jacobian, line_geometry, rotation_angle_jacobian
from .exceptions import InputError
from .parameters import INDEX, N_PARAMETERS, InputModel

__all__ = ["ReadingModel", "reading_model", "reading_jacobian", "reading_covariance", "mechanism_jacobian",
           "fused_jacobian", "fused_sensitivity", "CramerRao", "cramer_rao", "fused_estimate", "model_tip",
           "frame_maps"]

_I = np.array([0, 1, 2])
_J = np.array([1, 2, 0])


@dataclasses.dataclass(frozen=True, eq=False)
class ReadingModel:
    """What the fused mode assumes about its readings' errors.

    Attributes
    ----------
    inputs : InputModel        the parameters (their covariance A_p)
    noise : (6,) m             standard deviations of independent per-reading noise, readings in
                               :data:`kinematics.READINGS` order (encoders, then lengths); 0: none
    """

    inputs: InputModel
    noise: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))

    def __post_init__(self):
        if not isinstance(self.inputs, InputModel):
            raise InputError(f"inputs must be an InputModel, got {type(self.inputs).__name__}")
        nz = readonly(np.broadcast_to(np.asarray(self.noise, dtype=float), (6,)))
        if not np.all(np.isfinite(nz)) or np.any(nz < 0):
            raise InputError(f"noise must be 6 finite standard deviations >= 0, got {nz.tolist()}")
        object.__setattr__(self, "noise", nz)

    def covariance(self, state: NominalState) -> np.ndarray:
        """The readings' covariance C (..., 6, 6) m^2 at the state."""
        return reading_covariance(state, self)

    def weights(self, geometry):
        """The fused estimate's covariance function ``motors (n, 3) -> C (n, 6, 6)`` with
        ``geometry`` (for :func:`kinematics.fuse` and ``kinematics.measure(..., covariance=)``)."""
        return _weights_fn(geometry, self)


def reading_model(model) -> ReadingModel:
    """A :class:`ReadingModel` from one, or from an :class:`InputModel` (no extra noise)."""
    if isinstance(model, ReadingModel):
        return model
    if isinstance(model, InputModel):
        return ReadingModel(model)
    raise InputError("the fused mode needs its weights: pass inputs= an InputModel or a ReadingModel, "
                     f"got {type(model).__name__}")


def frame_maps(state: NominalState) -> dict:
    """First-order maps of the frame at the state (pivot coordinates ``leg * 3 + coord``).

    Returns a dict of arrays with the state's batch shape first: ``X_P`` (3, 9) and ``X_beta``
    (3, 3) d tip / d pivots and / d leg angles with the lengths following the frame, ``L_P``
    (3, 9) and ``L_beta`` (3, 3) the same for the lengths, ``M`` (3, 3) d tip / d motors,
    ``L_z`` (3, 3) d lengths / d motors, ``T_P`` (3, 9) and ``T_L`` (3, 3) of trilateration.
    """
    g = state.geometry
    p, l = state.pivots, state.lengths
    batch = state.shape
    c, sn = np.cos(g.leg_angles), np.sin(g.leg_angles)
    d_dl, d_dp = trilateration_jacobians(state.tip, p, l)
    t_p = d_dp.reshape(batch + (3, 9))
    li, lj = l[..., _I], l[..., _J]
    a = np.zeros(batch + (3, 3))
    a[..., _I, _I] = 2.0 * (li - c * lj)
    a[..., _I, _J] = 2.0 * (lj - c * li)
    a_inv = inv3(a)
    dpp = p[..., _I, :] - p[..., _J, :]
    dp = np.zeros(batch + (3, 9))
    for k in range(3):
        dp[..., k, 3 * _I[k]:3 * _I[k] + 3] = 2.0 * dpp[..., k, :]
        dp[..., k, 3 * _J[k]:3 * _J[k] + 3] = -2.0 * dpp[..., k, :]
    l_p = a_inv @ dp
    l_b = -a_inv * (2.0 * sn * li * lj)[..., None, :]
    x_p = t_p + d_dl @ l_p
    s9 = np.zeros((9, 3))
    for i in range(3):
        s9[3 * i:3 * i + 3, i] = g.motor_direction[i]
    return {"X_P": x_p, "X_beta": d_dl @ l_b, "L_P": l_p, "L_beta": l_b, "M": x_p @ s9, "L_z": l_p @ s9,
            "T_P": t_p, "T_L": d_dl}


def _mech_and_lengths(state, maps, skip=frozenset()):
    """J_mech and L_mech (..., 3, N) and the direct length errors E_L (..., 3, N).

    The parameters reach the pivots and lengths as in the encoder mode
    (:func:`errors.jacobian.input_maps`, the one source of that map); etheta changes all
    three frame angles, a bore offset the angles of the two pairs with its leg
    (:func:`errors.model.line_angle_jacobian`). The groups in ``skip``
    (:func:`errors.jacobian.skipped_groups`) are left out, their columns zero.
    """
    if all(grp in skip for grp in _GENERAL_GROUPS):  # dP/dq only its unit pivot columns: not formed
        maps_ = {}

        def dpdq():
            if not maps_:
                maps_["p"] = _input_maps_skipping(state, "encoder", "b", skip)[0]
            return maps_["p"]
        dldq = _length_map(state.shape)
    else:
        p_map, dldq = _input_maps_skipping(state, "encoder", "b", skip)

        def dpdq():
            return p_map
    j = _times_pivot_map(maps["X_P"], dpdq, skip)
    lm = _times_pivot_map(maps["L_P"], dpdq, skip)
    j[..., INDEX.etheta] += maps["X_beta"].sum(-1)
    lm[..., INDEX.etheta] += maps["L_beta"].sum(-1)
    dgamma = line_angle_jacobian(state.geometry, state.lengths).reshape(state.shape + (3, 6))
    cols = INDEX.bore.reshape(-1)
    j[..., cols] += maps["X_beta"] @ dgamma
    lm[..., cols] += maps["L_beta"] @ dgamma
    if "rotation" not in skip:
        drot = rotation_angle_jacobian(state.geometry).reshape(3, 6)
        cols = INDEX.rotation.reshape(-1)
        j[..., cols] += maps["X_beta"] @ drot
        lm[..., cols] += maps["L_beta"] @ drot
    if "elastic" not in skip:
        dela = elastic_angle_map(state)  # the compensated angles' error per elastic term (errors.elastic)
        j[..., INDEX.elastic] += maps["X_beta"] @ dela
        lm[..., INDEX.elastic] += maps["L_beta"] @ dela
    return j, lm, dldq


#: the groups whose columns of the encoder mode's dP/dq are general (the others: a unit vector in
#: each pivot coordinate's column, zero elsewhere; :func:`errors.jacobian.input_maps`)
_GENERAL_GROUPS = ("thermal", "components")


def _times_pivot_map(x, dpdq, skip):
    """``x @ dpdq()`` (..., r, N) for x (..., r, 9) and the encoder mode's dP/dq (..., 9, N) (``dpdq``
    a function returning it, called only where it is read), the groups in ``skip`` left out (zero
    columns there), by its structure: the pivot columns are x's own, the thermal and component
    columns the sums over the nine rows in the order of ``numpy.einsum("...ij,...jk->...ik")`` (the
    reference, to the bit: tested), every other column zero. Non-finite x (0 * inf): that einsum."""
    if not np.all(np.isfinite(x)):
        return np.einsum("...ij,...jk->...ik", x, dpdq())
    out = np.zeros(x.shape[:-1] + (N_PARAMETERS,))
    out[..., INDEX.pivot.reshape(-1)] = x
    general = [np.ravel(getattr(INDEX, grp)) for grp in _GENERAL_GROUPS if grp not in skip]
    if general:
        cols = np.concatenate(general)
        d = dpdq()[..., cols]  # (..., 9, k)
        acc = x[..., :, 0, None] * d[..., None, 0, :]
        for m in range(1, 9):
            acc += x[..., :, m, None] * d[..., None, m, :]
        out[..., cols] = acc
    return out


def mechanism_jacobian(state: NominalState) -> np.ndarray:
    """The mechanism mode's Jacobian (..., 3, N) (zero columns l_a..l_c, ecos, eab)."""
    return _mechanism_jacobian(state)


def _mechanism_jacobian(state, skip=frozenset()):
    return _mech_and_lengths(state, frame_maps(state), skip)[0]


def reading_jacobian(state: NominalState, maps=None) -> np.ndarray:
    """G (..., 6, N): the readings' first-order errors per parameter at fixed true tip."""
    return _reading_jacobian(state, maps)


def _reading_jacobian(state, maps=None, skip=frozenset()):
    maps = frame_maps(state) if maps is None else maps
    j, lm, dldq = _mech_and_lengths(state, maps, skip)
    mj = inv3(maps["M"]) @ j
    lz_mj = maps["L_z"] @ mj
    np.subtract(dldq, lm, out=lm)  # (dldq - lm) + L_z mj, in place: the same operations
    lm += lz_mj
    return np.concatenate([mj, lm], axis=-2)


def _variance_skip(rm, columns=()) -> frozenset:
    """The groups G may leave out for the readings' covariance under ``rm`` and the ``columns``
    also wanted: those whose parameters all have zero variance (no row or column of A), where
    ``G A G^T`` takes nothing from their (finite) columns: the same covariance to the bit."""
    a = rm.inputs.covariance
    used = np.flatnonzero(np.any(a != 0, axis=0) | np.any(a != 0, axis=1))
    return skipped_groups(np.concatenate([used, np.ravel(np.asarray(columns, dtype=np.int64))]))


#: rows of a batch whose G :func:`reading_covariance` forms at once (G (rows, 6, N) stays in the
#: cache: ~1.5x faster than one pass over thousands of rows; row by row the same bits, tested)
_COV_ROWS = 512


def reading_covariance(state: NominalState, model, g=None) -> np.ndarray:
    """C = G A_p G^T + diag(noise^2) (..., 6, 6) m^2 (:class:`ReadingModel` or InputModel).
    Without ``g``, G's columns of the groups without variance are not formed (:func:`_variance_skip`),
    and a long batch (1-D, more than :data:`_COV_ROWS` rows) is formed :data:`_COV_ROWS` rows at a
    time (the last chunk takes the remainder: never a few rows; each row's operations are its
    own: the same covariance as one pass, to the bit)."""
    rm = reading_model(model)
    if g is None and len(state.shape) == 1 and state.shape[0] > _COV_ROWS:
        n = state.shape[0]
        out = np.empty((n, 6, 6))
        starts = list(range(0, n - _COV_ROWS + 1, _COV_ROWS))  # the last chunk takes the remainder
        skip, diagonal = _variance_skip(rm), _diagonal(rm)  # the same for every chunk
        for start, stop in zip(starts, starts[1:] + [n]):
            out[start:stop] = _covariance(state[start:stop], rm, skip=skip, diagonal=diagonal)
        return out
    return _covariance(state, rm, g)


def _diagonal(rm) -> bool:
    a = rm.inputs.covariance
    return np.count_nonzero(a - np.diag(np.diag(a))) == 0


def _covariance(state, rm, g=None, skip=None, diagonal=None):
    """:func:`reading_covariance` in one pass (``skip``, ``diagonal``: :func:`_variance_skip` and
    :func:`_diagonal` of ``rm`` when known)."""
    if g is None:
        g = _reading_jacobian(state, skip=_variance_skip(rm) if skip is None else skip)
    a = rm.inputs.covariance
    if _diagonal(rm) if diagonal is None else diagonal:
        gs = g * rm.inputs.sigma
        cov = gs @ np.swapaxes(gs, -1, -2)
    else:
        cov = g @ a @ np.swapaxes(g, -1, -2)
    return cov + np.diag(rm.noise ** 2)


def _fused_linear(state, model, columns=None):
    """K (..., 3, 6), G, N^-1 (..., 3, 3) and M at the state, W from the model. ``columns``: the
    parameters whose columns of G the caller reads (None: all; the covariance's are formed anyway)."""
    maps = frame_maps(state)
    g = _reading_jacobian(state, maps, skip=frozenset() if columns is None else _variance_skip(model, columns))
    cov = reading_covariance(state, model, g)
    try:
        w = np.linalg.inv(cov)
    except np.linalg.LinAlgError:
        raise InputError("the readings' covariance is singular: the model gives some reading no error "
                         "(add per-reading noise)") from None
    lz = maps["L_z"]
    h = np.concatenate([np.broadcast_to(np.eye(3), lz.shape), lz], axis=-2)
    htw = np.swapaxes(h, -1, -2) @ w
    ninv = np.linalg.inv(htw @ h)
    return maps["M"] @ ninv @ htw, g, ninv, maps["M"]


def fused_sensitivity(state: NominalState, model) -> np.ndarray:
    """K = d tip / d readings (..., 3, 6) of the fused estimate at the state."""
    return _fused_linear(state, reading_model(model), columns=())[0]


def fused_jacobian(state: NominalState, model) -> np.ndarray:
    """The fused mode's Jacobian (..., 3, N): ``K G``."""
    return _fused_jacobian(state, model)


def _fused_jacobian(state, model, skip=frozenset()):
    """``K G`` with the groups in ``skip`` left out of the result (their columns zero)."""
    rm = reading_model(model)
    wanted = np.array([c for c in range(N_PARAMETERS)
                       if not any(c in np.ravel(getattr(INDEX, grp)) for grp in skip)], dtype=np.int64)
    k, g, _, _ = _fused_linear(state, rm, columns=None if not skip else wanted)
    return k @ g


@dataclasses.dataclass(frozen=True, eq=False)
class CramerRao:
    """The Cramer-Rao bound of the tip at a batch of points (shape S).

    Attributes
    ----------
    covariance : (*S, 3, 3) m^2     ``M (H^T C^-1 H)^-1 M^T`` (+ the probe term when on)
    sigma : (*S, 3) m               its standard deviations (``crb_sigma``)
    volumetric_3sigma : (*S,) m     3 sqrt(trace)
    fisher : (*S, 3, 3) m^-2        information of the tip, ``H_x^T C^-1 H_x``
    """

    covariance: np.ndarray
    sigma: np.ndarray
    volumetric_3sigma: np.ndarray
    fisher: np.ndarray


def cramer_rao(state: NominalState, model) -> CramerRao:
    """The Cramer-Rao bound of the tip from the six readings under ``model`` (module docstring)."""
    rm = reading_model(model)
    _, _, ninv, m = _fused_linear(state, rm, columns=())
    cov = m @ ninv @ np.swapaxes(m, -1, -2)
    fisher = np.linalg.inv(cov)
    cov = cov + rm.inputs.tip_covariance()
    sig = np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1))
    return CramerRao(covariance=cov, sigma=sig, volumetric_3sigma=3.0 * np.sqrt(np.sum(sig ** 2, -1)),
                     fisher=fisher)


def _weights_fn(geometry, rm):
    def cov(motors):
        return reading_covariance(NominalState.from_motors(geometry, motors), rm)
    return cov


def fused_estimate(geometry, encoders, lengths, model, *, use=None, initial=None, strict: bool = True,
                   leg_angles=None, path_offsets=None) -> FusedEstimate:
    """The fused estimate from readings, weighted by ``model`` (:func:`kinematics.fuse`).

    encoders, lengths (..., 3) m (NaN: missing); ``model`` a :class:`ReadingModel` or an
    InputModel; the readings' covariance is evaluated at the estimator's state (start, then
    converged) with ``geometry``.
    """
    rm = reading_model(model)
    return fuse(geometry, encoders, lengths, _weights_fn(geometry, rm), use=use, initial=initial,
                leg_angles=leg_angles, path_offsets=path_offsets, strict=strict)


def model_tip(state: NominalState, dx, *, mode: str, inputs=None):
    """:func:`errors.model.measured_tip` of the ``mechanism`` and ``fused`` modes: (tip, ok)."""
    d = np.asarray(dx)
    if d.shape[-1:] != (N_PARAMETERS,):
        raise InputError(f"dx must have shape (..., {N_PARAMETERS}), got {d.shape}")
    g = state.geometry
    dp = d[..., INDEX.pivot]  # (..., leg, coord)
    bore = d[..., INDEX.bore]
    axial = state.lengths + d[..., INDEX.length] + d[..., INDEX.common_length].sum(axis=-1)[..., None]
    lengths, dgamma = line_geometry(g, axial, bore, rotation=d[..., INDEX.rotation])  # the lines pivot-tip
    beta = g.leg_angles + d[..., INDEX.etheta][..., None] + dgamma + angle_errors(state, d)
    if mode == "mechanism":
        tip, _, ok = frame_tip(state.pivots + dp, beta)
        return tip, ok
    if mode != "fused":
        raise InputError(f"model_tip handles the mechanism and fused modes, got {mode!r}")
    rm = reading_model(inputs)
    s = g.motor_direction
    dz = dp[..., 2] / s[:, 2]
    offsets = dp - dz[..., None] * s
    cov = reading_covariance(state, rm)  # the weights' linearisation point: the nominal state
    est = fuse(g, state.motors + dz, lengths, cov, leg_angles=beta, path_offsets=offsets, strict=False,
               statistics=False)
    return est.tip, est.ok
