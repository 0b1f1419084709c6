"""The elastic terms of the error model: what the compensation of the frame's deflection gets wrong.

The compensation (:mod:`errors.compensation`) gives the angle modes the deflected frame's pair
angles, ``beta + dgamma``, computed with the machine file's leg tubes. A real machine's tubes
differ from the file's: their modulus by ``dE_rel = (E_model - E_true) / E_model`` and their wall by
``dwall = wall_model - wall_true`` (m), the group ``elastic`` of :mod:`errors.parameters`. Then the
compensated angles are wrong by (model minus truth, the parameters' sign convention)::

    dgamma_err = dgamma(E, wall) - dgamma(E (1 - dE_rel), wall - dwall)     (3 pairs)

(:func:`errors.compensation.elastic_angle_error`; the wall moves both the bending stiffness EI and
the tube's weight per length mu, which partly cancel), and the compensated estimate is wrong by
what those angle errors do to the mode: the residual sag the compensation leaves. To first order::

    dgamma_err = A (dE_rel, dwall),    A = d dgamma_err / d (dE_rel, dwall)   (3 x 2 per pose)

(:func:`errors.compensation.elastic_angle_jacobian`), and the group's Jacobian columns are the
mode's per-pair angle sensitivity times A: in the ``paper`` mode through Eq 6's angle of the
pairs with the reference leg (as etheta, pair by pair), in the ``mechanism`` and ``fused`` modes
through the frame's three angles (:func:`errors.fused.frame_maps`' ``X_beta``, and the readings'
``L_beta``). The nonlinear model adds ``dgamma_err`` to the pair angles those modes use
(:func:`angle_errors`).

Modes: :data:`errors.compensation.COMPENSATED_MODES` (paper, mechanism, fused). The ``encoder``
mode takes no frame angle and is not compensated: its estimate does not depend on the modulus or
wall the model assumes, so its columns are exactly zero; the true tubes' stiffness reaches it only
through the frame's second-order effect on the chords' lengths (``|delta|^2 / 2l``, ~1 nm of sag
in all), which changes by about ``2 dE_rel`` of that (a few hundredths of a nanometre at
``dE_rel`` = 1 %).

The load: the frame's own weight (standard gravity, bearings as the machine file says,
:func:`errors.compensation.standard_frame`), evaluated at the nominal state (the sag moves it by
micrometres, a second-order change). A known probing force is compensated too, and the tubes'
modulus and wall reach it the same way; the machine file's (1 mN) is left out of the columns: its
share, computed with :func:`loaded_state` (the same columns under another load) by
:func:`errors.budget.probing_force_share` (``budget --sources all``, ``probing_force``): alone at
most 6.5e-9 of the volumetric variance (design values, mechanism and fused modes; the weight's:
1.9e-2, so the force's columns are ~6e-4 of the weight's, across the legs where the weight is
mostly along them), and with the weight it changes the
elastic terms' share by at most 3.6e-5 of itself (the cross term, either sign of the force).
"""

from __future__ import annotations

import weakref

import numpy as np

from kinematics import pair_index

from .compensation import (COMPENSATED_MODES, DeflectionBasis, deflection_basis, elastic_angle_error,
                           elastic_angle_jacobian, standard_frame)
from .parameters import INDEX

__all__ = ["elastic_basis", "elastic_angle_map", "angle_errors", "ELASTIC_MODES", "loaded_state"]

#: the modes the elastic terms reach (the compensated ones)
ELASTIC_MODES = COMPENSATED_MODES

_BASES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_MAPS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def elastic_basis(state) -> DeflectionBasis:
    """The frame's deflection under its own weight at the nominal state (the error model's frame,
    :func:`errors.compensation.standard_frame`), as functions of EI and mu (cached per state)."""
    b = _BASES.get(state)
    if b is None:
        b = deflection_basis(standard_frame(state.geometry), _NominalPose(state))
        _BASES[state] = b
    return b


class _NominalPose:
    """The nominal state as a pose: the frame is rigid there, its chords ``l_i R v_i`` exactly, so
    ``R = U V^-1`` (U, V the unit chords and the leg directions as columns; no fit needed)."""

    def __init__(self, state):
        g = state.geometry
        self.tip, self.pivots = state.tip, state.pivots
        chords = state.pivots - state.tip[..., None, :]
        u = chords / np.linalg.norm(chords, axis=-1, keepdims=True)  # (..., leg, 3)
        self.rotation = np.swapaxes(u, -1, -2) @ np.linalg.inv(g.leg_directions.T)


def elastic_angle_map(state) -> np.ndarray:
    """A = d (compensated angles' error) / d (dE_rel, dwall) at every point of ``state``
    (..., 3 pairs (a,b), (b,c), (c,a), 2): rad per unit relative modulus error, rad/m (cached)."""
    a = _MAPS.get(state)
    if a is None:
        a = np.ascontiguousarray(elastic_angle_jacobian(elastic_basis(state)))
        a.setflags(write=False)
        _MAPS[state] = a
    return a


def angle_errors(state, d):
    """The compensated pair angles' error (..., 3) rad for parameter deviations ``d`` (..., N), the
    nonlinear closed form (real or complex); 0.0 when their elastic entries are all zero."""
    e = d[..., INDEX.elastic]
    if not np.any(e):
        return 0.0
    return elastic_angle_error(elastic_basis(state), e[..., 0], e[..., 1])


def paper_dz(state, dz_etheta, reference: int, other: int) -> np.ndarray:
    """The paper mode's d z_j / d (dE_rel, dwall) (..., 2) for computed pivot ``other`` with the
    reference leg ``reference``: Eq 6's angle of that pair, as etheta (``dz_etheta`` = dz_j /
    d etheta, (...,))."""
    return dz_etheta[..., None] * elastic_angle_map(state)[..., pair_index(reference, other), :]


def loaded_state(state, tip_force=None, *, gravity: bool = True):
    """A copy of ``state`` (a new :class:`errors.NominalState`, the same points) whose elastic terms
    (their angle map, so their Jacobian columns and nonlinear effect) are those of another load case
    of the error model's frame: its weight (``gravity``) and/or a known tip force ``tip_force``
    (..., 3) N (world); e.g. the probing force's share of them (``budget --sources all``)."""
    from .compensation import deflection_basis as _basis
    from .model import NominalState

    new = NominalState(state.geometry, state.tip, state.motors, state.pivots, state.lengths)
    _BASES[new] = _basis(standard_frame(state.geometry), _NominalPose(state), tip_force=tip_force, gravity=gravity)
    return new
