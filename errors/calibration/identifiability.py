"""Full-parameter calibration, identifiability: SVD, condition number, null space, what to fix.

Identifiability. The parameters are scaled to metre equivalents (:data:`PARAMETER_SCALE`:
slopes times the half motor stroke, angles times the home leg length, both from the Geometry), the weighted
Jacobian's SVD gives the condition number and the null space (singular values below
``rtol * s_max``), and QR with column pivoting chooses the parameters to fix (held at their
prior values) in place of each unidentifiable combination. With the master CMM's frame as
the coordinate system (set up as in §5.3) all 21 are identifiable from poses that move every
motor.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinematics import Geometry

from .jacobians import scaled_jacobian
from .model import BORE_NAMES, FRAME_NAMES, GEOMETRY_PARAMETER_NAMES, CalibrationData

__all__ = ["Identifiability", "identifiability", "analyse"]


@dataclasses.dataclass(frozen=True, eq=False)
class Identifiability:
    """SVD analysis of the scaled, weighted identification Jacobian.

    Attributes
    ----------
    names : tuple of str           the parameters analysed (21, plus 6 frame ones if free)
    singular_values : (p,)         of the scaled Jacobian, descending (1/m-equivalent units)
    condition_number : float       s_max / s_min over the identifiable parameters kept free
    rank : int
    null_space : (p - rank, p)     unidentifiable combinations (scaled parameters)
    combinations : list of dict    each null vector as {name: loading} (|loading| > 0.05)
    fixed : tuple of str           parameters held at their prior values instead
    free : tuple of str
    """

    names: tuple
    singular_values: np.ndarray
    condition_number: float
    rank: int
    null_space: np.ndarray
    combinations: list
    fixed: tuple
    free: tuple


def identifiability(geometry: Geometry, data: CalibrationData, *, frame: bool = False, use_lasers: bool = True,
                    bore=None, rtol: float = 1e-8, max_sigma: float = 1e-3) -> Identifiability:
    """SVD, condition number and null space of the identification problem at ``g`` (see module).

    A singular value s of the weighted, scaled Jacobian is the inverse standard deviation (in
    metre equivalents) of its parameter combination. A combination counts as unidentifiable
    if ``s < rtol * s_max`` (numerically null) or ``1 / s > max_sigma`` (so poorly determined
    that it is no calibration: by default worse than 1 mm; e.g. the tilt of the whole machine
    against a free CMM frame, seen only through the second-order change of the motor-path
    scale). ``bore`` (6,) m adds the runner-bore offsets (:func:`predict`) at these values.
    """
    jac, _ = scaled_jacobian(geometry, data, frame, bore)
    if not use_lasers:
        jac = jac.reshape(len(data.encoders), 6, -1)[:, :3].reshape(-1, jac.shape[-1])
    names = GEOMETRY_PARAMETER_NAMES + (BORE_NAMES if bore is not None else ()) + (FRAME_NAMES if frame else ())
    return analyse(jac, names, rtol=rtol, max_sigma=max_sigma)


def analyse(jac, names, *, rtol: float = 1e-8, max_sigma: float = 1e-3) -> Identifiability:
    """The analysis of :func:`identifiability` on any weighted, scaled Jacobian ``jac`` (rows, p)
    whose columns are the parameters ``names`` (e.g. the fused residuals' reduced Jacobian,
    :func:`~.fused_residuals.fused_identifiability`)."""
    jac = np.asarray(jac, dtype=float)
    sv, vt = np.linalg.svd(jac, full_matrices=True)[1:]
    rank = int(np.sum(sv > max(rtol * sv[0], 1.0 / max_sigma)))
    null = vt[rank:]
    combos = [{names[j]: float(v[j]) for j in np.argsort(-np.abs(v)) if abs(v[j]) > 0.05} for v in null]
    import scipy.linalg  # at first use: importing the package stays light (kinematics._lazy)

    _, _, piv = scipy.linalg.qr(jac, mode="economic", pivoting=True)
    fixed = tuple(names[j] for j in sorted(piv[rank:]))
    free_idx = sorted(piv[:rank])
    sv_free = np.linalg.svd(jac[:, free_idx], compute_uv=False)
    return Identifiability(names=names, singular_values=sv, condition_number=float(sv_free[0] / sv_free[-1]),
                           rank=rank, null_space=null, combinations=combos, fixed=fixed,
                           free=tuple(names[j] for j in free_idx))
