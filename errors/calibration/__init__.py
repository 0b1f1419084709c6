"""The calibration numerics (beyond paper §5.2-5.6): fits, full-parameter identification, poses.

numpy, scipy and :mod:`kinematics` only.
Lazy as :mod:`errors` (:mod:`kinematics._lazy`): importing the sub-package loads none of its
modules; each public name loads the module that defines it (and scipy only where it needs it).

- :mod:`.fitting`          sphere and line fits with covariances (§5.4-5.5)
- :mod:`.model`            the 21 geometric parameters and the mechanism's prediction
- :mod:`.jacobians`        d(tip, lasers) / d parameters, analytic
- :mod:`.identifiability`  SVD, condition number, null space, the parameters to fix
- :mod:`.solve`            the weighted least-squares calibration (the encoders taken as exact)
- :mod:`.fused_residuals`  the identification from the fused residuals (all six readings noisy,
                           the state per pose a nuisance; with or without the master CMM)
- :mod:`.pose_selection`   observability index and greedy D-optimal pose selection
"""

from kinematics._lazy import lazy_package

#: submodule -> the public names it defines (loaded at first use: kinematics._lazy)
lazy_package(__name__, {
    "fitting": ("LineFit", "SphereFit", "algebraic_sphere", "fit_line", "fit_sphere"),
    "fused_residuals": ("FUSED_RESIDUALS", "fused_calibrate", "fused_identifiability", "fused_residuals",
        "fused_weights"),
    "identifiability": ("Identifiability", "analyse", "identifiability"),
    "jacobians": ("bore_jacobian", "identification_jacobian", "measurement_jacobian", "predicted_tip_covariance",
        "scaled_jacobian"),
    "model": ("BORE_NAMES", "FRAME_NAMES", "GEOMETRY_PARAMETER_NAMES", "CalibrationData", "frame_scale",
        "geometry_from_vector", "geometry_vector", "parameter_scale", "predict"),
    "pose_selection": ("observability_index", "select_poses"),
    "readings": ("CalibratedReadings", "calibrated_readings"),
    "solve": ("ENCODER_RESIDUALS", "Calibration", "calibrate"),
})

__all__ = [
    "CalibratedReadings", "calibrated_readings",
    "LineFit", "SphereFit", "algebraic_sphere", "fit_line", "fit_sphere",
    "FUSED_RESIDUALS", "fused_calibrate", "fused_identifiability", "fused_residuals", "fused_weights",
    "Identifiability", "analyse", "identifiability",
    "bore_jacobian", "identification_jacobian", "measurement_jacobian", "predicted_tip_covariance",
    "scaled_jacobian",
    "BORE_NAMES", "FRAME_NAMES", "GEOMETRY_PARAMETER_NAMES", "CalibrationData", "frame_scale", "geometry_from_vector",
    "geometry_vector", "parameter_scale", "predict",
    "observability_index", "select_poses",
    "ENCODER_RESIDUALS", "Calibration", "calibrate",
]
