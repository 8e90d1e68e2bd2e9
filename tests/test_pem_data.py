"""Prediction-error models on the closed-loop rig (the thesis' model comparison) and on DaISy
data. The rig's gyro noise makes the equation error of the rate loop coloured, which ARMAX
and BJ model and ARX does not; on real data the checks are orderings that the criteria imply
(an OE model minimises the simulation error, ARMAX contains ARX of the same A and B)."""

import json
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
    # The thesis' BJ orders with the rig's own delay (the rig's plant is ARX10105, nk = 5): a
    # one-sample delay leaves BJ23221 without the dead time, which no noise model absorbs.
    "BJ23225": lambda d: qi.bj(d, 2, 3, 2, 2, 5),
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
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = {name: fit(est) for name, fit in TABLE_5_15.items()}
        cmp = qi.compare_models(models, {"PRBS": val, "square": square, "estimation": est})
    print("\n" + str(cmp))
    assert cmp.names == list(TABLE_5_15) and cmp.datasets == ["PRBS", "square", "estimation"]
    for row in cmp.rows:
        assert all(row["fit"][c] is not None and np.isfinite(row["fit"][c]) for c in cmp.datasets), row
        # The table's cells are the fits of qi.compare on each set.
        assert row["fit"]["square"] == pytest.approx(float(qi.compare(models[row["name"]], square)), abs=1e-12)
    white = {r["name"]: r["white"]["PRBS"] for r in cmp.rows}
    # The gyro noise colours the equation error: the low-order ARX residuals fail the
    # whiteness test, the ARMAX and BJ residuals (which model the noise) pass it, BJ once its
    # delay is the rig's.
    assert not white["ARX221"]
    assert white["ARMAX4342"] and white["ARMAX3331"] and white["BJ23225"]
    assert cmp.fit("BJ23225", "PRBS") > cmp.fit("BJ23221", "PRBS") + 50
    # The true-order ARX reproduces the loop far better than ARX221 in simulation.
    assert cmp.fit("ARX10105", "PRBS") > cmp.fit("ARX221", "PRBS") + 50
    json.dumps(cmp.to_dict(), allow_nan=False)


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
def test_daisy_cd_player_mimo_armax_contains_arx(shared_data):
    # The 2 x 2 CD-player arm, one MISO model per output.
    C = np.loadtxt(shared_data / "sysid-daisy-slicot" / "CD_player_arm.csv", delimiter=",", skiprows=1)
    for out in (2, 3):
        d = qi.IdData(C[:, out], C[:, :2], 1.0)
        # The outputs drift; without detrending the noise model puts a root of C on the unit
        # circle (an integrator), whose zero initial state then carries the offset through the
        # prediction.
        est, val = (x.detrend("linear") for x in d.split(0.6))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # y2's noise model has a root of C near 0.96 and a flat valley floor: the fit ends
            # on the stall rule (no_progress), not on the iteration limit.
            am = qi.armax(est, 4, [3, 3], 3, [1, 1])
            ax = qi.arx(est, 4, [3, 3], [1, 1])
            cmp = qi.compare_models([am, ax], {"val": val})
            cmp1 = qi.compare_models([am, ax], {"val": val}, horizon=1)
        print(f"CD arm y{out - 1}\n{cmp}\n{cmp1}")
        assert am.noise_variance <= ax.noise_variance * (1 + 1e-9)
        assert cmp1.fit("ARMAX4[3,3]3[1,1]", "val") > 50.0
