"""The MuJoCo virtual machine of the micro-CMM: the only package that imports mujoco and rerun.

The core (this package's modules) is the virtual machine only:

- :mod:`sim.mjcf`          the MJCF generated from the geometry (``python -m sim.mjcf``)
- :mod:`sim.edits`         one edit of the physical model per error source
- :mod:`sim.perturb`       :class:`Perturbation`: which sources are injected, systematic and random
- :mod:`sim.components`    the real guides, joints and lasers: seeded profiles, the engine's hook
- :mod:`sim.machine`       :class:`VirtualMachine`, the quasi-static truth (:class:`QuasiStatic`)
- :mod:`sim.template`      one compiled model per (geometry, settings, structure), its shared starts
- :mod:`sim.engine`        the machinery under the machine: edits as model fields, the batched projection
- :mod:`sim.elastic`       the elastic frame: hinge legs, their springs, the masses from the machine file
- :mod:`sim.equilibrium`   the elastic frame's quasi-static truth, its static equilibrium (KKT chord Newton)
- :mod:`sim.statics`       equilibria under gravity and tip forces, the twin's compliance and sag
- :mod:`sim.reference`     the virtual machine as it was before the engine (tests compare)
- :mod:`sim.trajectories`  planned tip paths; :mod:`sim.dynamics` dynamic runs (the servo's feedforward,
  the linearised modes, settle times, the reversal of a two-sided approach)
- :mod:`sim.master_cmm`    :class:`MasterCMM`, the virtual master CMM
- :mod:`sim.rrd`           Rerun recordings
- :mod:`sim.seeding`       independent random streams from one seed
- :mod:`sim.quaternions`   every quaternion conversion (MuJoCo w, x, y, z; Rerun x, y, z, w)
- :mod:`sim.executor`      one executor layer: local processes or a Dask cluster, per-task seeds
- :mod:`sim.exceptions`    the simulator's errors

Sub-packages that use the core (the core never imports them): :mod:`sim.validation` (every
check of the analytic model against the physics) and :mod:`sim.calibration` (the calibration
procedure on the twin). Importing sim loads mujoco (rerun only when a recording is written).
"""

from .dynamics import (REVERSAL_RAMP, DynamicError, DynamicRun, FrameSprings, TwinModes, coupled_closed_form,
                       dynamic_error, linear_modes, mechanism_inertia, path_load, reversal, run_trajectory, servo_commands, settle_time,
                       static_load)
from .exceptions import (CalibrationInputError, ProjectionFailed, SimError, SimInputError, SimulationWarning,
                         UnknownElement)
from .executor import Executor, SchedulerUnreachable, chunks, default_workers, executor, task_seeds
from .faults import FAULTS, Fault, apply_to_readings, measure_with_fault
from .machine import QuasiStatic, VirtualMachine, apply_settings, machine_spec, measure_perturbed
from .master_cmm import MasterCMM
from .mjcf import MACHINE_XML, SCENE_XML, ModelSettings, generated_files, reference_balls, write_model
from .quaternions import quat_to_matrix, rotation_to_quat
from .components import COMPONENT_SOURCES, ComponentErrors
from .perturb import ALL_SOURCES, DEFAULT_RANDOM_SHARE, PARAMETERS, SOURCES, Injection, Perturbation, inject
from .rrd import (VIBRATION_MAGNIFICATION, log_elastic, log_run, log_vibration, open_recording, write_modes_rrd,
                  write_reversal_rrd, write_rrd)
from .seeding import independent_seeds
from .statics import ComplianceSurvey, Equilibria, compliance_survey, equilibria, leg_shapes, twin_compliance
from .dynamic_studies import largest_below, move_errors, scan_errors, wait_after_move
from .trajectories import SCANS, TRAJECTORIES, Trajectory
from .trajectories import scan as scan_trajectory
from .trajectories import move as move_trajectory
from .trajectories import build as build_trajectory

__all__ = [
    "DynamicError", "DynamicRun", "FrameSprings", "TwinModes", "dynamic_error", "linear_modes", "path_load", "reversal",
    "REVERSAL_RAMP", "run_trajectory", "servo_commands", "settle_time", "static_load", "mechanism_inertia", "coupled_closed_form",
    "CalibrationInputError", "ProjectionFailed", "SimError", "SimInputError", "SimulationWarning", "UnknownElement",
    "Executor", "SchedulerUnreachable", "chunks", "default_workers", "executor", "task_seeds",
    "FAULTS", "Fault", "apply_to_readings", "measure_with_fault",
    "QuasiStatic", "VirtualMachine", "apply_settings", "machine_spec", "measure_perturbed",
    "MasterCMM",
    "MACHINE_XML", "SCENE_XML", "ModelSettings", "generated_files", "quat_to_matrix", "reference_balls",
    "rotation_to_quat", "write_model",
    "ALL_SOURCES", "COMPONENT_SOURCES", "ComponentErrors",
    "DEFAULT_RANDOM_SHARE", "PARAMETERS", "SOURCES", "Injection", "Perturbation", "inject",
    "VIBRATION_MAGNIFICATION", "log_elastic", "log_run", "log_vibration", "open_recording", "write_rrd",
    "write_reversal_rrd", "write_modes_rrd",
    "independent_seeds",
    "ComplianceSurvey", "Equilibria", "compliance_survey", "equilibria", "leg_shapes", "twin_compliance",
    "scan_errors", "largest_below", "move_errors", "wait_after_move", "SCANS", "TRAJECTORIES", "Trajectory", "scan_trajectory", "build_trajectory", "move_trajectory",
]
