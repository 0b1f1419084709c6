"""The machine under test: the twin (a perturbation of the nominal machine), the geometry its
measuring model uses, its probe's pre-travel variation and what is known about it.

* :meth:`MachineUnderTest.from_values`: ``nominal`` (no errors; the probe's pre-travel
  variation from Table 1's design column), or a seeded draw of Table 1 column ``design`` /
  ``actual`` (:meth:`sim.perturb.Perturbation.draw`), measured with the nominal geometry.
* :meth:`MachineUnderTest.from_record`: a machine calibrated by ``tetracmm calibrate --out``:
  the twin the calibration was made on, rebuilt from the record's draw seed, measured with the
  calibrated geometry; its knowledge is the calibration's covariance.

The calibration record (:func:`write_record`, :func:`read_record`) is a JSON file beside the
calibrated machine file (``cal.toml`` -> ``cal.state.json``, :func:`record_path`): the 21
identified parameters and their 21 x 21 covariance, the sensors' noise, and the machine it was
calibrated on (kind, Table 1 column, the draw and noise seeds, the nominal machine file).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from errors import InputModel, ReadingModel
from errors.calibration import GEOMETRY_PARAMETER_NAMES, geometry_vector
from errors.metrology import MachineKnowledge, backlash_sigmas
from kinematics import MODES, Geometry, load_geometry

from ..exceptions import CalibrationInputError
from ..perturb import Perturbation
from ..probing import Prober
from ..seeding import independent_seeds

__all__ = ["MachineUnderTest", "VALUES", "record_path", "write_record", "read_record", "RECORD_FORMAT"]

VALUES = ("nominal", "design", "actual")
RECORD_FORMAT = "tetracmm calibration state 1"


@dataclasses.dataclass(frozen=True, eq=False)
class MachineUnderTest:
    """A twin and how it is measured (module docstring).

    nominal : the geometry the twin is generated from (with ``[probe]`` and ``[artefacts]``) ·
    perturbation · measuring : the measuring model's geometry · pretravel_sigma : m, u(ep) of
    Table 1 (:meth:`kinematics.ErrorSources.standard_uncertainty`) · distribution : its draw's ·
    knowledge : MachineKnowledge or None · seed : the noise seed · label · values : the Table 1
    column of the errors (None for the nominal machine)
    """

    nominal: Geometry
    perturbation: Perturbation
    measuring: Geometry
    pretravel_sigma: float
    knowledge: MachineKnowledge | None
    seed: int
    label: str
    values: str | None = None  # the Table 1 column the machine was drawn from
    distribution: str = "normal"  # of the probe's pre-travel variation (the Table 1 column's)
    mode: str = "encoder"  # the measuring model's mode for the recorded points (kinematics.MODES)

    def with_mode(self, mode: str) -> "MachineUnderTest":
        """The same machine measured in ``mode`` (:data:`kinematics.MODES`)."""
        if mode not in MODES:
            raise CalibrationInputError(f"mode must be one of {MODES}, got {mode!r}")
        return dataclasses.replace(self, mode=mode)

    def weights(self):
        """The fused mode's reading model: the Table 1 column of the machine's errors (design for
        the nominal machine) as :class:`errors.InputModel`, the same whatever the measuring geometry."""
        return ReadingModel(InputModel.from_table(self.nominal, self.values or "design"))

    def prober(self, shapes, seed: int) -> Prober:
        """The twin of this machine with ``shapes`` in the scene, its probe and its measuring mode."""
        return Prober(self.nominal, shapes, perturbation=self.perturbation, measuring=self.measuring,
                      pretravel_sigma=self.pretravel_sigma, pretravel_distribution=self.distribution, seed=seed,
                      mode=self.mode, weights=self.weights() if self.mode == "fused" else None)

    @classmethod
    def from_values(cls, nominal: Geometry, values: str = "nominal", seed: int = 0) -> "MachineUnderTest":
        if values not in VALUES:
            raise CalibrationInputError(f"values must be one of {VALUES}, got {values!r}")
        if values == "nominal":
            t = nominal.error_table("design")
            return cls(nominal, Perturbation.none(), nominal, t.standard_uncertainty(t.ep),
                       MachineKnowledge.from_table(nominal, "design"), int(seed),
                       "nominal machine (no errors; probe repeatability of the design values)",
                       distribution=t.distribution)
        draw_seed, noise_seed = independent_seeds(seed, 2, 14)
        pert = Perturbation.draw(nominal, values, seed=draw_seed)
        t = nominal.error_table(values)
        return cls(nominal, pert, nominal, t.standard_uncertainty(t.ep), MachineKnowledge.from_table(nominal, values),
                   noise_seed, f"uncalibrated machine, Table 1 {values} values, seed {seed}", values,
                   distribution=t.distribution)

    @classmethod
    def from_record(cls, calibrated: Geometry, record: dict, *, before: bool = False) -> "MachineUnderTest":
        """The machine of a calibration record (:func:`read_record`) measured with its calibrated geometry
        (or, ``before``, with the nominal geometry and the Table 1 knowledge: the machine before its
        calibration)."""
        m = record["machine"]
        if m.get("kind") != "mujoco":
            raise CalibrationInputError(f"the calibration in {calibrated.source} was made on the {m.get('kind')} "
                                        "stand-in, which has no twin to measure: calibrate with --machine mujoco")
        nominal = load_geometry(m["nominal_file"])
        if calibrated.probe is None or calibrated.artefacts is None:
            calibrated = calibrated.with_changes(probe=nominal.probe, artefacts=nominal.artefacts)
        pert = Perturbation.draw(nominal, m["errors"], seed=int(m["draw_seed"]),
                                 random_share=m.get("random_share") or None)
        t = nominal.error_table(m["errors"])
        u = t.standard_uncertainty
        if before:
            return cls(nominal, pert, nominal, u(t.ep), MachineKnowledge.from_table(nominal, m["errors"]),
                       int(m["noise_seed"]), f"the machine of {calibrated.source or calibrated.name} before its "
                       f"calibration (Table 1 {m['errors']} values, seed {m.get('seed')}; nominal geometry)", m["errors"],
                       distribution=t.distribution)
        cov = np.asarray(record["covariance"], dtype=float)
        know = MachineKnowledge.from_calibration(calibrated, cov, sigma_laser=float(record["noise"]["sigma_laser_m"]),
                                                 sigma_pretravel=u(t.ep),
                                                 **backlash_sigmas(u(t.em), pert.random_share["em"]),
                                                 label=f"calibrated ({calibrated.source or calibrated.name})")
        return cls(nominal, pert, calibrated, u(t.ep), know, int(m["noise_seed"]),
                   f"calibrated machine (Table 1 {m['errors']} values, seed {m.get('seed')})", m["errors"],
                   distribution=t.distribution)

    def to_dict(self) -> dict:
        return {"label": self.label, "values": self.values, "seed": self.seed, "mode": self.mode,
                "pretravel_sigma_m": self.pretravel_sigma, "pretravel_distribution": self.distribution,
                "measuring_geometry": self.measuring.source or self.measuring.name,
                "perturbation": self.perturbation.to_dict()}


def record_path(machine_file) -> Path:
    """The calibration record beside a machine file: ``cal.toml`` -> ``cal.state.json``."""
    p = Path(machine_file)
    return p.with_suffix(".state.json")


def write_record(path, calibration, machine, *, values: str, seed: int, kind: str, poses: int, repeats: int,
                 nominal_file) -> Path:
    """Write the record of ``calibration`` (errors.calibration.Calibration) of ``machine`` (a
    sim.calibration SimMachine or KinematicMachine) to ``path``; returns it."""
    if kind == "mujoco":
        draw_seed, noise_seed = machine.perturbation.seed, machine.vm.seed
        share = dict(machine.perturbation.random_share)
    else:
        draw_seed = noise_seed = share = None
    rec = {
        "format": RECORD_FORMAT,
        "parameters": list(GEOMETRY_PARAMETER_NAMES),
        "vector": geometry_vector(calibration.geometry).tolist(),
        "covariance": np.asarray(calibration.covariance).tolist(),
        "sigma": np.asarray(calibration.sigma).tolist(),
        "fixed": list(calibration.identifiability.fixed),
        "chi2_per_dof": calibration.chi2_per_dof, "poses": int(poses), "repeats": int(repeats),
        "identified_with": getattr(calibration, "residuals", ""),
        "noise": {"sigma_laser_m": float(machine.sigma_laser), "sigma_encoder_m": float(machine.sigma_encoder),
                  "sigma_cmm_m": float(machine.sigma_cmm)},
        # the Table 1 column under the key "errors": the record format 1 (RECORD_FORMAT)
        "machine": {"kind": kind, "errors": values, "seed": int(seed), "draw_seed": draw_seed,
                    "noise_seed": noise_seed, "random_share": share,
                    "nominal_file": str(Path(nominal_file).resolve())},
    }
    p = Path(path)
    p.write_text(json.dumps(rec, indent=1))
    return p


def read_record(machine_file) -> dict | None:
    """The record beside ``machine_file`` (None if there is none); checks its format and that its
    parameters are those of the machine file."""
    p = record_path(machine_file)
    if not p.exists():
        return None
    try:
        rec = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise CalibrationInputError(f"{p}: not valid JSON ({exc})") from None
    if rec.get("format") != RECORD_FORMAT:
        raise CalibrationInputError(f"{p}: not a tetracmm calibration record (format {rec.get('format')!r})")
    cov = np.asarray(rec.get("covariance"), dtype=float)
    if cov.shape != (21, 21):
        raise CalibrationInputError(f"{p}: the covariance must be 21 x 21, got {cov.shape}")
    g = load_geometry(machine_file)
    if not np.allclose(np.asarray(rec["vector"]), geometry_vector(g), rtol=0, atol=1e-15):
        raise CalibrationInputError(f"{p}: its parameters are not those of {machine_file} (a stale record?)")
    return rec
