"""Full-parameter calibration, the model: 21 geometric parameters and the mechanism's prediction.

The machine is described by 21 geometric parameters (:data:`GEOMETRY_PARAMETER_NAMES`): the pivot
centres at home ``h_i`` (9, m), the x and y slopes of the motor paths ``s_i`` (6; paper
§5.4, ``p_i(z) = h_i + z_i (sx_i, sy_i, 1)``), the dead distances ``d_i`` (3, m; §5.6,
``l_i = d_i + r_i``) and the frame's leg angles (3, rad; §5.5).

At each calibration pose the machine reports its encoders ``z`` and lasers ``r`` and the
master CMM measures the tip. With the encoders as the (exact) inputs, the model predicts
both observations through the mechanism (:func:`kinematics.forward`): the tip, and the laser
readings ``l_i(z) - d_i`` (the frame's closure). The residuals (6 per pose) are weighted by
the CMM's and the lasers' standard deviations; ``scipy.optimize.least_squares`` minimises
them with an analytic Jacobian.

Identifiability. The parameters are scaled to metre equivalents (:func:`parameter_scale`:
slopes times the half motor stroke, angles times the mean home leg length), the weighted
Jacobian's SVD gives the condition number and the null space (singular values below
``rtol * s_max``), and QR with column pivoting chooses the parameters to fix (held at their
prior values) in place of each unidentifiable combination. With the master CMM's frame as
the coordinate system (set up as in §5.3) all 21 are identifiable from poses that move every
motor; a free CMM frame (:data:`FRAME_NAMES`, ``frame=True``) adds the 6 rigid-motion
combinations, a motor that never moves makes its two slopes unidentifiable, and without the
lasers the dead distances are.

Optionally (``bore_offsets=True``) 6 nuisance parameters join: the runner bores' offsets from
the pivots (Table 1's eb, :data:`BORE_NAMES`), which bend the mechanism's closure but not the
measuring model; on the MuJoCo virtual machine they are the largest effect outside the 21.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinematics import PAIRS, Geometry, forward, laser_readings

from ..exceptions import IdentificationError
from ..parameters import BORE_PARAMETER_NAMES

__all__ = ["GEOMETRY_PARAMETER_NAMES", "FRAME_NAMES", "BORE_NAMES", "CalibrationData", "geometry_vector",
           "geometry_from_vector", "predict", "parameter_scale", "frame_scale"]

_LEGS = "abc"
GEOMETRY_PARAMETER_NAMES = tuple([f"h{c}_{leg}" for leg in _LEGS for c in "xyz"]
                        + [f"s{c}_{leg}" for leg in _LEGS for c in "xy"]
                        + [f"d_{leg}" for leg in _LEGS]
                        + ["theta_ab", "theta_bc", "theta_ca"])
FRAME_NAMES = ("tx", "ty", "tz", "rx", "ry", "rz")
BORE_NAMES = BORE_PARAMETER_NAMES  # the error model's bore parameters: one definition (names, leg frames)
_I = np.array([p[0] for p in PAIRS])
_J = np.array([p[1] for p in PAIRS])
_SIGMA_FLOOR = 1e-10  # m: weights of noise-free sensors stay finite


def parameter_scale(geometry: Geometry) -> np.ndarray:
    """Metre equivalents of the 21 parameters (21,): slopes times the half motor stroke, angles
    times the mean home leg length, lengths as they are (the identifiability scaling)."""
    return np.array([1.0] * 9 + [geometry.half_stroke] * 6 + [1.0] * 3 + [geometry.home_leg_length] * 3)


def frame_scale(geometry: Geometry) -> np.ndarray:
    """Metre equivalents of the 6 CMM-frame parameters (6,): rotations times the home leg length."""
    return np.array([1.0, 1.0, 1.0] + [geometry.home_leg_length] * 3)


@dataclasses.dataclass(frozen=True, eq=False)
class CalibrationData:
    """What the calibration sees at n poses (SI).

    encoders, lasers, tip_cmm : (n, 3) m
        Motor encoders, laser readings r_i, and the master CMM's tip.
    sigma_cmm : m            standard deviation of each CMM coordinate
    sigma_laser : m          standard deviation of a laser reading
    sigma_encoder : m        standard deviation of an encoder reading (0: exact; the encoder-mode
                             identification takes the encoders as exact whatever it is, the fused
                             residuals' identification, :mod:`.fused_residuals`, weights them by it)
    """

    encoders: np.ndarray
    lasers: np.ndarray
    tip_cmm: np.ndarray
    sigma_cmm: float
    sigma_laser: float
    sigma_encoder: float = 0.0

    def __post_init__(self):
        arrs = [np.asarray(getattr(self, k), dtype=float) for k in ("encoders", "lasers", "tip_cmm")]
        if any(a.ndim != 2 or a.shape[1] != 3 for a in arrs) or len({len(a) for a in arrs}) != 1:
            raise IdentificationError("encoders, lasers and tip_cmm must all have shape (n, 3); got "
                                      + ", ".join(str(a.shape) for a in arrs))
        if not all(np.all(np.isfinite(a)) for a in arrs):
            raise IdentificationError("calibration data must be finite")
        for k, a in zip(("encoders", "lasers", "tip_cmm"), arrs):
            object.__setattr__(self, k, a)
        if not (self.sigma_cmm >= 0 and self.sigma_laser >= 0 and self.sigma_encoder >= 0):
            raise IdentificationError(f"sigmas must be >= 0, got {self.sigma_cmm}, {self.sigma_laser}, "
                                      f"{self.sigma_encoder}")

    def weights(self) -> np.ndarray:
        """1/sigma of the 6 residuals of a pose (tip x, y, z, laser a, b, c), (6,) 1/m."""
        return 1.0 / np.maximum(np.array([self.sigma_cmm] * 3 + [self.sigma_laser] * 3), _SIGMA_FLOOR)


def geometry_vector(geometry: Geometry) -> np.ndarray:
    """The 21 parameters of ``g`` in :data:`GEOMETRY_PARAMETER_NAMES` order, (21,)."""
    return np.concatenate([geometry.pivot_home.ravel(), geometry.motor_direction[:, :2].ravel(),
                           geometry.dead_distance, geometry.leg_angles])


def geometry_from_vector(geometry: Geometry, v) -> Geometry:
    """``g`` with the 21 parameters replaced by ``v`` (21,)."""
    v = np.asarray(v, dtype=float)
    if v.shape != (21,):
        raise IdentificationError(f"parameter vector must have shape (21,), got {v.shape}")
    direction = np.ones((3, 3))
    direction[:, :2] = v[9:15].reshape(3, 2)
    return geometry.with_changes(pivot_home=v[:9].reshape(3, 3), motor_direction=direction,
                          dead_distance=v[15:18], leg_angles=v[18:21])


def _bore_vectors(g: Geometry, bore) -> np.ndarray:
    """Bore offsets (6,) m (:data:`BORE_NAMES` order) -> vectors (3, 3) in the frame's body
    coordinates, across each leg: components along x_i, y_i of :attr:`kinematics.Geometry.leg_frames`,
    the frame of the virtual machine's runner ``runner_i`` (:func:`sim.edits.runner_parallelism`)
    and of the error model's bore parameters."""
    return g.bore_vectors(np.asarray(bore, dtype=float).reshape(3, 2))


def predict(geometry: Geometry, encoders, bore=None):
    """Model tip (n, 3) m and laser readings (n, 3) m at encoders (n, 3) m (mechanism forward).

    ``bore`` (6,) m, optional: runner-bore offsets (Table 1's eb, :data:`BORE_NAMES`): leg i's
    axis misses its pivot by ``o_i`` across the leg, so ``p_i = tip + R (a_i v_i + o_i)`` with
    ``a_i`` the distance along the axis that the laser measures (``r_i = a_i - d_i``). The axis
    distances solve ``|q_i - q_j| = |p_i - p_j|`` (Newton), then tip and R follow by a rigid
    fit of the body points q_i onto the pivots.
    """
    pose = forward(geometry, encoders, strict=True, check_limits=False)
    if bore is None or not np.any(bore):
        return pose.tip, laser_readings(geometry, pose.lengths)
    p, v, o = pose.pivots, geometry.leg_directions, _bore_vectors(geometry, bore)
    d2 = np.sum((p[..., _I, :] - p[..., _J, :]) ** 2, -1)
    a = pose.lengths.copy()
    rows = np.arange(3)
    for _ in range(30):
        q = a[..., None] * v + o
        dq = q[..., _I, :] - q[..., _J, :]
        jac = np.zeros(a.shape + (3,))
        jac[..., rows, _I] = 2.0 * np.sum(dq * v[_I], -1)
        jac[..., rows, _J] = -2.0 * np.sum(dq * v[_J], -1)
        step = np.linalg.solve(jac, (np.sum(dq * dq, -1) - d2)[..., None])[..., 0]
        a = a - step
        if np.max(np.abs(step)) <= 1e-15 * np.max(np.abs(a)):
            break
    else:
        raise IdentificationError(f"the axis distances of the bore-offset mechanism did not converge "
                                  f"(last step {np.max(np.abs(step)):.2e} m)")
    q = a[..., None] * v + o
    qm, pm = q.mean(-2), p.mean(-2)
    u, _, vt = np.linalg.svd(np.swapaxes(q - qm[..., None, :], -1, -2) @ (p - pm[..., None, :]))
    vv, ut = np.swapaxes(vt, -1, -2), np.swapaxes(u, -1, -2)
    vv[..., :, 2] *= np.sign(np.linalg.det(vv @ ut))[..., None]  # 3 points: proper rotation only
    r = vv @ ut
    tip = pm - np.einsum("...ij,...j->...i", r, qm)
    return tip, laser_readings(geometry, a)
