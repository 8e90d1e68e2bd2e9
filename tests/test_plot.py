"""quadid.plot: figures drawn without a display, whose plotted data are the result's numbers."""

from __future__ import annotations

import io
import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from matplotlib import image
from matplotlib.figure import Figure

import quadid as qi
from quadid import calib, greybox, plot, tune, vibration
from quadid import sim as qsim

TS = 0.01


@pytest.fixture(scope="module")
def ident():
    rng = np.random.default_rng(11)
    u = np.sign(rng.standard_normal(1000))
    y = np.zeros(1000)
    for k in range(2, 1000):
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.4 * u[k - 1] + 0.05 * rng.standard_normal()
    d = qi.IdData(y, u, TS, units={"y": "deg/s", "u0": "us"})
    est, val = d.split(0.6)
    sw = qi.arx_sweep(est, val, na=range(1, 4), nb=range(1, 4), nk=range(1, 3))
    return d, est, val, sw


def _png(fig) -> np.ndarray:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=50)
    return image.imread(io.BytesIO(buf.getvalue()), format="png")


def test_importing_quadid_does_not_import_matplotlib():
    code = "import sys, quadid; assert 'matplotlib' not in sys.modules; quadid.plot; assert 'matplotlib' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_known_plot_has_the_expected_png_size_and_is_not_empty(ident):
    d, est, val, sw = ident
    ax = plot.compare(sw.best, val)
    fig = ax.figure
    assert isinstance(fig, Figure)
    px = _png(fig)
    # 7 x 3.2 inches at 50 dpi
    assert px.shape[:2] == (160, 350)
    rgb = px[..., :3]
    assert float(np.mean(np.any(rgb < 0.8, axis=-1))) > 0.05  # lines and text, not a blank canvas
    assert float(rgb.std()) > 0.1


def test_compare_draws_the_measured_output_and_the_simulation_with_the_fit_in_the_legend(ident):
    d, est, val, sw = ident
    ax = plot.compare(sw.best, val)
    measured, simulated = ax.get_lines()[:2]
    np.testing.assert_array_equal(measured.get_ydata(), val.y)
    np.testing.assert_allclose(measured.get_xdata(), val.time)
    np.testing.assert_array_equal(simulated.get_ydata(), sw.best.predict(val, horizon=None))
    fit = float(qi.compare(sw.best, val))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"simulated (fit {fit:.2f} %)" in labels
    assert ax.get_xlabel() == "time [s]" and ax.get_ylabel() == "y [deg/s]"
    ax5 = plot.compare(sw.best, val, horizon=5)
    np.testing.assert_array_equal(ax5.get_lines()[1].get_ydata(), sw.best.predict(val, horizon=5))
    assert "5-step predicted" in ax5.get_legend().get_texts()[1].get_text()


def test_resid_plots_the_correlations_and_the_confidence_band(ident):
    d, est, val, sw = ident
    r = qi.resid(sw.best, val, max_lag=20)
    a1, a2 = plot.resid(r)
    np.testing.assert_array_equal(a1.get_lines()[0].get_ydata(), r.autocorr)
    np.testing.assert_array_equal(a2.get_lines()[0].get_ydata(), r.crosscorr)
    np.testing.assert_array_equal(a2.get_lines()[0].get_xdata(), np.arange(-20, 21))
    # The band (a rectangle in data y) spans exactly +-bound = z / sqrt(N).
    band = a1.patches[0]
    assert band.get_y() == pytest.approx(-r.bound) and band.get_height() == pytest.approx(2 * r.bound)
    assert "99 %" in a1.get_legend().get_texts()[-1].get_text()


def test_sweep_marks_the_chosen_structure(ident):
    d, est, val, sw = ident
    ax = plot.sweep(sw)
    pts, star = ax.get_lines()[:2]
    ok = [r for r in sw.table if r["status"] == "ok"]
    np.testing.assert_array_equal(pts.get_xdata(), [r["n_params"] for r in ok])
    np.testing.assert_array_equal(pts.get_ydata(), [r["aic_sweep"] for r in ok])
    assert star.get_xdata()[0] == sw.best_row["n_params"] and star.get_ydata()[0] == sw.best_row["aic_sweep"]
    assert "AIC" in plot.caption(ax)


