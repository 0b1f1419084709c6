"""Metrology of the micro-CMM: features, the acceptance tests' evaluation, task uncertainty.

numpy, scipy and :mod:`kinematics` only (the measuring is done by the twin, :mod:`sim.metrology`).
Lazy as :mod:`errors` (:mod:`kinematics._lazy`): importing the sub-package loads none of its
modules; each public name loads the module that defines it (and scipy only where it needs it).

- :mod:`.features`     least-squares sphere (the project's fit) and plane, bidirectional distance
- :mod:`.artefacts`    the artefacts' exact shapes (sphere, step gauges, gauge block, flat)
- :mod:`.layouts`      ISO 10360-5's 25 points, ISO 10360-2's 7 positions (adapted)
- :mod:`.iso10360`     E0, R0, the MPE fit A + L/K, the ISO 14253-1 decision, P_Form and P_Size
- :mod:`.tasks`        measuring tasks (sphere, distance, plane): touch plans and their values
- :mod:`.knowledge`    the state of knowledge of a machine (uncalibrated, calibrated)
- :mod:`.uncertainty`  task-specific uncertainty by simulation (ISO/TS 15530-4, GUM S1 adaptive)
- :mod:`.coverage`     the E_n coverage check of a virtual CMM against known truth
"""

from kinematics._lazy import lazy_package

#: submodule -> the public names it defines (loaded at first use: kinematics._lazy)
lazy_package(__name__, {
    "artefacts": ("Shape", "box_along", "flat", "frame_along", "gauge_block", "sphere_shape", "step_gauge"),
    "coverage": ("CoverageCheck", "binomial_interval", "coverage_check", "coverage_interval", "u_ratio_interval"),
    "features": ("PlaneFeature", "SphereFeature", "bidirectional_distance", "check_sphere_points",
        "plane_feature", "sphere_feature"),
    "iso10360": ("Decision", "LengthEvaluation", "MpeFit", "ProbingEvaluation", "decide", "evaluate_lengths",
        "evaluate_probing", "length_test_uncertainty", "mpe_fit", "mpe_from_um"),
    "knowledge": ("DEFAULT_BACKLASH_RANDOM_SHARE", "DEFAULT_LASER_RANDOM_SHARE", "MOTION_STEP", "STATES",
        "MachineKnowledge", "backlash_sigmas"),
    "layouts": ("REPEATS", "LengthPosition", "hemisphere_directions", "iso10360_2_positions",
        "iso10360_5_directions", "sphere_directions"),
    "tasks": ("TASKS", "Task", "TouchPlan", "distance_task", "plane_task", "sphere_task"),
    "uncertainty": ("BLOCK", "TaskUncertainty", "task_errors", "task_uncertainty", "touch_motion"),
})

__all__ = [
    "Shape", "box_along", "flat", "frame_along", "gauge_block", "sphere_shape", "step_gauge",
    "CoverageCheck", "binomial_interval", "coverage_check", "coverage_interval", "u_ratio_interval",
    "PlaneFeature", "SphereFeature", "bidirectional_distance", "check_sphere_points", "plane_feature",
    "sphere_feature",
    "Decision", "LengthEvaluation", "MpeFit", "ProbingEvaluation", "decide", "evaluate_lengths",
    "evaluate_probing", "length_test_uncertainty", "mpe_fit", "mpe_from_um",
    "DEFAULT_BACKLASH_RANDOM_SHARE", "DEFAULT_LASER_RANDOM_SHARE", "MOTION_STEP", "STATES", "MachineKnowledge",
    "backlash_sigmas",
    "REPEATS", "LengthPosition", "hemisphere_directions", "iso10360_2_positions", "iso10360_5_directions",
    "sphere_directions",
    "TASKS", "Task", "TouchPlan", "distance_task", "plane_task", "sphere_task",
    "BLOCK", "TaskUncertainty", "task_errors", "task_uncertainty", "touch_motion",
]
