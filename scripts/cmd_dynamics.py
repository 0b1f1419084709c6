"""``tetracmm dynamics``: the moving machine (issue 11): its modes, settling and reversal error.

The dynamic twin is the MuJoCo machine with the machine file's ``[dynamics]`` (servo, runner
friction, integration: ``sim.ModelSettings.from_geometry``). Its frame is rigid here: the frame's
own vibrations are reported from the closed-form model (the hub on the tripod's springs,
``errors.tripod_modes``) beside the twin's servo-held modes.

- ``modes``     the twin's oscillating modes at a pose (``sim.linear_modes``) and the elastic
                frame's (closed form); ``--map``: the first frequency of both at the 30 points;
                ``--png`` the frequencies (and the map), ``--rrd`` the mode shapes animated
- ``settle``    point-to-point moves along x with sin^2 velocity ramps at a stated acceleration;
                the time after the move until the tip stays within 1 um and 0.1 um
- ``reversal``  each measuring point (or ``--at`` one) approached from +- along each axis: the
                reversal error from the runners' and joints' friction (and with ``--backlash`` the
                drives' gaps), twin and closed form (``errors.servo_friction_reversal``,
                ``errors.backlash_reversal``); ``--rrd`` the first point's two approaches along x
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from .common import Progress, UsageError, dump_json, finite_float, int_at_least, load, mm
from .outputs import Outputs

__all__ = ["register", "STUDIES"]

STUDIES = ("modes", "settle", "reversal")
THRESHOLDS_M = (1e-6, 1e-7)
# m/s, s: slow enough (with sim.REVERSAL_RAMP's gentle stop) that the loops' lag is well below the friction's
REVERSAL_SPEED, REVERSAL_DWELL = 5e-4, 0.2


def register(sub) -> None:
    p = sub.add_parser("dynamics", help="the moving machine: modes, settling after a move, reversal error")
    studies = p.add_subparsers(dest="study", metavar="STUDY", parser_class=type(p))
    studies.required = True
    m = studies.add_parser("modes", help="natural frequencies, damping ratios and mode shapes at a pose")
    m.add_argument("--at", type=finite_float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="tip position in mm (default: home)")
    m.add_argument("--map", action="store_true", help="the first frequency at the 30 measuring points")
    m.add_argument("--png", metavar="FILE", help="write the frequencies (and, with --map, the map)")
    m.add_argument("--rrd", metavar="FILE", help="write a Rerun recording of the mode shapes, animated")
    m.add_argument("--json", action="store_true", help="JSON in SI units")
    m.set_defaults(run=run_modes)
    s = studies.add_parser("settle", help="settle time after point-to-point moves")
    s.add_argument("--moves", type=finite_float, nargs="+", default=[1.0, 10.0, 50.0], metavar="MM",
                   help="move lengths in mm along x, centred on home (default 1 10 50)")
    s.add_argument("--accel", type=finite_float, default=0.5, metavar="M_S2",
                   help="peak acceleration of the sin^2 velocity ramps in m/s^2 (default 0.5)")
    s.add_argument("--speed", type=finite_float, default=0.05, metavar="M_S",
                   help="cruise speed in m/s (default 0.05); a short move is taken slower")
    s.add_argument("--dwell", type=finite_float, default=0.5, metavar="S",
                   help="time simulated after the move in s (default 0.5)")
    s.add_argument("--timestep", type=finite_float, default=None, metavar="S",
                   help="the twin's timestep in s (default the machine file's)")
    s.add_argument("--integrator", choices=("RK4", "Euler"), default="RK4",
                   help="RK4 (default): the 0.1 um settle time converges in the step (halving it: < 1 %%); "
                        "with Euler its first-order tracking error (~0.2 um) is the residual's size")
    s.add_argument("--png", metavar="FILE", help="write the settle time against the move length")
    s.add_argument("--rrd", metavar="FILE", help="write a Rerun recording of the last move (settle instants as events)")
    s.add_argument("--json", action="store_true", help="JSON in SI units")
    s.set_defaults(run=run_settle)
    r = studies.add_parser("reversal", help="reversal (hysteresis) error from friction and backlash at the "
                                            "measuring points")
    where = r.add_mutually_exclusive_group()
    where.add_argument("--points", type=int_at_least(1), default=30, metavar="N",
                       help="the first N of the 30 measuring points (default 30)")
    where.add_argument("--at", type=finite_float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                       help="one tip position in mm instead of the measuring points")
    r.add_argument("--approach", type=finite_float, default=0.2, metavar="MM",
                   help="approach distance in mm (default 0.2)")
    r.add_argument("--ramp", type=finite_float, default=None, metavar="S",
                   help="the approach's sin^2 ramps in s (default sim.REVERSAL_RAMP, 0.4)")
    r.add_argument("--backlash", action="store_true",
                   help="each drive's lost motion ([dynamics.backlash] of the machine file) in the twin and the "
                        "closed form")
    r.add_argument("--no-gravity", action="store_true",
                   help="the drives unloaded (a counterbalanced machine): with --backlash the gaps show")
    r.add_argument("--feedforward", choices=("model", "servo"), default="model",
                   help="model (default): the mechanism's inertia and damping reflected onto the motors; servo: "
                        "the loops' scalar mass (its lag at the stop shows in the reversal)")
    r.add_argument("--png", metavar="FILE", help="write the reversal error per point and axis")
    r.add_argument("--rrd", metavar="FILE",
                   help="write a Rerun recording of the first point's approaches along x (commanded vs actual "
                        "motors, the two end points)")
    r.add_argument("--json", action="store_true", help="JSON in SI units")
    r.set_defaults(run=run_reversal)
    for study in (m, s, r):  # the machine file after the study too (scripts.cli adds it after "dynamics")
        study.add_argument("--config", metavar="FILE", default=argparse.SUPPRESS,
                           help="machine file (default: models/machine.toml, the nominal machine)")


def _twin(g, **overrides):
    from sim import ModelSettings, VirtualMachine

    settings = ModelSettings.from_geometry(g, **overrides)
    return settings, VirtualMachine(g, settings=settings)


def _frame_modes(g, poses):
    from errors import FrameModel, tripod_modes

    frame = FrameModel.from_geometry(g, bearings=False, gravity=(0.0, 0.0, -9.81))
    return tripod_modes(frame, poses)


def run_modes(args) -> int:
    g = load(args)
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        out, pose, frame = _modes(args, g)
        if png is not None:
            from .figures_dynamics import modes_figure

            modes_figure(out, png)
        if rrd is not None:
            _modes_rrd(rrd, g, out, pose, frame, outputs)
    if args.json:
        dump_json(out)
        return 0
    twin = out
    tip = np.array(out["tip_m"])
    print(f"machine          {g.name}, tip {mm(tip, 2)} mm")
    print("twin (servo-held rigid frame):")
    for f, zeta, shape in zip(twin["frequencies_hz"], twin["damping_ratios"], twin["mode_shapes"]):
        print(f"  {f:9.3f} Hz  zeta {zeta:.4f}  tip along {np.round(shape, 3).tolist()}")
    print(f"  ({twin['dropped_eigenvalues']} non-oscillating eigenvalues dropped: the soft loops')")
    print("elastic frame on the tripod (closed form, motors held):")
    print("  " + ", ".join(f"{f:.2f}" for f in out["frame"]["frequencies_hz"]) + " Hz")
    if args.map:
        print(f"first frequency over the 30 points: twin {min(out['map']['twin_first_hz']):.2f} .. "
              f"{max(out['map']['twin_first_hz']):.2f} Hz, frame {min(out['map']['frame_first_hz']):.2f} .. "
              f"{max(out['map']['frame_first_hz']):.2f} Hz")
    for name in ("png", "rrd"):
        if getattr(args, name):
            print(f"{'figure' if name == 'png' else 'recording'} {getattr(args, name)}")
    return 0


#: the mode shapes' amplitude in the recording (m of tip motion)
MODE_AMPLITUDE_M = 0.01


def _modes_rrd(path, g, out, pose, frame, outputs) -> None:
    """The twin's modes (tip and pivots: the motors move, dz = J^-1 dtip) and the elastic frame's
    first three (motors held) animated."""
    import kinematics as kin
    from sim import write_modes_rrd

    jt = kin.motor_jacobian(g, pose)
    modes = []
    for k, (f, shape) in enumerate(zip(out["frequencies_hz"], out["mode_shapes"])):
        dz = np.linalg.solve(jt, np.asarray(shape, float))
        modes.append((f"twin_{k + 1}", f, np.asarray(shape, float), dz[:, None] * g.motor_direction))
    for k in range(3):
        t = frame.shapes[:3, k]
        n = np.linalg.norm(t)
        modes.append((f"frame_{k + 1}", float(frame.frequencies[k]), t / n if n > 0 else t, None))
    write_modes_rrd(path, pose.tip, pose.pivots, modes, magnification=MODE_AMPLITUDE_M,
                    recording_id=outputs.run_id,
                    metadata={"run_id": outputs.run_id, "command": outputs.command, "study": "dynamics modes",
                              "frequencies_hz": out["frequencies_hz"],
                              "frame_frequencies_hz": out["frame"]["frequencies_hz"]})


def _modes(args, g):
    import kinematics as kin
    from sim import linear_modes

    tip = kin.home_pose(g).tip if args.at is None else np.asarray(args.at, float) * 1e-3
    z = kin.inverse(g, tip)
    _, vm = _twin(g)
    twin = linear_modes(vm, z)
    pose = kin.forward(g, z)
    frame = _frame_modes(g, pose)
    out = {"tip_m": tip.tolist(), **twin.to_dict(),
           "twin_model": "rigid frame held by the motors' loops ([dynamics.servo]); Coulomb friction not linearised",
           "frame": {"frequencies_hz": frame.frequencies[:6].tolist(),
                     "mode_shapes": np.swapaxes(frame.shapes, -1, -2)[:6].tolist(),
                     "damping_ratio_assumed": g.physics.structural_damping_ratio,
                     "model": "closed form: the hub on the tripod's springs, the legs' mass in their static "
                              "deflection shapes (errors.tripod_modes); motors held"}}
    if args.map:
        pts = kin.measuring_points(g)
        zs = kin.inverse(g, pts)
        first = np.array([linear_modes(vm, zk).frequencies_hz[0] for zk in zs])
        frame_first = _frame_modes(g, kin.forward(g, zs)).frequencies[:, 0]
        out["map"] = {"tips_m": pts.tolist(), "twin_first_hz": first.tolist(), "frame_first_hz": frame_first.tolist()}
    return out, pose, frame


def run_settle(args) -> int:
    for name in ("accel", "speed", "dwell") + (("timestep",) if args.timestep is not None else ()):
        if not getattr(args, name) > 0:
            raise UsageError(f"--{name} must be > 0, got {getattr(args, name)}")
    if any(not x > 0 for x in args.moves):
        raise UsageError(f"--moves must be > 0 mm, got {args.moves}")
    g = load(args)
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        out, last = _settle(args, g)
        if rrd is not None:
            from sim import write_rrd

            run, vm, events = last
            write_rrd(rrd, run, vm, g, recording_id=outputs.run_id, events=events,
                      metadata={"run_id": outputs.run_id, "command": outputs.command, "study": "dynamics settle"})
        if png is not None:
            from .figures_dynamics import settle_figure

            settle_figure(out, png)
    if args.json:
        dump_json(out)
        return 0
    print(f"machine {g.name}: moves along x through home, sin^2 ramps at {args.accel:g} m/s^2 "
          f"({out['integrator']}, {out['timestep_s'] * 1e3:g} ms steps)")
    for r in out["moves"]:
        t = r["settle_time_s"]
        print(f"  {r['move_m'] * 1e3:7.2f} mm at {r['speed_m_s'] * 1e3:.1f} mm/s: settle "
              f"{t['1e-06'] * 1e3:.1f} ms (1 um), {t['1e-07'] * 1e3:.1f} ms (0.1 um); "
              f"rests {r['final_offset_m'] * 1e6:.3f} um from the target")
    if args.png:
        print(f"figure {args.png}")
    if args.rrd:
        print(f"recording {args.rrd}")
    return 0


def _settle(args, g) -> dict:
    import kinematics as kin
    from sim import move_trajectory, run_trajectory, settle_time

    overrides = {"integrator": args.integrator} | ({} if args.timestep is None else {"timestep": args.timestep})
    settings, vm = _twin(g, **overrides)
    home = kin.home_pose(g).tip
    rows = []
    for length_mm in args.moves:
        length = length_mm * 1e-3
        a, b = home - [length / 2, 0, 0], home + [length / 2, 0, 0]
        kin.inverse(g, np.stack([a, b]))  # a move outside the workspace: OutOfWorkspace
        # a sin^2 ramp to speed v over T has the peak acceleration pi v / (2 T)
        v = min(args.speed, math.sqrt(2 * args.accel * length / math.pi))
        ramp = math.pi * v / (2 * args.accel)
        tr = move_trajectory(g, a, b, v, settings.timestep, ramp=ramp, dwell=args.dwell)
        run = run_trajectory(vm, tr, noise=False)
        end = len(tr.times) - int(round(args.dwell / settings.timestep)) - 1
        # the plan's exact end: the move's first sample (the start, after the hold) + length / v + ramp
        total = length / v + ramp
        first = end - math.floor((total + 1e-12) / settings.timestep)  # the plan's samples k dt <= total
        end_time = tr.times[first] + total
        times = {f"{t:g}": settle_time(run.times, run.tip_true, end, t, end_time=end_time) for t in THRESHOLDS_M}
        def at(instant):  # the first sample at or after an instant (the samples are k dt)
            return min(len(tr.times) - 1, math.ceil(instant / settings.timestep - 1e-9))

        events = [(at(end_time), f"move of {length_mm:g} mm ends")]
        events += [(at(end_time + st), f"settled within {float(t) * 1e6:g} um")
                   for t, st in times.items() if math.isfinite(st)]
        last = (run, vm, events)
        rows.append({"move_m": length, "speed_m_s": v, "ramp_s": ramp, "peak_acceleration_m_s2": args.accel,
                     "move_end_s": end_time, "settle_time_s": times,
                     "final_offset_m": float(np.linalg.norm(run.tip_true[-1] - b))})
    return {"thresholds_m": list(THRESHOLDS_M), "moves": rows, "dwell_s": args.dwell,
            "timestep_s": settings.timestep, "integrator": settings.integrator}, last


def run_reversal(args) -> int:
    if not args.approach > 0:
        raise UsageError(f"--approach must be > 0 mm, got {args.approach}")
    if args.ramp is not None and not args.ramp > 0:
        raise UsageError(f"--ramp must be > 0 s, got {args.ramp}")
    if args.at is None and args.points > 30:
        raise UsageError(f"--points must be between 1 and 30, got {args.points}")
    g = load(args)
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        out, first = _reversal(args, g, record=rrd is not None)
        if png is not None:
            from .figures_dynamics import reversal_figure

            reversal_figure(out, png)
        if rrd is not None:
            from sim import write_reversal_rrd

            runs, point, stop_index = first
            write_reversal_rrd(rrd, runs, point, stop_index, recording_id=outputs.run_id,
                               metadata={"run_id": outputs.run_id, "command": outputs.command,
                                         "study": "dynamics reversal", "axis": "x",
                                         "reversal_m": out["reversal_vector_m"][0][0]})
    if args.json:
        dump_json(out)
        return 0
    norm, rest = (np.array(out[k]) for k in ("reversal_error_m", "reversal_after_dwell_m"))
    cf = np.array(out["closed_form_m"], float)
    diff = np.array(out["closed_form_difference"], float)[:, :2]
    print(f"machine {g.name}: reversal error at {len(norm)} points, approach {args.approach:g} mm at "
          f"{REVERSAL_SPEED * 1e3:g} mm/s, {out['ramp_s']:g} s ramps, {out['feedforward']} feedforward"
          + (", backlash " + f"{out['backlash_gap_m'] * 1e6:g} um" if args.backlash else "")
          + (", no gravity" if args.no_gravity else ""))
    print(f"  twin at the stop {norm.min() * 1e6:.3f} .. {norm.max() * 1e6:.3f} um, closed form "
          f"{np.nanmin(cf) * 1e6:.3f} .. {np.nanmax(cf) * 1e6:.3f} um; after {REVERSAL_DWELL:g} s at rest "
          f"{rest.min() * 1e6:.3f} .. {rest.max() * 1e6:.3f} um")
    ok = diff[np.isfinite(diff)]
    missing = diff.size - ok.size
    if ok.size:
        print(f"  twin vs closed form along x, y: median {np.median(ok) * 100:.2f} %, worst {ok.max() * 100:.2f} %, "
              f"{int(np.sum(ok > 0.05))} of {ok.size} above 5 %" + (f" ({missing} without a closed form)" if missing else ""))
    else:
        print(f"  no closed form along x, y ({missing} cases: the unloaded carriages may end inside their gaps)")
    if args.png:
        print(f"figure {args.png}")
    if args.rrd:
        print(f"recording {args.rrd}")
    return 0


def _reversal(args, g, record: bool = False):
    import kinematics as kin
    from errors import backlash_reversal, servo_friction_reversal
    from sim import (REVERSAL_RAMP, ModelSettings, Perturbation, VirtualMachine, inject, mechanism_inertia, reversal,
                     static_load)

    overrides = {"gravity": 0.0} if args.no_gravity else {}
    settings = ModelSettings.from_geometry(g, **overrides)
    gap = g.dynamics.backlash_gap if args.backlash else 0.0
    perturbation = (Perturbation.of(*(inject("em", leg, gap=gap) for leg in "abc")) if gap > 0
                    else Perturbation.none())
    vm = VirtualMachine(g, perturbation, settings=settings)
    pts = kin.measuring_points(g)[:args.points] if args.at is None else np.asarray([args.at], float) * 1e-3
    zs = kin.inverse(g, pts)  # a point outside the workspace: OutOfWorkspace, before any run
    ramp = REVERSAL_RAMP if args.ramp is None else args.ramp
    model_ff = args.feedforward == "model"
    d = args.approach * 1e-3
    stop = np.zeros((len(pts), 3, 3))
    rest = np.zeros((len(pts), 3, 3))
    model = np.zeros((len(pts), 3, 3))
    first = None
    progress = Progress("dynamics reversal")
    for i, (p, z) in enumerate(zip(pts, zs)):
        pose = kin.forward(g, z)
        mass, _ = mechanism_inertia(vm, z)  # leaves vm at rest at z
        tau = static_load(vm)
        for axis in range(3):
            e = np.eye(3)[axis]
            runs = [] if (record and i == 0 and axis == 0) else None
            stop[i, axis], rest[i, axis] = reversal(vm, p, e, d, speed=REVERSAL_SPEED, ramp=ramp, dwell=REVERSAL_DWELL,
                                                    model_feedforward=model_ff, runs=runs)
            if runs is not None:
                first = (runs, p, len(runs[0].times) - int(round(REVERSAL_DWELL / settings.timestep)) - 1)
            model[i, axis] = servo_friction_reversal(g, pose, e, settings.runner_frictionloss, settings.motor_kp,
                                                     joint_coulomb=settings.frame_frictionloss)
            if gap > 0:  # the stop's largest inertial load on each drive: M dz/ds pi v / (2 ramp)
                dz = np.linalg.solve(kin.motor_jacobian(g, pose), e)
                m_a = np.abs(mass @ (dz * vm.slide_positions(np.ones(3)))) * np.pi * REVERSAL_SPEED / (2 * ramp)
                model[i, axis] += backlash_reversal(g, pose, e, gap, tau, settings.runner_frictionloss,
                                                    joint_coulomb=settings.frame_frictionloss, inertial_load=m_a)
        progress(i + 1, len(pts))
    progress.close()
    norm = np.linalg.norm(stop, axis=-1)
    cf = np.linalg.norm(model, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        diff = np.where(cf > 0, np.linalg.norm(stop - model, axis=-1) / cf, np.nan)
    cf = np.where(np.isfinite(cf), cf, np.nan)
    return {"points_m": pts.tolist(), "axes": ["x", "y", "z"], "reversal_error_m": norm.tolist(),
            "reversal_vector_m": stop.tolist(), "reversal_after_dwell_m": np.linalg.norm(rest, axis=-1).tolist(),
            "closed_form_m": [[None if not np.isfinite(x) else float(x) for x in row] for row in cf],
            "closed_form_vector_m": [[None if not np.all(np.isfinite(v)) else v.tolist() for v in row] for row in model],
            "closed_form_difference": [[None if not np.isfinite(x) else float(x) for x in row] for row in diff],
            "approach_m": d, "speed_m_s": REVERSAL_SPEED, "ramp_s": ramp, "dwell_s": REVERSAL_DWELL,
            "feedforward": args.feedforward, "backlash_gap_m": gap, "gravity": not args.no_gravity,
            "solver_tolerance": settings.solver_tolerance,
            "model": "the runners' and the spherical joints' Coulomb friction over the servo stiffness when the "
                     "motion stops (errors.servo_friction_reversal), plus each drive's gap on the side its "
                     "motor pushes the carriage to (errors.backlash_reversal); rigid frame (the frame's "
                     "compliance is not in the twin); after the dwell MuJoCo's soft friction has crept; "
                     "closed_form_difference: |twin - closed form| / |closed form| (null where the closed "
                     "form is 0: along z no leg slides and the frame does not turn; and null with the closed "
                     "form where an unloaded drive's push is below twice the stop's inertial load: its "
                     "carriage may end inside its gap)"}, first
