"""Prediction-error models on the closed-loop rig (the thesis' model comparison) and on DaISy
data. The rig's gyro noise makes the equation error of the rate loop coloured, which ARMAX
and BJ model and ARX does not; on real data the checks are orderings that the criteria imply
(an OE model minimises the simulation error, ARMAX contains ARX of the same A and B)."""

import warnings

import numpy as np
import pytest

import quadid as qi

# Table 5.15's structures: ARMAX4342 (na nb nc nk), ARMAX3331, ARX10105, ARX221, IV554 (here by
# IV4), BJ23221 (nb nc nd nf nk).
TABLE_5_15 = {
    "ARMAX4342": lambda d: qi.armax(d, 4, 3, 4, 2),
    "ARMAX3331": lambda d: qi.armax(d, 3, 3, 3, 1),
    "ARX10105": lambda d: qi.arx(d, 10, 10, 5),
    "ARX221": lambda d: qi.arx(d, 2, 2, 1),
    "IV554": lambda d: qi.iv4(d, 5, 5, 4),
    "BJ23221": lambda d: qi.bj(d, 2, 3, 2, 2, 1),
}


def _rig(exc, seed):
    a, b = qi.sim.thesis_arx10105()
    r = qi.sim.rig(a, b, 0.004, np.zeros(exc.size), exc, process_noise=0.02, sensor_noise=0.3, seed=seed)
    return qi.IdData(r.rate_measured, r.u, 0.004)


def test_thesis_table_on_the_rig_and_coloured_noise_whiteness():
    prbs = qi.prbs(10, clock=3, amplitude=20.0)
    est = _rig(prbs, 1)
    val = _rig(qi.prbs(10, clock=3, amplitude=20.0, state=77), 2)
    square = _rig(20.0 * np.sign(np.sin(2 * np.pi * 2.0 * 0.004 * np.arange(prbs.size))), 3)
    table = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, fit in TABLE_5_15.items():
            m = fit(est)
            table[name] = {
                "PRBS": float(qi.compare(m, val)),
                "square": float(qi.compare(m, square)),
                "estimation": float(qi.compare(m, est)),
                "white": qi.resid(m, val).white,
            }
    print("\n".join(f"{k:<10} {v}" for k, v in table.items()))
    for row in table.values():
        assert all(np.isfinite(row[c]) for c in ("PRBS", "square", "estimation"))
    # The gyro noise colours the equation error: the low-order ARX residuals fail the
    # whiteness test, the ARMAX residuals (which model C) pass it.
    assert not table["ARX221"]["white"]
    assert table["ARMAX4342"]["white"] and table["ARMAX3331"]["white"]
    # The true-order ARX reproduces the loop far better than ARX221 in simulation.
    assert table["ARX10105"]["PRBS"] > table["ARX221"]["PRBS"] + 50


@pytest.mark.data
def test_daisy_robot_arm_oe_minimises_the_simulation_error(shared_data):
    D = np.loadtxt(shared_data / "sysid-daisy-slicot" / "robot_arm.csv", delimiter=",", skiprows=1)
    d = qi.IdData(D[:, 1], D[:, 0], 1.0)
    est, val = d.split(0.6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        oe = qi.oe(est, 4, 4, 1)
        bj = qi.bj(est, 4, 2, 2, 4, 1)
        am = qi.armax(est, 4, 4, 4, 1)
        ax = qi.arx(est, 4, 4, 1)
    for m in (oe, bj, am):
        r = qi.resid(m, val)
        print(m._orders(), m.method, f"val fit {float(qi.compare(m, val)):.2f} %", r.verdict)
    # OE(4,4,1) minimises the simulation error on est; ARX441 has the same B/A orders, so its
    # simulation fit on est cannot be better.
    assert float(qi.compare(oe, est)) >= float(qi.compare(ax, est)) - 1e-6
    # ARMAX contains ARX(4,4,1) (C = 1) on the same rows: its one-step loss is no larger.
    assert am.noise_variance <= ax.noise_variance * (1 + 1e-9)


@pytest.mark.data
def test_daisy_cd_player_miso_armax_contains_arx(shared_data):
    C = np.loadtxt(shared_data / "sysid-daisy-slicot" / "CD_player_arm.csv", delimiter=",", skiprows=1)
    d = qi.IdData(C[:, 2], C[:, :2], 1.0)
    # The output drifts; without detrending the noise model puts a root of C on the unit circle
    # (an integrator), whose zero initial state then carries the offset through the prediction.
    est, val = (x.detrend("linear") for x in d.split(0.6))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        am = qi.armax(est, 4, [3, 3], 3, [1, 1])
        ax = qi.arx(est, 4, [3, 3], [1, 1])
    r = qi.resid(am, val)
    print(
        f"CD arm ARMAX val fit {float(qi.compare(am, val)):.2f} %, 1-step {float(qi.compare(am, val, horizon=1)):.2f} %",
        r.verdict,
    )
    assert am.noise_variance <= ax.noise_variance * (1 + 1e-9)
    assert float(qi.compare(am, val, horizon=1)) > 50.0
