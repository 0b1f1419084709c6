"""The 3 x N Jacobian (Eq 11, then the bore offsets): d tip / d (x_a ... z_c, l_a l_b l_c, ecos, eab,
etheta, eb1_a ... eb2_c).

Analytic, by the chain rule. The measuring model is trilateration T(P, L) of the pivots P
and lengths L (Eqs 1-3), with :func:`kinematics.trilateration_jacobians` giving dT/dP and
dT/dL in closed form (implicit differentiation of ``|x - p_i|^2 = l_i^2``). The parameters
reach P and L through a mode-dependent map (see :mod:`errors.model`)::

    J = dT/dP . dP/dq + dT/dL . dL/dq,   dP/dq (9 x N), dL/dq (3 x N)

``encoder``: dP/dq is the identity on the nine pivot coordinates, dL/dq the identity on
l_a..l_c with ones in the ecos and eab columns (they add to every length); etheta and the legs'
rotations: 0 (the angles do not enter). The
bore offsets: 0, since the line pivot-tip's length ``sqrt(l^2 + |o|^2)`` has zero slope at
o = 0 (its change, ``|o|^2 / 2 l``, is second order).

The elastic terms (dE_rel, dwall; :mod:`errors.elastic`): zero in encoder mode (it takes no frame
angle); in the paper mode the compensated angle of each pair with the reference, as etheta there:
``dz_j / d e = dz_j / d etheta . A[pair(r, j)]``, A :func:`errors.elastic.elastic_angle_map`.

The thermal terms (dT, dTdx, dTdy, dTdz): their input errors are linear in them,
``d inputs / d theta = T`` (15 x 4, :func:`errors.thermal.thermal_map`), so their columns of
dP/dq and dL/dq (and of the Jacobian, in every mode) are the paper's 15 columns times T.

``paper``: the reference pivot r keeps its identity rows. A non-reference pivot j moves
by (x_j, y_j, 0) + s_j dz_j, with dz_j from implicit differentiation of Eqs (4)-(6),
``G = |h_j + (x_j, y_j, 0) + z_j s_j - p_r|^2 - D_rj^2 = 0`` with
``D_rj^2 = L_r^2 + L_j^2 - 2 L_r L_j cos(gamma_rj + etheta)``:
dz_j/dq = dD_rj^2/dq / (dG/dz_j) - (the pivot terms), dG/dz_j = 2 (p_j - p_r) . s_j. With the bore
offsets, ``D_rj^2 = |q_r - q_j|^2`` for the body points ``q_i = l_i v_i + o_i``
(:mod:`errors.model`), so at o = 0 (v_i . o_i = 0)::

    dD_rj^2 / d eb_k,j = -2 l_r (v_r . u_k,j)        dD_rj^2 / d eb_k,r = -2 l_j (v_j . u_k,r)

with u_k,i the k-th axis across leg i (:attr:`kinematics.Geometry.leg_frames`): a bore offset
changes the angle between the lines by ``-(v_r . o_j / l_j + v_j . o_r / l_r) / sin beta``, and
reaches the tip as etheta does; so does a leg's rotation about the apex, through the pair angle's
change :func:`errors.model.rotation_angle_jacobian`. dG/dz_j is 0 where the pivots are level with the
reference's (dz = 0): the Jacobian is infinite there (the paper mode's singularity);
:func:`jacobian` then returns inf/NaN entries.

The ``mechanism`` and ``fused`` modes' Jacobians are in :mod:`errors.fused` (:func:`jacobian`
dispatches to them). The real guides, joints and lasers' columns are combinations of the pivot
and length columns, in every mode (:func:`errors.components.fill_component_columns`).

:func:`numerical_jacobian` (central differences or complex step, through the nonlinear
:func:`errors.model.measured_tip`) is the check used by the tests.
"""

from __future__ import annotations

import numpy as np

from kinematics import pair_index, trilateration_jacobians

from .components import fill_component_columns
from .elastic import paper_dz
from .model import NominalState, _check_mode, measured_tip, rotation_angle_jacobian
from .exceptions import InputError
from .parameters import INDEX, N_PARAMETERS
from .thermal import add_thermal_columns

__all__ = ["jacobian", "input_maps", "numerical_jacobian"]


def input_maps(state: NominalState, *, mode: str = "encoder", reference="b"):
    """dP/dq (..., 9, N) and dL/dq (..., 3, N) at the nominal state.

    Rows of dP/dq are pivot coordinates ``leg * 3 + coord`` (as ``pivots.reshape(..., 9)``).
    Paper mode: inf/NaN rows where a pivot is level with the reference (no warning).
    The trilateration modes only (``encoder``, ``paper``).
    """
    if mode in ("mechanism", "fused"):
        raise InputError(f"input_maps is the map of the trilateration modes (encoder, paper), not {mode!r}")
    return _input_maps_skipping(state, mode, reference, frozenset())


