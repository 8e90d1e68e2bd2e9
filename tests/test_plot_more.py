"""quadid.plot for frequency responses, model comparisons, prediction-error sweeps, ANFIS,
step responses and batch fleets: the plotted data are the result's own numbers (read back from
the lines, bars and bands), every axis carries its unit, nothing needs a display."""

from __future__ import annotations

import copy
import io
import math
import os

import numpy as np
import pytest
from matplotlib import image
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from scipy.signal import lfilter

import quadid as qi
from quadid import anfis, logs, plot
from quadid.ident import ModelComparison, PemSweepResult
from test_batch_fleet import FAULT_AT, FAULT_VEHICLE, make_fleet
from test_steps import TS as STEP_TS
from test_steps import A as STEP_A
from test_steps import B as STEP_B
from test_steps import stick

TS = 0.01


@pytest.fixture(scope="module")
def ident():
    rng = np.random.default_rng(5)
    u = np.sign(rng.standard_normal(1000))
    y = np.zeros(1000)
    for k in range(2, 1000):
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.4 * u[k - 1] + 0.05 * rng.standard_normal()
    d = qi.IdData(y, u, TS, units={"y": "deg/s", "u0": "us"})
    est, val = d.split(0.6)
    arx = qi.arx(est, 2, 1, 1)
    armax = qi.armax(est, 2, 1, 1, 1)
    return d, est, val, arx, armax


@pytest.fixture(scope="module")
def net():
    rng = np.random.default_rng(2)
    x = rng.uniform(-1.0, 1.0, (200, 2))
    y = np.sin(2.0 * x[:, 0]) + x[:, 1] ** 2
    return anfis.fit(x[:150], y[:150], mfs=2, epochs=12, check=(x[150:], y[150:]), seed=4)


def _units(a) -> None:
    for label in (a.get_xlabel(), a.get_ylabel()):
        assert "[" in label and label.endswith("]"), label


def _band(coll: PolyCollection, n: int):
    """(x, lower, upper) of a fill_between band over n points (one polygon, no gaps)."""
    v = coll.get_paths()[0].vertices
    fwd = v[1 : n + 1]
    back = v[n + 2 : 2 * n + 2][::-1]
    return fwd[:, 0], fwd[:, 1], back[:, 1]


# -- frequency responses ----------------------------------------------------------------------


def test_bode_of_a_model_draws_its_magnitude_phase_and_sd_band(ident):
    d, est, val, arx, armax = ident
    fr = arx.freqresp()
    a_m, a_p = fr.plot()
    g = fr.response
    # independent of FrequencyResponse's own properties: dB and unwrapped degrees from G
    mag_db = 20.0 * np.log10(np.abs(g))
    ph = np.degrees(np.unwrap(np.angle(g)))
    (lm,) = a_m.get_lines()
    (lp,) = a_p.get_lines()
    np.testing.assert_array_equal(lm.get_xdata(), fr.w)
    np.testing.assert_allclose(lm.get_ydata(), mag_db, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lp.get_ydata(), ph, rtol=0, atol=1e-10)
    sd_db = (20.0 / math.log(10.0)) * fr.sd_mag / np.abs(g)
    assert np.all(sd_db > 0)
    x, lo, hi = _band(a_m.collections[0], fr.w.size)
    np.testing.assert_allclose(x, fr.w)
    np.testing.assert_allclose(lo, mag_db - 3.0 * sd_db, atol=1e-10)
    np.testing.assert_allclose(hi, mag_db + 3.0 * sd_db, atol=1e-10)
    x, lo, hi = _band(a_p.collections[0], fr.w.size)
    np.testing.assert_allclose(hi - lo, 6.0 * np.degrees(fr.sd_phase), atol=1e-10)
    for a in (a_m, a_p):
        assert a.get_xscale() == "log" and a.get_xlabel() == "frequency [rad/s]"
    assert a_m.get_ylabel() == "magnitude [dB]" and a_p.get_ylabel() == "phase [deg]"
    assert "20 log10" in plot.caption(a_m)
    # k = 1: the band is a third as wide
    a_m1, _ = plot.bode(fr, k=1.0)
    _, lo1, hi1 = _band(a_m1.collections[0], fr.w.size)
    np.testing.assert_allclose(hi1 - lo1, 2.0 * sd_db, atol=1e-10)


