"""``tetracmm alarm``: the sensor-fault alarm's ROC on the twin (issue 13).

All numerics are in :func:`sim.validation.fault_roc`; this module prints the table (per fault,
size and machine: the false-alarm rate and the power at each alpha, beside the first-order
power) or the JSON (``roc``: a list of ``{fault, size_m, calibrated, alpha, false_alarm_rate,
power, ...}``).
"""

from __future__ import annotations

from .common import UsageError, dump_json, int_at_least, load, seed

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("alarm", help="the sensor-fault alarm on the twin: detection power vs false alarms (ROC)")
    p.add_argument("--values", choices=("design", "actual"), default="actual",
                   help="Table 1 column of the machines (default actual)")
    p.add_argument("--machines", type=int_at_least(10), default=200, metavar="M",
                   help="machines per fault and size, each at one measuring point (default 200)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the machines (default 0)")
    p.add_argument("--calibration", action="store_true",
                   help="also one machine calibrated on the twin (the full calibration with the bore offsets), its "
                        "alarm weighted by the calibration's covariance over 400 held-out poses (JSON key calibration)")
    p.add_argument("--calibration-machines", type=int_at_least(1), default=1, metavar="K",
                   help="with --calibration: K machines (seeds seed..seed+K-1), each calibrated on the twin and its "
                        "alarm weighted by its own calibration's covariance, 400 held-out poses each, pooled "
                        "(default 1)")
    p.add_argument("--json", action="store_true", help="JSON in SI units")
    p.set_defaults(run=run)


def run(args) -> int:
    from sim.validation import calibrated_alarm, fault_roc

    if args.calibration_machines > 1 and not args.calibration:
        raise UsageError("--calibration-machines needs --calibration")
    g = load(args)
    roc = fault_roc(g, values=args.values, machines=args.machines, seed=args.seed)
    calibrated = (calibrated_alarm(g, values=args.values, seed=args.seed, machines=args.calibration_machines)
                  if args.calibration else None)
    if args.json:
        d = roc.to_dict()
        d["calibration"] = None if calibrated is None else calibrated.to_dict()
        dump_json(d)
        return 0
    print(f"sensor-fault alarm: {roc.machines} virtual machines ({roc.values} values, seed {roc.seed}) per fault "
          f"and size; chi^2 of the fused residual (3 dof, 2 after a dropout)")
    for kind, text in roc.covariance.items():
        print(f"  {kind:12s} alarm covariance: {text}")
    alphas = roc.alphas
    head = "  ".join(f"alpha {a:g}: FA / power (1st order)" for a in alphas)
    print(f"\n{'machine':12s} {'fault':14s} {'size':>9s}  {head}")
    keys = dict.fromkeys((r["calibrated"], r["fault"], r["size_m"]) for r in roc.rows)
    for cal, fault, size in keys:
        cells = []
        for a in alphas:
            r = roc.row(fault, size, cal, a)
            pred = "" if r["predicted_power"] is None else f" ({r['predicted_power']:.3f})"
            cells.append(f"{r['false_alarm_rate']:.3f} / {r['power']:.3f}{pred}".ljust(len(f"alpha {a:g}: FA / power (1st order)")))
        size_text = "—" if size is None else f"{size * 1e6:g} um"
        print(f"{'calibrated' if cal else 'uncalibrated':12s} {fault:14s} {size_text:>9s}  " + "  ".join(cells))
    if calibrated is not None:
        k = calibrated.machines
        which = (f"one machine calibrated on the twin (seed {calibrated.seed})" if k == 1 else
                 f"{k} machines calibrated on the twin (seeds {calibrated.seed}..{calibrated.seed + k - 1}), pooled")
        print(f"\n{which}, {calibrated.poses} held-out poses each; alarm covariance: {calibrated.covariance}")
        for r in calibrated.rows:
            if r["alpha"] == 0.01:
                size_text = "—" if r["size_m"] is None else f"{r['size_m'] * 1e6:g} um"
                spread = ""
                if k > 1:
                    fa, pw = r["false_alarm_rate_per_machine"], r["power_per_machine"]
                    spread = f"; per machine FA {min(fa):.4f}..{max(fa):.4f}, power {min(pw):.4f}..{max(pw):.4f}"
                print(f"  {r['fault']:14s} {size_text:>9s}  at 1 % false alarms: FA {r['false_alarm_rate']:.4f}, "
                      f"power {r['power']:.4f} (99 % interval {r['power_interval'][0]:.3f} .. "
                      f"{r['power_interval'][1]:.3f}){spread}")
    return 0