def test_poles_and_zeros_are_the_roots_of_the_polynomials(ident):
    d, est, val, sw = ident
    m = qi.arx(est, 2, 2, 1)
    ax = plot.poles(m)
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    p = lines["2 poles"]
    np.testing.assert_allclose(np.sort_complex(p.get_xdata() + 1j * p.get_ydata()), np.sort_complex(np.roots(m.a)))
    z = lines["1 zeros (input 0)"]
    b = np.trim_zeros(np.asarray(m.b, dtype=float).ravel(), "f")
    np.testing.assert_allclose(z.get_xdata() + 1j * z.get_ydata(), np.roots(b))


def test_iddata_marks_experiments_and_gaps():
    a = qi.IdData(np.arange(50.0), np.ones(50), 0.1)
    b = qi.IdData(np.arange(30.0), np.zeros(30), 0.1, t_start=10.0)
    ay, au = plot.iddata(qi.IdData.merge(a, b))
    xs = [ln.get_xdata() for ln in ay.get_lines() if ln.get_linestyle() == "-"]
    np.testing.assert_allclose(xs[0], 0.1 * np.arange(50))
    np.testing.assert_allclose(xs[1], 10.0 + 0.1 * np.arange(30))
    # The gap between 4.9 s and 10 s is shaded in both panels.
    for ax in (ay, au):
        spans = [(p.get_x(), p.get_x() + p.get_width()) for p in ax.patches]
        assert any(np.isclose(lo, 4.9) and np.isclose(hi, 10.0) for lo, hi in spans), spans
    assert au.get_xlabel() == "time [s]"


def test_calibration_norms_are_the_raw_and_corrected_norms():
    ex = qsim.accel_session(24, seed=3)
    cal = calib.accelerometer(ex.means, g=1.0, model="9")
    ax = cal.plot(ex.means)
    raw, corr = ax.get_lines()[:2]
    np.testing.assert_allclose(raw.get_ydata(), np.linalg.norm(ex.means, axis=1))
    np.testing.assert_allclose(corr.get_ydata(), np.linalg.norm(cal.apply(ex.means), axis=1))
    # The legend's RMS is the calibration's own RMSE after (eq 3.5).
    assert f"{cal.rmse_after:.3g}" in ax.get_legend().get_texts()[1].get_text()


def test_the_ellipsoid_is_the_fitted_surface():
    ex = qsim.mag_session(duration=20.0, seed=4)
    cal = calib.magnetometer(ex.mag, field_norm=float(ex.truth["field_norm"]))
    ax = cal.plot_ellipsoid(ex.mag)
    assert ax.name == "3d"
    wire = ax.collections[0]
    pts = np.concatenate([seg for seg in wire._segments3d])
    # Every wireframe vertex satisfies |M (x - b)| = H.
    np.testing.assert_allclose(np.linalg.norm((pts - cal.offset) @ cal.matrix.T, axis=1), cal.field_norm, rtol=1e-9)
    assert f"{cal.coverage:.2f}" in ax.get_title()


def test_vibration_figures_carry_the_report_numbers():
    bal = qsim.balancing_runs(duration=6.0, seed=5)
    runs = {m: {c: bal.data[f"{c}/{m}"] for c in ("before", "after")} for m in ("m1", "m2", "m3", "m4")}
    rep = vibration.balance_report(runs, 1000.0)
    ax = rep.plot()
    heights = [p.get_height() for p in ax.patches]
    want = [rep.value(m, c) for c in ("before", "after") for m in ("m1", "m2", "m3", "m4", "total")]
    np.testing.assert_allclose(heights, want)
    st = vibration.strength(bal.data["before/m1"], 1000.0, window=1.0)
    ax = st.plot()
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), st.mean)
    f, pxx = vibration.welch(np.linalg.norm(bal.data["before/m1"], axis=1), 1000.0, nperseg=1024)
    pk = vibration.peaks(f, pxx, n=3)
    ax = pk.plot(f, pxx)
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), np.maximum(pxx, np.finfo(float).tiny))
    np.testing.assert_allclose(ax.get_lines()[1].get_xdata(), pk.freqs)
    assert ax.get_yscale() == "log" and ax.get_xlabel() == "frequency [Hz]"