#: the groups whose columns only their own terms write (from the other columns or apart): left out
#: (their columns zero) where no column of theirs is wanted, every other column unchanged to the bit
SKIPPABLE = ("thermal", "components", "elastic", "rotation")


def skipped_groups(columns) -> frozenset:
    """The :data:`SKIPPABLE` groups none of whose columns is among ``columns`` (None: all wanted)."""
    if columns is None:
        return frozenset()
    want = set(np.ravel(np.asarray(columns, dtype=np.int64)).tolist())
    return frozenset(g for g in SKIPPABLE if not want & set(np.ravel(getattr(INDEX, g)).tolist()))


def _input_maps_skipping(state, mode, reference, skip):
    """input_maps() without the terms of the groups in ``skip`` (their columns zero)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dpdq, dldq = _input_maps(state, mode, reference, skip)
        if "components" in skip:
            return dpdq, dldq
        return (fill_component_columns(state.geometry, dpdq, mode, reference),
                fill_component_columns(state.geometry, dldq, mode, reference))


def _input_maps(state, mode, reference, skip=frozenset()):
    r = _check_mode(mode, reference)
    batch = state.shape
    dpdq = np.zeros(batch + (9, N_PARAMETERS))
    dldq = _length_map(batch)
    if mode == "encoder":  # the bore offsets: zero to first order (module docstring)
        for i in range(3):
            for c in range(3):
                dpdq[..., 3 * i + c, INDEX.pivot[i, c]] = 1.0
        return _thermal(state, dpdq, skip), _thermal(state, dldq, skip)
    g = state.geometry
    p, l = state.pivots, state.lengths
    v, across = g.leg_directions, g.leg_frames[:, :, :2]  # (leg, 3), (leg, 3, component)
    rot = rotation_angle_jacobian(g)
    for c in range(3):
        dpdq[..., 3 * r + c, INDEX.pivot[r, c]] = 1.0
    for j in (k for k in range(3) if k != r):
        beta = g.leg_angles[pair_index(r, j)]
        cb, sb = np.cos(beta), np.sin(beta)
        diff = p[..., j, :] - p[..., r, :]  # (..., 3)
        s = g.motor_direction[j]
        inv_gz = 1.0 / (2.0 * diff @ s)  # 1 / (dG/dz_j)
        dz = np.zeros(batch + (N_PARAMETERS,))  # dz_j / dq
        for c in range(2):  # horizontal shift of path j: dG/dx_j = 2 diff_x
            dz[..., INDEX.pivot[j, c]] = -2.0 * diff[..., c] * inv_gz
        for c in range(3):  # reference pivot: dG/dp_r = -2 diff
            dz[..., INDEX.pivot[r, c]] = 2.0 * diff[..., c] * inv_gz
        lr, lj = l[..., r], l[..., j]
        dz[..., INDEX.length[r]] = (2.0 * lr - 2.0 * cb * lj) * inv_gz  # dD^2/dl
        dz[..., INDEX.length[j]] = (2.0 * lj - 2.0 * cb * lr) * inv_gz
        for k in INDEX.common_length:
            dz[..., k] = dz[..., INDEX.length[r]] + dz[..., INDEX.length[j]]
        dz[..., INDEX.etheta] = 2.0 * lr * lj * sb * inv_gz
        for k in range(2):  # bore offsets of legs j and r: dD^2/d eb (module docstring)
            dz[..., INDEX.bore[j, k]] = -2.0 * lr * (v[r] @ across[j, :, k]) * inv_gz
            dz[..., INDEX.bore[r, k]] = -2.0 * lj * (v[j] @ across[r, :, k]) * inv_gz
            if "rotation" not in skip:
                for leg in (r, j):  # the legs' rotations: through the pair's angle, as etheta
                    dz[..., INDEX.rotation[leg, k]] = dz[..., INDEX.etheta] * rot[pair_index(r, j), leg, k]
        if "elastic" not in skip:  # the elastic terms: the compensated angle of the pair (r, j) (errors.elastic)
            dz[..., INDEX.elastic] = paper_dz(state, dz[..., INDEX.etheta], r, j)
        for c in range(3):
            row = s[c] * dz
            if c < 2:
                row[..., INDEX.pivot[j, c]] += 1.0
            dpdq[..., 3 * j + c, :] = row
    return _thermal(state, dpdq, skip), _thermal(state, dldq, skip)


def _length_map(batch):
    """dL/dq (*batch, 3, N) without the thermal and component columns (zero there): the identity
    on l_a..l_c and ones in the ecos and eab columns, in every mode."""
    dldq = np.zeros(batch + (3, N_PARAMETERS))
    for i in range(3):
        dldq[..., i, INDEX.length[i]] = 1.0
    dldq[..., :, INDEX.common_length] = 1.0  # ecos, eab: added to every length
    return dldq


def _thermal(state, a, skip):
    return a if "thermal" in skip else add_thermal_columns(state, a)


def jacobian(state: NominalState, *, mode: str = "encoder", reference="b", inputs=None, columns=None) -> np.ndarray:
    """The Jacobian of Eq (11) and the bore offsets, (..., 3, N): ``J[..., k, q] = d tip_k / d q``.

    Parameters
    ----------
    state : NominalState, batch shape S
    mode : "encoder" | "paper" | "mechanism" | "fused"
    reference : the paper mode's stationary motor
    inputs : InputModel or errors.fused.ReadingModel, the fused mode's weights (required there)
    columns : the parameter indices the caller needs (default all): the terms of a group of
        :data:`SKIPPABLE` none of whose columns is asked for are left out, its columns then zero
        (the fused mode still forms those its weights need); every column asked for is the full
        Jacobian's to the bit

    Returns
    -------
    (*S, 3, N), m/m (``etheta`` column m/rad). Unused parameters have zero columns:
    ``etheta`` and the bore offsets (first order) in encoder mode, the non-reference ``z_j`` in
    paper mode. Non-finite where
    the paper mode is singular (a pivot level with the reference).
    """
    _check_mode(mode, reference)
    skip = skipped_groups(columns)
    j = _base_jacobian(state, mode, reference, inputs, skip)
    return j if "components" in skip else fill_component_columns(state.geometry, j, mode, reference)


def _base_jacobian(state, mode, reference, inputs, skip=frozenset()):
    """The Jacobian without the component columns (zero there), the groups in ``skip`` left out."""
    if mode in ("mechanism", "fused"):
        from .fused import _fused_jacobian, _mechanism_jacobian

        return _mechanism_jacobian(state, skip) if mode == "mechanism" else _fused_jacobian(state, inputs, skip)
    d_dl, d_dp = trilateration_jacobians(state.tip, state.pivots, state.lengths)
    if mode == "encoder":
        # dP/dq and dL/dq are constant 0/1 maps here: place the blocks instead of multiplying
        # (etheta and, to first order, the bore offsets: zero columns)
        j = np.zeros(state.shape + (3, N_PARAMETERS))
        j[..., INDEX.pivot] = d_dp  # [..., k, leg, coord]
        j[..., INDEX.length] = d_dl
        j[..., INDEX.common_length] = d_dl.sum(axis=-1)[..., None]  # ecos, eab: added to every length
        return _thermal(state, j, skip)
    dpdq, dldq = _input_maps_skipping(state, mode, reference, skip)
    with np.errstate(invalid="ignore"):
        return d_dp.reshape(state.shape + (3, 9)) @ dpdq + d_dl @ dldq


def numerical_jacobian(state: NominalState, *, mode: str = "encoder", reference="b",
                       method: str = "central", step=None, inputs=None) -> np.ndarray:
    """Jacobian of :func:`errors.model.measured_tip` by differences, (..., 3, N).

    ``method="central"``: (F(q + h) - F(q - h)) / 2h with h = 1e-7 m (1e-7 rad), error
    O(h^2 F''') ~ 1e-14 relative here. ``method="complex"``: Im F(q + i h) / h with
    h = 1e-30, exact to rounding (every operation of the model is analytic; branch choices
    use real parts).
    """
    eye = np.eye(N_PARAMETERS)
    if method == "central":
        h = 1e-7 if step is None else step
        dx = np.concatenate([eye * h, -eye * h])[:, None]  # (2N, 1, N) broadcast over points
        dx = dx.reshape((2 * N_PARAMETERS,) + (1,) * len(state.shape) + (N_PARAMETERS,))
        tip, _ = measured_tip(state, dx, mode=mode, reference=reference, inputs=inputs)
        jt = (tip[:N_PARAMETERS] - tip[N_PARAMETERS:]) / (2 * h)  # (N, *S, 3)
    elif method == "complex":
        h = 1e-30 if step is None else step
        dx = (1j * h * eye).reshape((N_PARAMETERS,) + (1,) * len(state.shape) + (N_PARAMETERS,))
        tip, _ = measured_tip(state, dx, mode=mode, reference=reference, inputs=inputs)
        jt = tip.imag / h
    else:
        raise InputError(f"method must be 'central' or 'complex', got {method!r}")
    return np.moveaxis(jt, 0, -1)
