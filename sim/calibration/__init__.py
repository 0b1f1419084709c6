"""Calibration of the virtual machine: the paper's procedure (§5.2-5.6), the full calibration,
the machines they run on and the pay-off study.

- :mod:`.machines`   the machines a calibration measures (the MuJoCo twin, a kinematic stand-in),
                     their readings and pose pools
- :mod:`.procedure`  the paper's step-by-step procedure and the full-parameter calibration
- :mod:`.study`      the pay-off over many seeded machines (``tetracmm calibrate --machines``)

The numerics (fits, identification, pose selection) are :mod:`errors.calibration`'s. Imports
the simulator core (:mod:`sim`); the core never imports this package.
"""

from .machines import KinematicMachine, Readings, SimMachine, TruthMachine, admissible, held_out_poses, pose_pool
from .procedure import (IDENTIFICATIONS, PAPER_FIGURES, Evaluation, PaperResult, calibration_data, evaluate,
                        full_calibration, identify, noise_floor, paper_comparison, paper_procedure, predicted_rms)
from .study import MachineReport, StudyResult, calibrate_machine, payoff_study, study_task

__all__ = [
    "KinematicMachine", "Readings", "SimMachine", "TruthMachine", "admissible", "held_out_poses", "pose_pool",
    "IDENTIFICATIONS", "PAPER_FIGURES", "Evaluation", "PaperResult", "calibration_data", "evaluate", "identify",
    "full_calibration", "noise_floor", "paper_comparison", "paper_procedure", "predicted_rms",
    "MachineReport", "StudyResult", "calibrate_machine", "payoff_study", "study_task",
]