def test_tuning_figures():
    a, b = qsim.thesis_arx10105()
    res = tune.pid_cascade((a, b, 0.004), population=6, generations=3, seed=1, t_end=2.0)
    ax = res.plot()
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), [h["best"] for h in res.history])
    a1, a2 = res.plot_response()
    np.testing.assert_array_equal(a1.get_lines()[1].get_ydata(), res.response.angle)
    np.testing.assert_array_equal(a2.get_lines()[1].get_ydata(), res.response.rate)
    assert a1.get_ylabel() == "angle [deg]" and a2.get_ylabel() == "rate [deg/s]"
    lq = tune.lqr(*tune.hover_axis(0.0124)[:2], np.diag([100.0, 30.0]), 1.0, ts=0.004)
    ax = lq.plot()
    p = [ln for ln in ax.get_lines() if ln.get_marker() == "x"][0]
    np.testing.assert_allclose(np.sort_complex(p.get_xdata() + 1j * p.get_ydata()), np.sort_complex(lq.poles.ravel()))


def test_greybox_and_simulation_figures():
    stand = qsim.thrust_stand(seed=2)
    bed = greybox.test_bed(stand.speed, stand.thrust, stand.torque, groups=stand.level)
    a1, a2 = bed.plot()
    np.testing.assert_array_equal(a1.get_lines()[0].get_ydata(), bed.kt_fit.y)
    xs = a1.get_lines()[1].get_xdata()
    np.testing.assert_allclose(a1.get_lines()[1].get_ydata(), bed.kt * xs)
    assert a1.get_xlabel() == "w^2 [(rad/s)^2]" and a2.get_ylabel() == "drag torque [N m]"
    bf = qsim.bifilar_run("roll", duration=5.0, seed=1)
    axs = bf.plot(keys=["angle"])
    np.testing.assert_array_equal(axs.get_lines()[0].get_ydata(), bf.data["angle"])
    assert axs.get_ylabel() == "angle [rad]"
    n = 500
    run = qsim.rig(*qsim.thesis_arx10105(), 0.004, np.zeros(n), np.sign(np.sin(np.arange(n) / 7.0)))
    axs = run.plot()
    np.testing.assert_array_equal(axs[2].get_lines()[0].get_ydata(), run.u)


def test_filter_figures():
    from quadid import filters

    rng = np.random.default_rng(0)
    x = np.sin(2 * np.pi * 3.0 * np.arange(2000) / 250.0) + 0.01 * rng.standard_normal(2000)
    prop = filters.propose_cutoffs(x, 250.0)
    ax = prop.plot()
    v = [ln.get_xdata()[0] for ln in ax.get_lines()[1:3]]
    assert v == pytest.approx([prop.f_max, prop.cutoff])
    ax = plot.attitude(np.column_stack([x, 2 * x]), 0.004)
    np.testing.assert_array_equal(ax.get_lines()[1].get_ydata(), 2 * x)


def test_drawing_into_given_axes_and_refusing_wrong_ones(ident):
    d, est, val, sw = ident
    fig = Figure()
    ax = fig.add_subplot(1, 1, 1)
    assert plot.sweep(sw, ax=ax) is ax
    with pytest.raises(qi.InvalidParameterError, match="sequence of 2"):
        plot.resid(qi.resid(sw.best, val), ax=ax)
    axs = fig.subplots(2, 1)
    assert plot.resid(qi.resid(sw.best, val), ax=axs) == list(axs)
    with pytest.raises(qi.InvalidParameterError, match="3-D"):
        plot.ellipsoid(calib.magnetometer(qsim.mag_session(duration=20.0, seed=1).mag), np.ones((5, 3)), ax=ax)


