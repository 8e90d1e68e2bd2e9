"""Sweeps on real data: the cascaded-tanks benchmark (estimation and validation records of
1024 samples at Ts = 4 s, see shared/data/sysid-cascaded-tanks/SOURCE.md). Its slow,
smooth multisine input makes the larger ARX structures badly conditioned: they must be
estimated the way ``qi.arx`` estimates them and labelled by what actually happened."""

import warnings

import numpy as np
import pytest

import quadid as qi
from conftest import regressor
from quadid.cli import read_csv_columns

pytestmark = pytest.mark.data


@pytest.fixture
def tanks(shared_data):
    cols = read_csv_columns(str(shared_data / "sysid-cascaded-tanks" / "dataBenchmark.csv"), ["uEst", "yEst", "uVal", "yVal"])
    est = qi.IdData(cols["yEst"], cols["uEst"], 4.0, output_names=["y"], input_names=["u0"])
    val = qi.IdData(cols["yVal"], cols["uVal"], 4.0, output_names=["y"], input_names=["u0"])
    return est, val


def test_sweep_ranks_what_arx_fits_with_the_same_numbers(tanks):
    est, val = tanks
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qi.QuadidWarning)
        sw = qi.arx_sweep(est, val, na=range(1, 11), nb=range(1, 11), nk=range(1, 7))
    assert len(sw.table) == 600
    counts = sw.status_counts()
    assert set(counts) <= set(qi.ident.SWEEP_STATUSES)
    # Ill-conditioned structures are estimated by QR, not dropped as rank deficient.
    qr_rows = [i for i, r in enumerate(sw.table) if r["solver"] == "qr"]
    assert len(qr_rows) > 100, counts
    assert counts.get("rank_deficient", 0) < 360
    t0 = sw.t0
    for i in qr_rows[::25]:
        r = sw.table[i]
        assert r["cond"] > 1e5
        # The same structure by numpy's SVD least squares on the sweep's common rows.
        X, Y = regressor(est.y, est.u, r["na"], [r["nb"]], [r["nk"]], t0=t0)
        theta, *_ = np.linalg.lstsq(X, Y, rcond=None)
        m = sw.model(i)
        np.testing.assert_allclose(m.params, theta, rtol=1e-5, atol=1e-8 * np.abs(theta).max())
        rss = float(np.sum((Y - X @ theta) ** 2))
        assert r["loss_sweep"] == pytest.approx(rss / len(Y), rel=1e-6)
        assert r["n_sweep"] == len(Y) == sw.n_sweep
    # Every row the sweep calls rank deficient is refused by arx too; every ranked one is fitted.
    for r in sw.table:
        if r["status"] == "rank_deficient":
            with pytest.raises(qi.RankDeficientError):
                qi.arx(est, r["na"], r["nb"], r["nk"])
    # Unstable structures are labelled as such, with their pole radius, and never chosen.
    for r in sw.table:
        if r["status"] == "unstable":
            assert r["max_pole_radius"] >= 1.0
        if r["status"] == "ok":
            assert r["max_pole_radius"] < 1.0
    assert sw.best_row["status"] == "ok"
    # The model's own AIC is on its own rows, the sweep's on the common rows: both labelled.
    assert sw.best.n_obs == len(est.y) - sw.best.t0
    assert sw.best.n_obs > sw.n_sweep or sw.best.t0 == sw.t0
    assert sw.best.info["sweep"]["n_sweep"] == sw.n_sweep
    assert f"AIC (N={sw.best.n_obs})" in sw.best.summary()


def test_validation_pick_is_at_least_the_aic_pick_on_validation(tanks):
    est, val = tanks
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qi.QuadidWarning)
        by_aic = qi.arx_sweep(est, val, na=range(1, 11), nb=range(1, 11), nk=range(1, 7))
        by_val = qi.arx_sweep(est, val, na=range(1, 11), nb=range(1, 11), nk=range(1, 7), criterion="val_fit")
    ranked = [r for r in by_aic.table if r["status"] == "ok" and r["val_fit"] is not None]
    assert by_val.best_row["val_fit"] == pytest.approx(max(r["val_fit"] for r in ranked))
    assert by_val.best_row["val_fit"] >= by_aic.best_row["val_fit"]
    # The structure that validates best is one of the ill-conditioned ones the Gram path alone
    # dropped: it is reached only through the QR fallback.
    assert by_val.best_row["solver"] == "qr" and by_val.best_row["val_fit"] > by_aic.best_row["val_fit"] + 1.0
    # The validation figure of a ranked row is the compare() fit of that row's model.
    i = by_val.best_index
    assert float(qi.compare(by_val.model(i), val)) == pytest.approx(by_val.table[i]["val_fit"], rel=1e-9)


def test_edge_of_grid_warns_with_the_direction(tanks):
    est, _ = tanks
    with pytest.warns(qi.QuadidWarning, match=r"upper bound of the grid; widen the na grid upward"):
        sw = qi.arx_sweep(est, na=[1, 2], nb=[1, 2, 3, 4], nk=[1, 2, 3])
    assert {"order": "na", "value": 2, "bound": "upper", "widen": "upward", "suggest": "na > 2"} in sw.edges
    assert "Warning: the chosen na = 2" in sw.summary()
