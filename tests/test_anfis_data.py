"""ANFIS NARX models on the real nonlinear benchmarks, on their own estimation/validation
splits (shared/data/sysid-cascaded-tanks and sysid-silverbox, see their SOURCE.md): the
free-run RMS error on the validation part beside the best linear ARX of a structure sweep."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import quadid as qi
from quadid import anfis
from quadid.cli import read_csv_columns

pytestmark = pytest.mark.data


def _best_arx(est, val, na, nb, nk):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qi.QuadidWarning)
        sw = qi.arx_sweep(est, val, na=na, nb=nb, nk=nk, criterion="val_fit")
    return sw.best


def test_cascaded_tanks_anfis_beats_linear_arx(shared_data):
    cols = read_csv_columns(str(shared_data / "sysid-cascaded-tanks" / "dataBenchmark.csv"), ["uEst", "yEst", "uVal", "yVal"])
    est = qi.IdData(cols["yEst"], cols["uEst"], 4.0)
    val = qi.IdData(cols["yVal"], cols["uVal"], 4.0)
    arx = _best_arx(est, val, range(1, 5), range(1, 5), range(0, 3))
    c_arx = qi.compare(arx, val)
    # Zero-order consequents: the output is a convex combination of the rule constants, so the
    # free-run recursion stays inside their hull (first-order rules extrapolate linearly once the
    # simulated level leaves the training range and the recursion can diverge). The step is in
    # volts; the levels span about 10 V. The ARX is chosen on the validation data itself.
    m = anfis.narx(est, y_lags=[1, 2], u_lags=[[1]], mfs=2, order=0, epochs=60, step=1.0)
    c = qi.compare(m, val)
    print(f"cascaded tanks, free-run RMS error on yVal: ANFIS {c.rms:.4f} V, best ARX {c_arx.rms:.4f} V")
    assert c.mode == c_arx.mode == "simulation"
    # The overflow saturation at 10 V is a hard nonlinearity no linear model can follow.
    assert c.rms < c_arx.rms, (c.rms, c_arx.rms)
    assert np.isfinite(c.rms) and c.rms < 1.0


def test_silverbox_anfis_and_arx_on_the_arrow(shared_data):
    cols = read_csv_columns(str(shared_data / "sysid-silverbox" / "SNLS80mV.csv"), ["V1", "V2"])
    u, y = np.asarray(cols["V1"]), np.asarray(cols["V2"])
    ts = 2.0**14 / 1e7
    # Estimation on multisine samples, validation on the arrow's first 30 000 samples (inside
    # the estimation amplitude range; the head of the arrow is an extrapolation test).
    est = qi.IdData(y[45_000:85_000], u[45_000:85_000], ts)
    val = qi.IdData(y[:30_000], u[:30_000], ts)
    arx = _best_arx(est, val, range(2, 5), range(1, 5), [0, 1])
    c_arx = qi.compare(arx, val)
    m = anfis.narx(est, y_lags=[1, 2], u_lags=[[1]], mfs=2, epochs=20, step=0.001)
    c = qi.compare(m, val)
    print(
        f"silverbox, free-run RMS error on the arrow (30 000 samples): ANFIS {1e3 * c.rms:.3f} mV, best ARX {1e3 * c_arx.rms:.3f} mV"
    )
    assert np.isfinite(c.rms) and c.rms < 0.01
    assert np.isfinite(c_arx.rms)