def test_every_figure_has_units_on_its_axes(ident):
    d, est, val, sw = ident
    axes = [plot.compare(sw.best, val), *plot.iddata(d), plot.sweep(sw), plot.poles(sw.best), *plot.resid(qi.resid(sw.best, val))]
    for ax in axes:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert label.endswith("]") and "[" in label, label


def test_figures_render_with_the_agg_backend(ident):
    d, est, val, sw = ident
    assert (
        matplotlib.get_backend().lower() in ("agg", "module://matplotlib_inline.backend_inline")
        or "matplotlib.pyplot" not in sys.modules
    )
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = plot.sweep(sw).figure
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    assert rgba.shape[2] == 4 and rgba[..., :3].std() > 10


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    from quadid import logs

    t = np.arange(0, 2_000_000, 10_000, dtype=np.uint64)  # 100 Hz for 2 s
    path = tmp_path_factory.mktemp("log") / "t.ulg"
    logs.write_ulog(path, {"sensor_x": {"v": np.sin(np.arange(t.size) / 9.0)}}, t, dropouts=[(500_000, 20)])
    return logs.open(str(path))


def test_compare_result_plots_the_series_its_fit_was_computed_from(ident):
    d, est, val, sw = ident
    r = qi.compare(sw.best, val, horizon=3)
    ax = r.plot()
    measured, predicted = ax.get_lines()[:2]
    np.testing.assert_array_equal(measured.get_ydata(), val.y)
    np.testing.assert_allclose(measured.get_xdata(), val.time)
    yhat = sw.best.predict(val, horizon=3)
    np.testing.assert_array_equal(predicted.get_ydata(), yhat)
    # The legend's fit is recomputed here from its definition, over t >= t0.
    t0 = sw.best.t0
    y = np.asarray(val.y)
    fit = 100.0 * (1.0 - np.linalg.norm(y[t0:] - yhat[t0:]) / np.linalg.norm(y[t0:] - np.mean(y[t0:])))
    assert float(r) == pytest.approx(fit, abs=1e-9)
    assert ax.get_legend().get_texts()[1].get_text() == f"3-step predicted (fit {fit:.2f} %)"
    # A fit rebuilt from its numbers (as loaded) has no series to draw.
    bare = qi.CompareResult(r.fit, r.rms, r.n, r.horizon)
    with pytest.raises(qi.InvalidParameterError, match="no series"):
        bare.plot()


def test_every_identification_and_log_result_has_plot_and_a_summary_table(ident, flight_log):
    d, est, val, sw = ident
    m = sw.best
    rr = qi.resid(m, val, max_lag=15)
    cmp = qi.compare(m, val)
    # plot(ax=None): the same figure as the module function, data equal to the result's numbers.
    ax = m.plot()
    p = [ln for ln in ax.get_lines() if ln.get_marker() == "x"][0]
    np.testing.assert_allclose(np.sort_complex(p.get_xdata() + 1j * p.get_ydata()), np.sort_complex(np.roots(m.a)))
    ax = sw.plot()
    star = ax.get_lines()[1]
    assert star.get_xdata()[0] == sw.best_row["n_params"]
    a1, a2 = rr.plot()
    np.testing.assert_array_equal(a1.get_lines()[0].get_ydata(), rr.autocorr)
    ay, au = d.plot()
    np.testing.assert_array_equal(ay.get_lines()[0].get_ydata(), d.y)
    ax = m.plot_compare(val)
    np.testing.assert_array_equal(ax.get_lines()[1].get_ydata(), m.predict(val, horizon=None))
    ax = flight_log.plot()
    ticks = ax.get_lines()[0]
    assert ticks.get_xdata().size == flight_log["sensor_x"].t.size
    np.testing.assert_allclose(ticks.get_xdata(), flight_log["sensor_x"].t - flight_log.start_timestamp * 1e-6)
    # _repr_html_: the summary table with the result's own numbers.
    for obj, name, value in (
        (m, "aic", m.aic),
        (cmp, "fit", cmp.fit),
        (rr, "p_white", rr.p_white),
        (sw, "criterion", sw.criterion),
        (d, "ts", d.ts),
        (flight_log, "duration_s", flight_log.duration),
    ):
        text = obj._repr_html_()
        assert text.startswith("<div class='qi-repr'>") and f"<strong>{type(obj).__name__}</strong>" in text
        want = f"{value:.6g}" if isinstance(value, float) else str(value)
        assert f"<th scope='row'>{name}</th><td>{want}</td>" in text, (name, text[:400])