def test_bode_of_a_model_without_covariance_has_no_band(ident):
    d, est, val, arx, armax = ident
    fr = qi.FrequencyResponse(arx.freqresp().w, arx.freqresp().response, TS)  # no sd given
    a_m, a_p = plot.bode(fr)
    assert len(a_m.collections) == 0 and len(a_p.collections) == 0
    np.testing.assert_allclose(a_m.get_lines()[0].get_ydata(), 20.0 * np.log10(np.abs(fr.response)), atol=1e-12)


def test_bode_of_a_spectral_estimate_adds_its_coherence(ident):
    d, est, val, arx, armax = ident
    sp = qi.spa(est)
    axs = sp.plot()
    assert len(axs) == 3
    a_m, a_p, a_c = axs
    np.testing.assert_allclose(a_m.get_lines()[0].get_ydata(), 20.0 * np.log10(np.abs(sp.response)), atol=1e-12)
    np.testing.assert_array_equal(a_c.get_lines()[0].get_ydata(), sp.coherence)
    np.testing.assert_array_equal(a_c.get_lines()[0].get_xdata(), sp.w)
    assert a_c.get_ylabel() == "coherence [-]" and a_c.get_xscale() == "log"
    assert len(a_m.collections) == 1  # spa has an sd band
    assert "Coherence" in plot.caption(axs)
    # the ETFE carries no coherence: two panels
    assert len(qi.etfe(est).plot()) == 2


def test_bode_overlay_draws_the_model_over_the_estimate(ident):
    d, est, val, arx, armax = ident
    sp = qi.spa(est)
    a_m, a_p = plot.bode_overlay(arx, sp)
    lines = a_m.get_lines()
    assert len(lines) == 2
    np.testing.assert_allclose(lines[0].get_ydata(), 20.0 * np.log10(np.abs(sp.response)), atol=1e-12)
    g = arx.freqresp(sp.w).response
    np.testing.assert_array_equal(lines[1].get_xdata(), sp.w)
    np.testing.assert_allclose(lines[1].get_ydata(), 20.0 * np.log10(np.abs(g)), atol=1e-12)
    np.testing.assert_allclose(a_p.get_lines()[1].get_ydata(), np.degrees(np.unwrap(np.angle(g))), atol=1e-10)
    labels = [t.get_text() for t in a_m.get_legend().get_texts()]
    assert "spa" in labels and "model" in labels
    # a model's FrequencyResponse is accepted as the model, but not as the estimate
    a_m2, _ = plot.bode_overlay(arx.freqresp(sp.w), sp)
    np.testing.assert_allclose(a_m2.get_lines()[1].get_ydata(), lines[1].get_ydata())
    with pytest.raises(qi.InvalidParameterError):
        plot.bode_overlay(arx, arx.freqresp())
    with pytest.raises(qi.InvalidParameterError):
        plot.bode(sp, k=-1.0)


# -- model comparison and prediction-error sweep ---------------------------------------------


def test_model_comparison_bars_are_the_fits(ident):
    d, est, val, arx, armax = ident
    cmp = qi.compare_models({"arx": arx, "armax": armax}, {"val": val, "est": est})
    ax = cmp.plot()
    bars = ax.patches
    assert len(bars) == 4
    heights = np.array([b.get_height() for b in bars]).reshape(2, 2)  # model x data set
    for j, name in enumerate(("arx", "armax")):
        for c, ds in enumerate(("val", "est")):
            assert heights[j, c] == pytest.approx(float(qi.compare(cmp_model(name, arx, armax), {"val": val, "est": est}[ds])))
    centres = np.array([b.get_x() + b.get_width() / 2 for b in bars]).reshape(2, 2)
    np.testing.assert_allclose(centres.mean(axis=0), [0.0, 1.0])  # one group per data set
    assert [t.get_text() for t in ax.get_xticklabels()] == ["val", "est"]
    assert ax.get_ylabel() == "fit [%]"
    _units(ax)
    # a diverged cell: no bar there, a "-" label
    rows = copy.deepcopy(cmp.rows)
    rows[1]["fit"]["est"] = None
    ax2 = ModelComparison(rows, cmp.datasets, None, cmp.max_lag, cmp.confidence).plot()
    assert math.isnan(ax2.patches[3].get_height())
    assert "diverged" in [t.get_text() for t in ax2.texts]
    html = cmp._repr_html_()
    assert "ModelComparison" in html and "<table" in html


