"""Error model of the micro-CMM (paper §5.1): parameters, Jacobian, covariance, Monte Carlo.

Importing the package loads none of its submodules: each public name loads the submodule that
defines it at first use (:mod:`kinematics._lazy`, as in kinematics). The submodules need numpy and
:mod:`kinematics`; none loads scipy (imported where calibration needs it), mujoco, rerun or numba
(the compiled kernels, :mod:`errors._kernels_mc` and :mod:`errors._kernels_am`, load through
:mod:`kinematics.jit` when a job is large enough).

- :mod:`errors.parameters`   the parameters (Eq 11's 15, the bore offsets, the thermal terms), Table 1 (and
                             the sources beyond it) -> epsilon -> sigma (Eq 13)
- :mod:`errors.thermal`      the thermal terms' map onto the inputs (the parts' expansion, alpha L dT)
- :mod:`errors.components`   the real guides, joints and lasers: their parameters folded into the pivots and lengths
- :mod:`errors.model`        the nonlinear measuring model with the parameters as inputs
- :mod:`errors.jacobian`     the analytic 3 x N Jacobian (Eq 11 and the bore offsets), every measuring mode
- :mod:`errors.fused`        the mechanism and fused modes, the readings' covariance, the Cramer-Rao bound
- :mod:`errors.analytic`     AM: J A J^T (Eq 10), sigma, volumetric 3 sigma, 95 % ellipsoid
- :mod:`errors.significance` variance shares per parameter and per source, tightening
- :mod:`errors.montecarlo`   MC to GUM S1/S2: fixed and adaptive (S1 §7.9)
- :mod:`errors.comparison`   AM vs MC: S1 §8, ellipsoid coverage, first-order failure
- :mod:`errors.budget`       the whole budget at the 30 measuring points (``tetracmm budget``)
- :mod:`errors.exceptions`   InputError, FitError, IdentificationError (all TetracmmErrors)
- :mod:`errors.calibration`  the calibration numerics (fits, identification, pose selection)
- :mod:`errors.alarm`        the fused residual's chi^2 fault alarm
- :mod:`errors.compliance`   the elastic frame in closed form: the statically determinate tripod
- :mod:`errors.compensation` the frame's deflection (gravity, a known tip force) compensated in the measuring modes
- :mod:`errors.elastic`      the elastic terms: the compensation's error from the tubes' modulus and wall
- :mod:`errors.frame_modes`  the frame's natural vibrations: the hub on the tripod's springs (issue 11)
- :mod:`errors.dynamic_error` the quasi-static inertial and friction deflection of the moving frame
"""

from kinematics._lazy import lazy_package

#: submodule -> the public names it defines (loaded at first use: kinematics._lazy)
lazy_package(__name__, {
    "alarm": ("FaultStatistic", "SyntheticReadings", "alarm_threshold", "detection_power", "fault_statistic",
        "synthetic_readings"),
    "analytic": ("K95_3D", "NONLINEARITY_LIMIT", "AnalyticResult", "analytic_model", "chi2_ppf", "chi2_quantile",
        "coverage_factor", "ellipsoid_axes", "height_nonlinearity", "joint_covariance", "mahalanobis2",
        "normal_quantile", "propagate"),
    "budget": ("PAPER_DESIGN_SIGMA", "Budget", "error_budget", "paper_claim", "probing_force_share"),
    "exceptions": ("FitError", "IdentificationError", "InputError"),
    "fused": ("CramerRao", "ReadingModel", "cramer_rao", "fused_estimate", "fused_jacobian", "fused_sensitivity",
        "mechanism_jacobian", "reading_covariance", "reading_jacobian", "reading_model"),
    "jacobian": ("input_maps", "jacobian", "numerical_jacobian"),
    "model": ("NominalState", "line_geometry", "measured_tip", "rotation_angle_jacobian"),
    "montecarlo": ("MonteCarloResult", "adaptive_monte_carlo", "monte_carlo", "numerical_tolerance"),
    "parameters": ("BORE_PARAMETER_NAMES", "EXTRA_SOURCES", "INDEX", "MAPPINGS", "N_PAPER_PARAMETERS",
        "N_PARAMETERS", "PAPER_PARAMETER_NAMES", "PARAMETER_GROUPS", "PARAMETER_NAMES", "PARAMETER_UNITS",
        "SOURCE_SETS", "ROTATION_PARAMETER_NAMES", "THERMAL_PARAMETER_NAMES", "COMPONENT_PARAMETER_NAMES",
        "ELASTIC_PARAMETER_NAMES", "ErrorVector", "InputModel", "ParameterIndex", "parameter_index"),
    "thermal": ("ThermalSensitivity", "thermal_map", "thermal_sensitivity"),
    "components": ("COMPONENT_SOURCES", "component_epsilons", "component_folding_map", "fill_component_columns",
        "fold_components"),
    "significance": ("AXES", "Significance", "Tightening", "epsilon_for_sigma", "significance", "tightening"),
    "comparison": ("SIGMA_AGREEMENT", "Comparison", "compare"),
    "compensation": ("COMPENSATED_MODES", "compensated_measure", "elastic_angle_jacobian"),
    "elastic": ("ELASTIC_MODES", "elastic_angle_map"),
    "compliance": ("FrameModel", "TripodResponse", "gravity_sag", "relative_difference", "respond",
        "tip_compliance"),
    "frame_modes": ("LEG_MASS_MODELS", "CoupledModes", "TripodModes", "coupled_modes", "tripod_mass",
        "tripod_modes", "tripod_stiffness"),
    "dynamic_error": ("DynamicErrorModel", "RigidMotion", "angular_jacobian", "dynamic_error_model",
        "estimate_error", "friction_reversal", "length_jacobian", "rigid_motion", "runner_friction_force",
        "servo_friction_reversal", "friction_load", "backlash_reversal"),
})