class _Gauge:
    """A result kind unknown to quadid, as a later module would add one."""

    def __init__(self) -> None:
        self.level = np.array([1.0, 3.0, 2.0])
        self.warnings = ["the gauge saturated once"]

    def to_dict(self):
        return {"schema": "quadid/1", "kind": "gauge", "peak": 3.0}


def _gauge_figure(g, ax=None):
    (a,) = plot._axes(ax)
    a.plot(np.arange(g.level.size), g.level)
    a.set_xlabel("sample [-]")
    a.set_ylabel("level [m]")
    return plot._ret([a], "Gauge level.")


def test_a_new_result_kind_is_one_figure_function_and_one_registration(tmp_path):
    name = f"{_Gauge.__module__}.{_Gauge.__qualname__}"
    g = _Gauge()
    assert not plot.has_figures(g)
    with pytest.raises(qi.InvalidParameterError, match="no registered figure"):
        plot.draw(g)
    plot.register(name, _gauge_figure)
    try:
        assert name in plot.kinds() and plot.has_figures(g)
        ax = plot.draw(g)
        np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), g.level)
        assert [f.get_lines()[0].get_ydata().tolist() for f in plot.figures(g)] == [[1.0, 3.0, 2.0]]
        # The report draws it, lists its warnings and tabulates its to_dict(), with no handler.
        text = qi.report.render(("gauge", g))
        assert text.count("<figure class='qi-figure'") == 1 and "Gauge level." in text
        assert "the gauge saturated once" in text and "<th scope='row'>peak</th><td>3</td>" in text
        plot.register(name, _gauge_figure)  # again: moved, not drawn twice
        assert len(plot.figures(g)) == 1
    finally:
        plot._FIGURES.pop(name)
    with pytest.raises(qi.InvalidParameterError):
        plot.register("", _gauge_figure)
    with pytest.raises(qi.InvalidParameterError):
        plot.register(name, "not callable")


def test_the_registry_covers_every_result_kind_with_a_figure():
    have = set(plot.kinds())
    want = {
        "quadid.data.IdData",
        "quadid.ident.PolyModel",
        "quadid.ident.SweepResult",
        "quadid.ident.ResidResult",
        "quadid.ident.CompareResult",
        "quadid.calib.AccelCalibration",
        "quadid.calib.MagCalibration",
        "quadid.vibration.StrengthResult",
        "quadid.vibration.BalanceReport",
        "quadid.vibration.PeaksResult",
        "quadid.vibration.BinnedSpectrogram",
        "quadid.tune.CascadeResponse",
        "quadid.tune.TuneResult",
        "quadid.tune.LqrResult",
        "quadid.greybox.TestBedResult",
        "quadid.greybox.CoefficientFit",
        "quadid.quadsim.Experiment",
        "quadid.sim.RigRun",
        "quadid.filters.CutoffProposal",
        "quadid.logs.FlightLog",
    }
    assert want <= have, want - have
    # Every registered name is a real class of quadid (a misspelt name would never match).
    import importlib

    for n in want:
        mod, cls = n.rsplit(".", 1)
        assert isinstance(getattr(importlib.import_module(mod), cls), type), n