def cmp_model(name, arx, armax):
    return arx if name == "arx" else armax


def _pem_table():
    rows = []
    for na in (1, 2, 3):
        for nc in (1, 2):
            d = na + 1 + nc
            rows.append(
                dict(
                    na=na, nb=1, nc=nc, nd=0, nf=0, nk=1, n_params=d, loss=0.01 * d, aic=-500.0 + (na - 2) ** 2 * 10 + 2 * d,
                    fpe=0.01, n_obs=600, val_fit=80.0 + na, status="ok", reason="", termination="converged", gap=0.0,
                )
            )  # fmt: skip
    rows[5]["status"] = "unstable"  # not rankable with require_stable
    rows[4]["status"] = "failed"
    rows[4]["aic"] = None
    return rows


def test_pem_sweep_draws_the_rankable_structures_and_marks_the_choice(ident):
    d, est, val, arx, armax = ident
    table = _pem_table()
    rankable = [r for r in table if r["status"] == "ok"]
    bi = table.index(min(rankable, key=lambda r: (r["aic"], r["n_params"])))
    sw = PemSweepResult(table, armax, bi, "armax", "aic", True)
    ax = sw.plot()
    pts, star = ax.get_lines()[:2]
    np.testing.assert_array_equal(pts.get_xdata(), [r["n_params"] for r in rankable])
    np.testing.assert_array_equal(pts.get_ydata(), [r["aic"] for r in rankable])
    assert (star.get_xdata()[0], star.get_ydata()[0]) == (table[bi]["n_params"], table[bi]["aic"])
    assert table[bi]["na"] == 2 and table[bi]["nc"] == 1  # the minimum of the synthetic AIC
    assert "chosen na=2 nb=1 nc=1 nk=1" in [t.get_text() for t in ax.get_legend().get_texts()]
    assert ax.get_ylabel() == "aic [-]"
    _units(ax)
    # the registry's second figure: the chosen model's poles
    figs = plot.figures(sw)
    assert len(figs) == 2
    np.testing.assert_allclose(np.sort_complex(armax.poles()).real, np.sort(figs[1].get_lines()[1].get_xdata()))
    assert "PemSweepResult" in sw._repr_html_()


# -- ANFIS ----------------------------------------------------------------------------------


def test_membership_functions_after_and_before_training(net):
    axs = net.plot()
    assert len(axs) == 2
    init = net.info["initial_mfs"]
    assert not np.allclose(np.asarray(init[0]), net.mfs[0])  # training moved the premises
    for i, a in enumerate(axs):
        lines = a.get_lines()
        assert len(lines) == 4  # 2 trained, 2 initial
        x = lines[0].get_xdata()
        for j, (c, s) in enumerate(net.mfs[i]):
            np.testing.assert_allclose(lines[j].get_ydata(), np.exp(-((x - c) ** 2) / s**2), atol=1e-15)
            assert lines[j].get_linestyle() == "-"
        for j, (c, s) in enumerate(init[i]):
            np.testing.assert_allclose(lines[2 + j].get_ydata(), np.exp(-((x - c) ** 2) / s**2), atol=1e-15)
            assert lines[2 + j].get_linestyle() == "--"
        # the drawn range covers every centre +- 3 sigma
        cs = np.vstack([net.mfs[i], np.asarray(init[i])])
        assert x.min() <= (cs[:, 0] - 3 * np.abs(cs[:, 1])).min() + 1e-12
        assert x.max() >= (cs[:, 0] + 3 * np.abs(cs[:, 1])).max() - 1e-12
        assert a.get_ylabel() == "membership [-]" and a.get_xlabel() == f"{net.input_names[i]} [input unit]"
    assert "dashed: before training" in plot.caption(axs)