__all__ = [
    "FaultStatistic", "SyntheticReadings", "alarm_threshold", "detection_power", "fault_statistic",
    "synthetic_readings",
    "K95_3D", "NONLINEARITY_LIMIT", "AnalyticResult", "analytic_model", "chi2_ppf", "chi2_quantile", "coverage_factor",
    "ellipsoid_axes", "height_nonlinearity", "joint_covariance", "mahalanobis2", "normal_quantile", "propagate",
    "PAPER_DESIGN_SIGMA", "Budget", "error_budget", "paper_claim", "probing_force_share",
    "FitError", "IdentificationError", "InputError",
    "CramerRao", "ReadingModel", "cramer_rao", "fused_estimate", "fused_jacobian", "fused_sensitivity",
    "mechanism_jacobian", "reading_covariance", "reading_jacobian", "reading_model",
    "input_maps", "jacobian", "numerical_jacobian",
    "NominalState", "line_geometry", "measured_tip", "rotation_angle_jacobian",
    "MonteCarloResult", "adaptive_monte_carlo", "monte_carlo", "numerical_tolerance",
    "BORE_PARAMETER_NAMES", "EXTRA_SOURCES", "INDEX", "MAPPINGS", "N_PAPER_PARAMETERS", "N_PARAMETERS",
    "PAPER_PARAMETER_NAMES", "PARAMETER_GROUPS", "PARAMETER_NAMES", "PARAMETER_UNITS", "SOURCE_SETS",
    "ROTATION_PARAMETER_NAMES", "THERMAL_PARAMETER_NAMES", "ErrorVector", "InputModel", "ParameterIndex",
    "parameter_index",
    "ThermalSensitivity", "thermal_map", "thermal_sensitivity", "COMPONENT_PARAMETER_NAMES", "ELASTIC_PARAMETER_NAMES", "ELASTIC_MODES", "elastic_angle_map",
    "COMPONENT_SOURCES", "component_epsilons", "component_folding_map", "fill_component_columns", "fold_components",
    "AXES", "Significance", "Tightening", "epsilon_for_sigma", "significance", "tightening",
    "SIGMA_AGREEMENT", "Comparison", "compare",
    "COMPENSATED_MODES", "compensated_measure", "elastic_angle_jacobian",
    "FrameModel", "TripodResponse", "gravity_sag", "relative_difference", "respond", "tip_compliance",
    "LEG_MASS_MODELS", "CoupledModes", "TripodModes", "coupled_modes", "tripod_mass", "tripod_modes", "tripod_stiffness",
    "DynamicErrorModel", "RigidMotion", "angular_jacobian", "dynamic_error_model", "estimate_error", "friction_reversal", "length_jacobian",
    "rigid_motion", "runner_friction_force", "servo_friction_reversal", "friction_load", "backlash_reversal",
]
