"""The calibration numerics (beyond paper §5.2-5.6): fits, full-parameter identification, poses.

numpy, scipy and :mod:`kinematics` only.

- :mod:`.fitting`          sphere and line fits with covariances (§5.4-5.5)
- :mod:`.model`            the 21 geometric parameters and the mechanism's prediction
- :mod:`.jacobians`        d(tip, lasers) / d parameters, analytic
- :mod:`.identifiability`  SVD, condition number, null space, the parameters to fix
- :mod:`.solve`            the weighted least-squares calibration (the encoders taken as exact)
- :mod:`.fused_residuals`  the identification from the fused residuals (all six readings noisy,
                           the state per pose a nuisance; with or without the master CMM)
- :mod:`.pose_selection`   observability index and greedy D-optimal pose selection
"""

from .fitting import LineFit, SphereFit, algebraic_sphere, fit_line, fit_sphere
from .fused_residuals import FUSED_RESIDUALS, fused_calibrate, fused_identifiability, fused_residuals, fused_weights
from .identifiability import Identifiability, analyse, identifiability
from .jacobians import (bore_jacobian, identification_jacobian, measurement_jacobian, predicted_tip_covariance,
                        scaled_jacobian)
from .model import (BORE_NAMES, FRAME_NAMES, GEOMETRY_PARAMETER_NAMES, CalibrationData, frame_scale, geometry_from_vector,
                    geometry_vector, parameter_scale, predict)
from .pose_selection import observability_index, select_poses
from .readings import CalibratedReadings, calibrated_readings
from .solve import ENCODER_RESIDUALS, Calibration, calibrate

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