def test_a_model_without_initial_premises_draws_the_trained_ones_only():
    m = anfis.AnfisModel("triangular", [[[-1.0, 0.0, 1.0], [0.0, 1.0, 2.0]]], [[0], [1]], [[1.0, 0.0], [2.0, 0.0]])
    (a,) = [plot.anfis_mfs(m)]
    lines = a.get_lines()
    assert len(lines) == 2
    x = lines[0].get_xdata()
    np.testing.assert_allclose(lines[0].get_ydata(), np.clip(1.0 - np.abs(x), 0.0, 1.0), atol=1e-15)
    np.testing.assert_allclose(lines[1].get_ydata(), np.clip(1.0 - np.abs(x - 1.0), 0.0, 1.0), atol=1e-15)
    with pytest.raises(qi.InvalidParameterError, match="no training history"):
        plot.anfis_history(m)


def test_mf_values_against_their_definitions():
    x = np.array([-2.0, -1.0, 0.0, 0.5, 1.0, 3.0])
    np.testing.assert_allclose(plot.mf_values("bell", [1.0, 2.0, 0.0], x), 1.0 / (1.0 + np.abs(x) ** 4.0))
    np.testing.assert_allclose(plot.mf_values("trapezoidal", [-1.0, 0.0, 0.5, 1.0], x), [0, 0, 1, 1, 0, 0])
    np.testing.assert_allclose(plot.mf_values("trapezoidal", [-2.0, 0.0, 0.5, 1.0], x), [0, 0.5, 1, 1, 0, 0])
    np.testing.assert_allclose(plot.mf_values("gaussian", [0.0, 2.0], x), np.exp(-(x**2) / 4.0))


def test_rmse_history_with_the_kept_epoch_marked(net):
    ax = plot.anfis_history(net)
    tr, ck, star = ax.get_lines()[:3]
    np.testing.assert_array_equal(tr.get_ydata(), net.history["rmse_train"])
    np.testing.assert_array_equal(ck.get_ydata(), net.history["rmse_check"])
    np.testing.assert_array_equal(tr.get_xdata(), np.arange(12))
    best = int(np.argmin(net.history["rmse_check"]))
    assert net.best_epoch == best
    assert star.get_xdata()[0] == best and star.get_ydata()[0] == net.history["rmse_check"][best]
    assert star.get_ydata()[0] == pytest.approx(net.rmse_check)
    assert ax.get_xlabel() == "epoch [-]" and ax.get_ylabel() == "RMSE [y unit]"
    assert plot.figures(net)[1].get_lines()[0].get_ydata().tolist() == net.history["rmse_train"].tolist()


def test_narx_model_draws_its_network(ident):
    d, est, val, arx, armax = ident
    nx = anfis.narx(est, (1,), ((1,),), epochs=3, check=val, seed=1)
    axs = nx.plot()
    assert [a.get_xlabel() for a in axs] == [f"{n} [input unit]" for n in nx.network.input_names]
    c, s = nx.network.mfs[0][0]
    x = axs[0].get_lines()[0].get_xdata()
    np.testing.assert_allclose(axs[0].get_lines()[0].get_ydata(), np.exp(-((x - c) ** 2) / s**2), atol=1e-15)
    np.testing.assert_array_equal(plot.anfis_history(nx).get_lines()[0].get_ydata(), nx.network.history["rmse_train"])
    assert "NarxModel" in nx._repr_html_()


def test_selection_draws_every_tried_set_by_stage(ident):
    d, est, val, arx, armax = ident
    sel = anfis.select_inputs(d, y_lags=range(1, 3), u_lags=range(1, 3), max_inputs=2, epochs=1)
    ax = sel.plot()
    pts, star = ax.get_lines()[:2]
    np.testing.assert_array_equal(pts.get_xdata(), [r["stage"] for r in sel.table])
    np.testing.assert_array_equal(pts.get_ydata(), [r["rmse_check"] for r in sel.table])
    # forward selection: the selected set is the best of the last stage
    assert sorted({r["stage"] for r in sel.table}) == [0, 1]  # stages count from 0
    last = [r for r in sel.table if r["stage"] == 1]
    best = min(last, key=lambda r: r["rmse_check"])
    assert sorted(best["inputs"]) == sorted(sel.selected)
    assert (star.get_xdata()[0], star.get_ydata()[0]) == (1, best["rmse_check"])
    assert len(sel.table) == 4 + 3  # 4 candidates at stage 1, 3 remaining at stage 2
    _units(ax)
    html = sel._repr_html_()
    assert "Selection" in html and "anfis_selection" in html
    assert sel.to_dict()["selected"] == sel.selected


