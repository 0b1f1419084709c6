"""The MuJoCo virtual machine of the micro-CMM: the only package that imports mujoco and rerun.

Modules: :mod:`sim.mjcf` (the generated MJCF), :mod:`sim.edits` (one edit per error source),
:mod:`sim.perturb` (:class:`Perturbation`), :mod:`sim.machine` (:class:`VirtualMachine`,
quasi-static truth), :mod:`sim.trajectories`, :mod:`sim.dynamics` (dynamic runs),
:mod:`sim.master_cmm` (:class:`MasterCMM`), :mod:`sim.rrd` (Rerun recordings).
Importing sim loads mujoco (rerun only when a recording is written).
"""

from .dynamics import DynamicRun, run_trajectory
from .errors import ProjectionFailed, SimError, SimulationWarning, UnknownElement
from .machine import QuasiStatic, VirtualMachine, apply_settings
from .master_cmm import MasterCMM
from .mjcf import MACHINE_XML, SCENE_XML, ModelSettings, generated_files, write_model
from .perturb import DEFAULT_RANDOM_SHARE, PARAMETERS, SOURCES, Injection, Perturbation, inject
from .rrd import write_rrd
from .trajectories import TRAJECTORIES, Trajectory
from .trajectories import build as build_trajectory

__all__ = [
    "DynamicRun", "run_trajectory",
    "ProjectionFailed", "SimError", "SimulationWarning", "UnknownElement",
    "QuasiStatic", "VirtualMachine", "apply_settings",
    "MasterCMM",
    "MACHINE_XML", "SCENE_XML", "ModelSettings", "generated_files", "write_model",
    "DEFAULT_RANDOM_SHARE", "PARAMETERS", "SOURCES", "Injection", "Perturbation", "inject",
    "write_rrd",
    "TRAJECTORIES", "Trajectory", "build_trajectory",
]
