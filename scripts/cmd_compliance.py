"""``tetracmm compliance``: the elastic twin's tip compliance, gravity sag and probe deflection."""

from __future__ import annotations

import numpy as np

from .common import UsageError, dump_json, finite_float, home_plane_grid, load
from .outputs import Outputs

__all__ = ["register", "run"]



def register(sub) -> None:
    p = sub.add_parser("compliance", help="the elastic frame on the twin: tip compliance, gravity sag and probe "
                                          "deflection at the 30 measuring points, beside the closed form")
    p.add_argument("--force-N", nargs=3, type=finite_float, metavar=("FX", "FY", "FZ"), default=None,
                   help="the tip force of probe_deflection_m, N (world; default the machine file's probing "
                        "force pushing the tip up, as a surface probed from above)")
    p.add_argument("--bearings", action="store_true",
                   help="add the bearings' stiffness (runner block, spherical joint; the machine file's) to the "
                        "frame (default: the frame alone, bearings rigid as the closed form of the tripod assumes)")
    p.add_argument("--png", metavar="FILE", help="write the workspace map (sag and compliance over the xy plane "
                                                 "at the home height, with the measuring points, as Fig 10)")
    p.add_argument("--map-pitch-mm", type=finite_float, default=10.0, metavar="MM",
                   help="grid pitch of the map in mm (default 10)")
    p.add_argument("--rrd", metavar="FILE", help="write a Rerun recording: the legs' deflected shapes and the sag "
                                                 "vectors at the measuring points, magnified")
    p.add_argument("--magnify", type=finite_float, default=1000.0, metavar="M",
                   help="magnification of the deflections in the recording (default 1000)")
    p.add_argument("--json", action="store_true", help="JSON in SI units")
    p.set_defaults(run=run)


def _force(args, g):
    if args.force_N is not None:
        return np.array(args.force_N, dtype=float)
    if g.probe is None:
        raise UsageError("the machine file has no [probe] section: give the tip force with --force-N FX FY FZ")
    return np.array([0.0, 0.0, g.probe.probing_force])