# -- step response --------------------------------------------------------------------------


def test_step_response_draws_the_mean_the_spread_and_the_metrics():
    r = stick(5000, 3)
    d = qi.IdData(lfilter(STEP_B, STEP_A, r), r, STEP_TS)
    sr = logs.step_response(d)
    ax = sr.plot()
    mean = ax.get_lines()[0]
    np.testing.assert_array_equal(mean.get_xdata(), STEP_TS * np.arange(sr.response.size))
    np.testing.assert_array_equal(mean.get_ydata(), sr.response)
    x, lo, hi = _band(ax.collections[0], sr.response.size)
    np.testing.assert_allclose(lo, sr.response - sr.spread, atol=1e-12)
    np.testing.assert_allclose(hi, sr.response + sr.spread, atol=1e-12)
    # rise span: from the first 10 % crossing (linear interpolation) for rise_time seconds
    k = int(np.argmax(sr.response >= 0.1 * sr.final_value))
    t, y = sr.t, sr.response
    t10 = t[k - 1] + (0.1 * sr.final_value - y[k - 1]) * (t[k] - t[k - 1]) / (y[k] - y[k - 1])
    (span,) = ax.patches
    x0, x1 = span.get_x(), span.get_x() + span.get_width()
    assert x0 == pytest.approx(t10, rel=1e-12) and x1 == pytest.approx(t10 + sr.rise_time, rel=1e-12)
    peak = next(ln for ln in ax.get_lines() if ln.get_label().startswith("peak"))
    assert (peak.get_xdata()[0], peak.get_ydata()[0]) == (sr.peak_time, sr.peak)
    assert f"overshoot {sr.overshoot:.1f} %" in peak.get_label()
    assert 100.0 * (sr.peak - sr.final_value) / sr.final_value == pytest.approx(sr.overshoot, rel=1e-9)
    assert ax.get_xlabel() == "time [s]" and ax.get_ylabel() == "unit-step response [-]"
    assert "StepResponse" in sr._repr_html_()


# -- batch fleet ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("fleet"))
    make_fleet(root, vehicles=3, flights=FAULT_AT + 2, n=600)
    spec = qi.batch.Spec(axes=["roll"], na=range(2, 5), nb=range(1, 4), nk=(1,))
    return qi.batch.run([root], spec, catalog=os.path.join(root, "c.sqlite"), workers=2, progress=False)


def test_fleet_distributions_per_vehicle_with_the_flagged_logs(batch):
    rows = batch.rows()
    axs = batch.plot()
    # vibration strength is not known without accelerometer data: its panel is left out
    assert [a.get_ylabel() for a in axs] == ["dc_gain [rad/s per unit setpoint]", "bandwidth_hz [Hz]", "dominant_hz [Hz]"]
    a = axs[0]
    assert [t.get_text() for t in a.get_xticklabels()] == [f"veh{v}\nroll" for v in range(3)]
    flagged = {f["path"] for f in batch.summary()["flagged"] if f["figure"] == "dc_gain"}
    # the faulty vehicle's logs after the fault, and no other
    assert flagged == {r["path"] for r in rows if r["vehicle"] == f"veh{FAULT_VEHICLE}" and int(r["path"][-7:-4]) >= FAULT_AT}
    lines = a.get_lines()
    for v in range(3):
        vals = sorted(r["dc_gain"] for r in rows if r["vehicle"] == f"veh{v}")
        good = sorted(r["dc_gain"] for r in rows if r["vehicle"] == f"veh{v}" and r["path"] not in flagged)
        drawn = [ln for ln in lines if ln.get_marker() == "o" and np.all(ln.get_xdata() == v)]
        assert len(drawn) == 1 and sorted(drawn[0].get_ydata()) == good
        box = a.patches[v]
        assert box.get_y() == pytest.approx(np.quantile(vals, 0.25), rel=1e-12)
        assert box.get_y() + box.get_height() == pytest.approx(np.quantile(vals, 0.75), rel=1e-12)
        med = [ln for ln in lines if ln.get_marker() in ("None", "") and np.allclose(ln.get_xdata(), [v - 0.25, v + 0.25])]
        assert med[0].get_ydata()[0] == pytest.approx(np.median(vals), rel=1e-12)
    red = [ln for ln in lines if ln.get_marker() == "x"]
    assert len(red) == 1 and np.all(red[0].get_xdata() == FAULT_VEHICLE)
    assert sorted(red[0].get_ydata()) == sorted(r["dc_gain"] for r in rows if r["path"] in flagged)
    # a figure asked for explicitly is drawn even when empty; the catalogue draws the same panels
    a_v = plot.fleet(batch, figures=["vib_strength"])
    assert a_v.get_ylabel() == "vib_strength [g]"
    with qi.batch.open(batch.catalog) as cat:
        np.testing.assert_array_equal(cat.plot()[0].get_lines()[0].get_ydata(), lines[0].get_ydata())
    assert "BatchResult" in batch._repr_html_()


