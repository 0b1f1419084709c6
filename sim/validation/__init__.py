"""Every check of the analytic model against the physics of the virtual machine.

- :mod:`.nominal`   the unperturbed machine vs the measuring model, quasi-static and dynamic
- :mod:`.columns`   the analytic Jacobian column by column against injected errors
- :mod:`.ensemble`  the spread of many virtual machines' errors vs the AM and the MC
- :mod:`.points30`  the paper's 30-point experiment (Fig 12) against a virtual master CMM
- :mod:`.elastic`   the elastic frame: twin vs closed form, its equilibrium, the sag compensation,
                   the elastic terms' columns against twins with other tubes
- :mod:`.thermal`   the error model's thermal terms against the twin's thermal expansion
- :mod:`.alarm`     the sensor-fault alarm's ROC on the twin (faults injected, power vs false alarms)
- :mod:`.run`       ``tetracmm validate``: all of them, one :class:`Validation`
- :mod:`.log`       its Rerun recording

Imports the simulator core (:mod:`sim`); the core never imports this package.
"""

from .alarm import (CALIBRATED_FAULTS, DEFAULT_ALPHAS, DEFAULT_FAULTS, CalibratedAlarm, FaultROC, calibrated_alarm,
                    clopper_pearson, fault_roc, noise_model, random_part)
from .columns import (CHECKED_PARAMETERS, COLUMN_DELTA, COLUMN_TOLERANCE, COMPONENT_SEED, ZERO_COLUMN_LIMIT, ColumnCheck, bore_offsets,
                      column_check, column_task, component_parameter, realised_inputs, single_component)
from .elastic import (COMPENSATION_LIMIT, COMPLIANCE_LIMIT, ELASTIC_COLUMN_DELTA, ELASTIC_COLUMN_LIMIT, EQUILIBRIUM_LIMIT,
                      ElasticCheck, ElasticColumnCheck, elastic_check, elastic_column_check, tubes_changed)
from .ensemble import (CHUNK_MACHINES, ENSEMBLE_SOURCES, EnsembleCheck, ModelAgreement, ensemble_check,
                       ensemble_errors, ensemble_inputs, machine_errors, machine_temperature, machine_tubes,
                       ratio_interval, ENSEMBLE_FRAMES)
from .log import ValidationRecording, write_validation_rrd
from .nominal import PAPER_GAIN_LIMIT, NominalAgreement, nominal_agreement
from .points30 import POINTS30_CONFIDENCE, Points30, normalised_chi2, points30_experiment
from .run import DEFAULT_MACHINES, ELASTIC_MACHINES, FINDING_VARIANTS, Validation, elastic_ensemble_modes, run_validation
from .thermal import (THERMAL_CASES, THERMAL_TOLERANCE, ThermalCheck, ThermalSurvey, thermal_check, thermal_errors,
                      thermal_survey)

__all__ = [
    "CALIBRATED_FAULTS", "DEFAULT_ALPHAS", "DEFAULT_FAULTS", "CalibratedAlarm", "FaultROC", "calibrated_alarm",
    "clopper_pearson", "fault_roc", "noise_model", "random_part",
    "COLUMN_DELTA", "COLUMN_TOLERANCE", "ZERO_COLUMN_LIMIT", "ColumnCheck", "bore_offsets", "column_check",
    "COMPENSATION_LIMIT", "COMPLIANCE_LIMIT", "EQUILIBRIUM_LIMIT", "ElasticCheck", "elastic_check",
    "ELASTIC_COLUMN_DELTA", "ELASTIC_COLUMN_LIMIT", "ElasticColumnCheck", "elastic_column_check", "tubes_changed",
    "column_task", "realised_inputs", "COMPONENT_SEED", "CHECKED_PARAMETERS", "component_parameter", "single_component",
    "CHUNK_MACHINES", "ENSEMBLE_SOURCES", "EnsembleCheck", "ModelAgreement", "ensemble_check", "ensemble_errors",
    "ensemble_inputs", "machine_errors", "machine_temperature", "machine_tubes", "ratio_interval", "ENSEMBLE_FRAMES",
    "write_validation_rrd", "ValidationRecording",
    "PAPER_GAIN_LIMIT", "NominalAgreement", "nominal_agreement",
    "POINTS30_CONFIDENCE", "Points30", "normalised_chi2", "points30_experiment",
    "DEFAULT_MACHINES", "ELASTIC_MACHINES", "FINDING_VARIANTS", "Validation", "elastic_ensemble_modes", "run_validation",
    "THERMAL_CASES", "THERMAL_TOLERANCE", "ThermalCheck", "ThermalSurvey", "thermal_check", "thermal_errors",
    "thermal_survey",
]
