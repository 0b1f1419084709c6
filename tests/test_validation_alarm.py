"""The sensor-fault alarm on the twin (issue 13): faults injected into the virtual machine, the
false-alarm rate and the detection power against their binomial intervals and the first-order power."""

import numpy as np
import pytest
from scipy import stats

from kinematics import inverse, measuring_points
from sim import Fault, Perturbation, SimInputError, measure_with_fault
from sim.validation import clopper_pearson, fault_roc


@pytest.fixture(scope="module")
def roc(geometry):
    return fault_roc(geometry, machines=60, seed=2, faults=(("laser_bias", (50e-6, 100e-6)), ("laser_dropout", (None,)),
                                                          ("encoder_count", (100e-6,))), alphas=(0.01, 0.1))


def test_a_fault_changes_the_readings_by_itself_alone(geometry):
    """The same machine and random stream with and without a fault: a zero-sized fault changes nothing,
    a laser bias exactly its laser, an encoder count error exactly its encoder, a dropout leaves NaN."""
    z = inverse(geometry, measuring_points(geometry)[:3])
    pert = Perturbation.draw(geometry, "actual", seed=5)
    free = measure_with_fault(geometry, pert, None, z, seed=7)
    for f in (Fault("laser_bias", "a", 0.0), Fault("backlash_jump", "b", 0.0), Fault("encoder_count", "c", 0.0)):
        q = measure_with_fault(geometry, pert, f, z, seed=7)
        assert np.array_equal(q.lasers, free.lasers) and np.array_equal(q.encoders, free.encoders)
    q = measure_with_fault(geometry, pert, Fault("laser_bias", "b", 100e-6), z, seed=7)
    np.testing.assert_allclose(q.lasers - free.lasers, [[0, 100e-6, 0]] * 3, rtol=0, atol=1e-15)
    q = measure_with_fault(geometry, pert, Fault("encoder_count", "a", 5e-6), z, seed=7)
    np.testing.assert_allclose(q.encoders - free.encoders, [[5e-6, 0, 0]] * 3, rtol=0, atol=1e-16)  # rounding of 0.1 m readings
    q = measure_with_fault(geometry, pert, Fault("laser_dropout", "c"), z, seed=7)
    assert np.all(np.isnan(q.lasers[:, 2])) and np.array_equal(q.lasers[:, :2], free.lasers[:, :2])
    for bad in (("laser_bias", "a", None), ("laser_bias", "d", 1e-6), ("backlash_jump", "a", -1e-6),
                ("laser_dropout", "a", 1e-6), ("blocked", "a", 1e-6)):
        with pytest.raises(SimInputError):
            Fault(*bad)


def test_false_alarms_at_their_rate_and_the_chi2_is_chi2_3(roc):
    """Fault-free machines: chi^2 is chi^2(3) in both machines (uncalibrated: every Table 1 source random in
    the alarm's covariance; calibrated: the random parts alone), and the alarm's rate at each alpha lies in
    its 99 % binomial interval of alpha; a dropout is carried (5 readings, 2 dof) at the same rate."""
    for kind, chi2 in roc.chi2_fault_free.items():
        assert stats.kstest(chi2, stats.chi2(3).cdf).pvalue > 1e-3, kind
    for r in roc.rows:
        lo, hi = r["false_alarm_interval"]
        assert lo <= r["alpha"] <= hi, r
        if r["fault"] == "laser_dropout":
            lo, hi = r["power_interval"]
            assert r["dof"] == 2 and lo <= r["alpha"] <= hi, r


def test_detection_power_on_the_twin_against_first_order(roc):
    """Every fault's measured power lies in the 99 % binomial interval of its first-order power (the
    noncentral chi^2 of the fault's bias on the readings). A 100 um laser fault: the calibrated machine
    sees it in every one of 60 machines at 1 % false alarms (first order: >= 0.99999); the uncalibrated
    machine, whose alarm covariance carries the whole Table 1, in about a fifth."""
    for r in roc.rows:
        if r["predicted_power"] is None:
            continue
        lo, hi = clopper_pearson(round(r["power"] * roc.machines), roc.machines)
        assert lo <= r["predicted_power"] <= hi, r
    cal = roc.row("laser_bias", 100e-6, True, 0.01)
    assert cal["power"] == 1.0 and cal["predicted_power"] >= 0.99999
    unc = roc.row("laser_bias", 100e-6, False, 0.01)
    assert 0.1 < unc["predicted_power"] < 0.4 and unc["power"] < 0.5
    d = roc.to_dict()
    assert {"fault", "size_m", "calibrated", "false_alarm_rate", "power"} <= set(d["roc"][0])
    assert set(d["covariance"]) == {"calibrated", "uncalibrated"}


def test_alarm_on_machines_calibrated_on_the_twin(geometry):
    """With the calibration's own covariance (not the geometry known exactly): on two machines, each calibrated
    on the twin and weighted by its own calibration's covariance, the fault-free chi^2 is chi^2(3) over the
    held-out poses (each machine's and pooled), the false alarms at their rate, and a 100 um laser bias is seen
    at every pose at 1 % false alarms."""
    from sim.validation import calibrated_alarm

    cal = calibrated_alarm(geometry, seed=1, poses=200, faults=(("laser_bias", (100e-6,)), ("laser_dropout", (None,))),
                           alphas=(0.01, 0.05), machines=2)
    assert cal.machines == 2 and cal.chi2_fault_free.shape == (400,) and cal.to_dict()["machines"] == 2
    for part in (cal.chi2_fault_free, cal.chi2_fault_free[:200], cal.chi2_fault_free[200:]):
        assert stats.kstest(part, stats.chi2(3).cdf).pvalue > 1e-3
    for r in cal.rows:  # the pooled rates are the machines' mean
        assert len(r["power_per_machine"]) == 2 and np.mean(r["power_per_machine"]) == pytest.approx(r["power"])
        assert np.mean(r["false_alarm_rate_per_machine"]) == pytest.approx(r["false_alarm_rate"])
    assert "each of the 2 machines its own calibration" in cal.covariance
    for r in cal.rows:
        lo, hi = r["false_alarm_interval"]
        assert lo <= r["alpha"] <= hi, r
    bias = [r for r in cal.rows if r["fault"] == "laser_bias" and r["alpha"] == 0.01][0]
    assert bias["power"] == 1.0 and bias["power_interval"][0] > 0.97
    drop = [r for r in cal.rows if r["fault"] == "laser_dropout" and r["alpha"] == 0.05][0]
    assert drop["dof"] == 2 and drop["power_interval"][0] <= 0.05 <= drop["power_interval"][1]