# -- registry -------------------------------------------------------------------------------


def test_the_new_kinds_are_registered_and_draw_on_given_axes(ident, net):
    for name in (
        "quadid.ident.FrequencyResponse",
        "quadid.ident.ModelComparison",
        "quadid.ident.PemSweepResult",
        "quadid.anfis.AnfisModel",
        "quadid.anfis.NarxModel",
        "quadid.anfis.Selection",
        "quadid.logs.StepResponse",
        "quadid.batch.BatchResult",
        "quadid.batch.Catalog",
    ):
        assert name in plot.kinds()
    d, est, val, arx, armax = ident
    fig = Figure()
    axs = list(fig.subplots(2, 1))
    assert arx.freqresp().plot(ax=axs) == axs
    assert len(axs[0].get_lines()) == 1
    with pytest.raises(qi.InvalidParameterError):
        net.plot(ax=axs[0])  # two inputs: two panels


def test_every_new_figure_renders_to_png(ident, net, batch):
    d, est, val, arx, armax = ident
    r = stick(3000, 5)
    sr = logs.step_response(qi.IdData(lfilter(STEP_B, STEP_A, r), r, STEP_TS))
    cmp = qi.compare_models([arx, armax], {"val": val})
    sw = PemSweepResult(_pem_table(), armax, 0, "armax", "aic", True)
    # one Bode figure (log axes are matplotlib's slowest to lay out): the estimate's, with coherence
    objs = [qi.spa(est), cmp, sw, net, sr, batch]
    n = 0
    for obj in objs:
        for axs in plot.figures(obj):
            fig = (axs[0] if isinstance(axs, list) else axs).figure
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=30)
            px = image.imread(io.BytesIO(buf.getvalue()), format="png")
            assert px.shape[0] > 50 and float(px[..., :3].std()) > 0.05
            n += 1
    assert n == 1 + 1 + 2 + 2 + 1 + 1  # Bode, comparison, sweep and its poles, MFs and history, step, fleet


def test_a_fleet_report_lists_the_flagged_and_failed_logs(batch, tmp_path):
    # The batch's fleet report: one page with the fleet figure, every flagged log with the figure
    # that deviates, and every failed log with its stage; the catalogue gives the same page.
    flagged = batch.summary()["flagged"]
    assert flagged
    html = open(qi.report(batch, path=tmp_path / "fleet.html", title="fleet"), encoding="utf-8").read()
    assert html.count("<figure class='qi-figure'") == 1
    for f in flagged:
        assert f"{f['path']} ({f['vehicle']}, {f['axis']}): {f['figure']} = {f['value']:.4g}" in html
    for f in batch.failures:
        assert f"failed: {f['path']} at stage {f['stage']}" in html
    with qi.batch.open(batch.catalog) as cat:
        html2 = open(qi.report(cat, path=tmp_path / "fleet2.html"), encoding="utf-8").read()
    assert all(f["path"] in html2 for f in flagged)
