"""Kinematics of the tetracmm micro-CMM: geometry, measuring models, mechanism, workspace.

Importing the package loads none of its submodules (not even numpy): each public name loads the
submodule that defines it at first use (:mod:`kinematics._lazy`). The submodules need numpy only
(scipy where a function needs it: the workspace's flood fill, the fused estimate's threshold);
none loads mujoco, rerun or numba at import. :mod:`kinematics.jit` decides when the compiled
kernels run instead of numpy.
"""

from ._lazy import lazy_package

#: submodule -> the public names it defines (loaded at first use: kinematics._lazy)
lazy_package(__name__, {
    "jit": ("jit",),
    "exceptions": ("ConfigError", "InputError", "InvalidReadings", "NoIntersection", "OutOfWorkspace",
        "RequestTooLarge", "SingularConfiguration", "TetracmmError", "Unobservable"),
    "components": ("Components", "GuideSpec", "JointSpec", "LinearitySpec", "guide_frames"),
    "frame": ("frame_lengths", "frame_tip"),
    "fusion": ("READINGS", "FusedEstimate", "fuse"),
    "geometry": ("DISTRIBUTIONS", "LEGS", "PAIRS", "ErrorSources", "Geometry", "draw_errors",
        "frame_leg_directions", "pair_index", "readonly", "standard_uncertainty", "symmetric_leg_directions"),
    "instruments": ("ArtefactSpec", "ProbeSpec"),
    "linalg": ("det3", "inv3", "solve3"),
    "machine_file": ("default_machine_path", "geometry_from_dict", "geometry_to_toml", "load_geometry"),
    "profiles": ("Profile", "mean_square_wavenumber"),
    "drives": ("Dynamics", "Friction", "Integration", "Servo"),
    "physics": ("Bearings", "Hub", "LegTubes", "Physics", "Stylus", "Thermal"),
    "measuring": ("MODES", "PAPER_GAIN_LIMIT", "Measurement", "laser_readings", "leg_index",
        "lengths_from_lasers", "measure", "pivot_heights"),
    "mechanism": ("Pose", "forward", "home_leg_directions", "home_pose", "inverse", "limit_violations",
        "motor_jacobian", "singular_margin"),
    "resources": ("check_memory", "memory_limit"),
    "thermal": ("Expansion", "TemperatureField", "expansion"),
    "trilateration": ("trilaterate", "trilaterate_eqs7to9", "trilaterate_plain", "trilateration_jacobians"),
    "workspace": ("Workspace", "compute_workspace", "largest_cube", "measuring_points", "random_configurations",
        "reachable"),
})

__all__ = [
    "jit",
    "ConfigError", "InputError", "InvalidReadings", "NoIntersection", "OutOfWorkspace", "RequestTooLarge",
    "SingularConfiguration", "TetracmmError", "Unobservable",
    "DISTRIBUTIONS", "LEGS", "PAIRS", "ErrorSources", "Geometry", "default_machine_path", "draw_errors",
    "frame_leg_directions", "geometry_from_dict", "load_geometry", "pair_index", "readonly", "standard_uncertainty",
    "symmetric_leg_directions",
    "ArtefactSpec", "ProbeSpec",
    "Components", "GuideSpec", "JointSpec", "LinearitySpec", "guide_frames", "Profile", "mean_square_wavenumber",
    "det3", "inv3", "solve3",
    "geometry_to_toml",
    "Bearings", "Hub", "LegTubes", "Physics", "Stylus", "Thermal",
    "Dynamics", "Friction", "Integration", "Servo",
    "MODES", "PAPER_GAIN_LIMIT", "Measurement", "laser_readings", "leg_index", "lengths_from_lasers", "measure",
    "pivot_heights",
    "Pose", "forward", "home_leg_directions", "home_pose", "inverse", "limit_violations",
    "motor_jacobian", "singular_margin",
    "check_memory", "memory_limit",
    "Expansion", "TemperatureField", "expansion",
    "READINGS", "FusedEstimate", "frame_lengths", "frame_tip", "fuse",
    "trilaterate", "trilaterate_eqs7to9", "trilaterate_plain", "trilateration_jacobians",
    "Workspace", "compute_workspace", "largest_cube", "measuring_points", "random_configurations", "reachable",
]