def run(args) -> int:
    from kinematics import measuring_points
    from errors import relative_difference
    from sim import compliance_survey

    g = load(args)
    force = _force(args, g)
    if not args.magnify > 0:
        raise UsageError(f"--magnify must be > 0, got {args.magnify}")
    if not 1.0 <= args.map_pitch_mm <= 50.0:
        raise UsageError(f"--map-pitch-mm must be in 1..50 mm, got {args.map_pitch_mm}")
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        points = measuring_points(g)
        from kinematics import inverse

        s = compliance_survey(g, inverse(g, points), force=force, bearings=args.bearings)
        survey_map = None
        if png is not None:
            tips, z, ok, xs, ys = home_plane_grid(g, args.map_pitch_mm * 1e-3)
            m = compliance_survey(g, z[ok], force=force, bearings=args.bearings)
            survey_map = (tips, ok, xs, ys, m)
            from .figures_compliance import compliance_map_figure

            compliance_map_figure(png, xs, ys, ok, m, points, s)
        if rrd is not None:
            _write_rrd(rrd, s, g, args.magnify, outputs)
    diff = relative_difference(s.compliance, s.compliance_analytic)
    sag = np.linalg.norm(s.gravity_sag, axis=-1)
    l_home = g.home_leg_length
    angle = np.abs(s.leg_angle_change)
    etheta = g.error_table("actual").etheta
    out = {
        "bearings": s.bearings, "force_N": force, "gravity_m_s2": s.gravity, "units": "SI",
        "points": [{"point": i + 1, "motors": s.motors[i], "tip": s.tips[i], "lengths": s.lengths[i],
                    "compliance_m_per_N": s.compliance[i], "compliance_analytic_m_per_N": s.compliance_analytic[i],
                    "gravity_sag_m": s.gravity_sag[i], "gravity_sag_analytic_m": s.gravity_sag_analytic[i],
                    "probe_deflection_m": s.probe_deflection[i],
                    "probe_deflection_analytic_m": s.probe_deflection_analytic[i],
                    "leg_angle_change_rad": s.leg_angle_change[i]} for i in range(len(points))],
        "max_gravity_sag_m": float(sag.max()), "min_gravity_sag_m": float(sag.min()),
        "compliance_twin_vs_analytic_max": float(diff.max()),
        "leg_angle_change_as_displacement_m": {
            "home_leg_length_m": l_home, "max": float(angle.max() * l_home),
            "spread": float(np.ptp(s.leg_angle_change, axis=0).max() * l_home),
            "table1_etheta_actual_m": etheta},
        "png": args.png, "rrd": args.rrd,
    }
    if survey_map is not None:
        m = survey_map[4]
        msag = np.linalg.norm(m.gravity_sag, axis=-1)
        mc = np.linalg.norm(m.compliance, ord=2, axis=(-2, -1))
        out["map"] = {"pitch_m": args.map_pitch_mm * 1e-3, "z_m": float(survey_map[0][0, 2]),
                      "points": int(survey_map[1].sum()), "gravity_sag_range_m": [float(msag.min()), float(msag.max())],
                      "compliance_norm_range_m_per_N": [float(mc.min()), float(mc.max())]}
    if args.json:
        dump_json(out)
        return 0
    cn = np.linalg.norm(s.compliance, ord=2, axis=(-2, -1))
    print(f"elastic frame        {g.physics.legs.material}, OD {g.physics.legs.outer_diameter * 1e3:g} mm wall "
          f"{g.physics.legs.wall * 1e3:g} mm; bearings {'on (the machine file)' if s.bearings else 'rigid'}")
    print(f"tip force            {force.tolist()} N (probe deflection)")
    print(" pt  |sag| um   sag x, y, z um            |C| um/N twin  closed   C_zz   probe defl. nm")
    for i in range(len(points)):
        print(f"{i + 1:3d}  {sag[i] * 1e6:7.2f}   {_um(s.gravity_sag[i])}   {cn[i] * 1e6:8.3f} "
              f"{np.linalg.norm(s.compliance_analytic[i], 2) * 1e6:8.3f} {s.compliance[i, 2, 2] * 1e6:6.3f}   "
              f"{_nm(s.probe_deflection[i])}")
    print(f"gravity sag          {sag.min() * 1e6:.2f} .. {sag.max() * 1e6:.2f} um (max_gravity_sag_m)")
    print(f"twin vs closed form  compliance {diff.max():.2e} at most (spectral norm, relative)")
    print(f"leg-angle change     up to {angle.max() * 1e6:.1f} urad = {angle.max() * l_home * 1e6:.1f} um at the "
          f"home leg length (Table 1's etheta, actual: {etheta * 1e6:g} um); spread over the points "
          f"{out['leg_angle_change_as_displacement_m']['spread'] * 1e6:.1f} um")
    if survey_map is not None:
        mp = out["map"]
        print(f"map                  {mp['points']} points at z = {mp['z_m'] * 1e3:.1f} mm: sag "
              f"{mp['gravity_sag_range_m'][0] * 1e6:.1f} .. {mp['gravity_sag_range_m'][1] * 1e6:.1f} um, |C| "
              f"{mp['compliance_norm_range_m_per_N'][0] * 1e6:.1f} .. {mp['compliance_norm_range_m_per_N'][1] * 1e6:.1f}"
              f" um/N; {args.png}")
    if args.rrd:
        print(f"recording            {args.rrd} (deflections x{args.magnify:g})")
    return 0


def _um(v) -> str:
    return ", ".join(f"{x * 1e6:7.2f}" for x in v)


def _nm(v) -> str:
    return ", ".join(f"{x * 1e9:6.1f}" for x in v)


def _write_rrd(path, s, g, magnify, outputs) -> None:
    from sim import VirtualMachine, leg_shapes, log_elastic, open_recording

    vm = VirtualMachine(g, frame="elastic", bearings=s.bearings)
    shapes = leg_shapes(vm, s.loaded, s.unloaded, magnify)
    straight = leg_shapes(vm, s.unloaded, s.unloaded, magnify)
    rec = open_recording(path, None, outputs.run_id)
    with rec:
        log_elastic(rec, shapes, straight, s.unloaded.tip, s.gravity_sag, magnify)
