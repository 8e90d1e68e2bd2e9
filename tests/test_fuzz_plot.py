"""The hostile-input matrix over every public callable of quadid.plot, quadid.report and
quadid.reproduce, and the plot / _repr_html_ methods of the result objects: bad result objects,
bad arrays, bad axes and bad paths get a typed refusal, never a crash."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from matplotlib.figure import Figure

import quadid as qi
from hostile import Entry, Path_, assert_clean
from quadid import anfis, calib, filters, greybox, logs, plot, report, reproduce, tune, vibration
from quadid import sim as qsim
from quadid.ident import PemSweepResult
from quadid.report import Section
from test_batch_fleet import make_fleet

# Figures of the matrix are made without pyplot and dropped; keep them small.
TS = 0.004


@pytest.fixture(scope="module")
def objs(tmp_path_factory):
    rng = np.random.default_rng(1)
    u = np.sign(rng.standard_normal(300))
    y = np.zeros(300)
    for k in range(2, 300):
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.4 * u[k - 1] + 0.05 * rng.standard_normal()
    d = qi.IdData(y, u, 0.01)
    est, val = d.split(0.6)
    sw = qi.arx_sweep(est, val, na=range(1, 3), nb=range(1, 3), nk=range(1, 2))
    acc = qsim.accel_session(24, seed=1)
    cal = calib.accelerometer(acc.means, g=1.0, model="9")
    mag = qsim.mag_session(duration=20.0, fs=10.0, seed=2)
    mcal = calib.magnetometer(mag.mag, field_norm=float(mag.truth["field_norm"]))
    bal = qsim.balancing_runs(duration=2.0, fs=500.0, seed=3)
    runs = {m: {c: bal.data[f"{c}/{m}"] for c in ("before", "after")} for m in ("m1", "m2")}
    bal_rep = vibration.balance_report(runs, 500.0, window=0.5)
    x = np.linalg.norm(bal.data["before/m1"], axis=1)
    f, pxx = vibration.welch(x, 500.0, nperseg=128)
    pk = vibration.peaks(f, pxx, n=2)
    ff, tt, sxx = vibration.spectrogram(x, 500.0, nperseg=64)
    st = vibration.strength(bal.data["before/m1"], 500.0, window=0.5)
    a, b = qsim.thesis_arx10105()
    tr = tune.pid_cascade((a, b, TS), population=4, generations=1, seed=1, t_end=0.5)
    lq = tune.lqr(*tune.hover_axis(0.0124)[:2], np.diag([100.0, 30.0]), 1.0, ts=TS)
    stand = qsim.thrust_stand(levels=[1200.0, 1500.0, 1800.0], hold=0.2, seed=2)
    bed = greybox.test_bed(stand.speed, stand.thrust, stand.torque, groups=stand.level)
    bif = qsim.bifilar_run("roll", duration=2.0, seed=1)
    rig = qsim.rig(a, b, TS, np.zeros(200), np.sign(np.sin(np.arange(200) / 5.0)))
    prop = filters.propose_cutoffs(np.sin(np.arange(500) / 3.0), 250.0)
    t = np.arange(0, 2_000_000, 10_000, dtype=np.uint64)
    path = tmp_path_factory.mktemp("log") / "t.ulg"
    logs.write_ulog(path, {"sensor_x": {"v": np.sin(np.arange(t.size) / 9.0)}}, t, dropouts=[(500_000, 20)])
    lg = logs.open(str(path))
    # The newer result kinds: frequency responses, a model comparison, a prediction-error sweep
    # (built from its table), ANFIS networks and their input selection, a step response, a batch.
    am = qi.armax(est, 1, 1, 1, 1)
    fr = sw.best.freqresp(np.linspace(0.5, 300.0, 40))
    sp = qi.spa(est)
    mc = qi.compare_models([sw.best, am], {"val": val, "est": est})
    pem_rows = [
        dict(na=na, nb=1, nc=1, nd=0, nf=0, nk=1, n_params=na + 2, loss=0.1, aic=-10.0 - na, fpe=0.1, n_obs=170,
             val_fit=None, status="ok", reason="", termination="converged", gap=0.0)
        for na in (1, 2)
    ]  # fmt: skip
    psw = PemSweepResult(pem_rows, am, 1, "armax", "aic", True)
    xa = rng.uniform(-1.0, 1.0, (60, 2))
    net = anfis.fit(xa[:40], xa[:40, 0] ** 2 + xa[:40, 1], mfs=2, epochs=3, check=(xa[40:], xa[40:, 0] ** 2 + xa[40:, 1]))
    nx = anfis.narx(est, (1,), ((1,),), epochs=2)
    sel = anfis.select_inputs(d, y_lags=(1,), u_lags=(1, 2), max_inputs=2, epochs=1)
    r = np.repeat(np.sign(np.sin(np.arange(150) / 2.0)), 10)
    srs = logs.step_response(qi.IdData(np.convolve(r, [0.0, 0.5, 0.3, 0.2])[: r.size], r, 0.004), window=1.0)
    root = str(tmp_path_factory.mktemp("fleet"))
    make_fleet(root, vehicles=1, flights=6, n=600)
    spec = qi.batch.Spec(axes=["roll"], na=range(2, 4), nb=(1, 2), nk=(1,))
    br = qi.batch.run([root], spec, catalog=os.path.join(root, "c.sqlite"), workers=1, progress=False)
    return dict(
        fr=fr, sp=sp, mc=mc, psw=psw, net=net, nx=nx, sel=sel, srs=srs, br=br,
        d=d, val=val, sw=sw, rr=qi.resid(sw.best, val, max_lag=10), cal=cal, means=np.asarray(acc.means), mcal=mcal,
        mag=np.asarray(mag.mag), bal=bal_rep, f=f, pxx=pxx, pk=pk, ff=ff, tt=tt, sxx=sxx, st=st, tr=tr, lq=lq, bed=bed,
        bif=bif, rig=rig, prop=prop, log=lg, cmp=qi.compare(sw.best, val),
    )  # fmt: skip


# A saved result of a kind without a loader: reported from its dict, no figure to draw.
NOTE = {"schema": "quadid/1", "kind": "bench_note", "temperature_C": 21.5}


def _fuzz_entry(ctx):
    return [reproduce.bounded("q", "-", 1.0, 1.0, -math.inf, 2.0, "open lower end")], []


def _bad_objects():
    return [("arg0", object()), ("arg0", {"kind": "x"}), ("arg0", 3.5), ("arg0", [1, 2])]


def _entries(o):
    fig = Figure()
    ax = fig.add_subplot(1, 1, 1)
    two = list(fig.subplots(2, 1))
    bad_ax = [("ax", ax.figure), ("ax", [ax]), ("ax", 3), ("ax", "x")]
    e = [
        Entry("plot.caption", plot.caption, (ax,)),
        Entry("plot.iddata", plot.iddata, (o["d"],), extra=_bad_objects() + [("ax", ax)]),
        Entry("plot.compare", plot.compare, (o["sw"].best, o["val"]), {"horizon": 3}, extra=_bad_objects() + bad_ax),
        Entry("plot.resid", plot.resid, (o["rr"],), {"ax": two}, extra=_bad_objects() + bad_ax),
        Entry("plot.sweep", plot.sweep, (o["sw"],), extra=_bad_objects() + bad_ax),
        Entry("plot.poles(model)", plot.poles, (o["sw"].best,), extra=_bad_objects()),
        Entry("plot.poles(lqr)", plot.poles, (o["lq"],)),
        Entry("plot.calibration", plot.calibration, (o["cal"], o["means"]), extra=_bad_objects()),
        Entry("plot.calibration(mag)", plot.calibration, (o["mcal"], o["mag"])),
        Entry("plot.ellipsoid", plot.ellipsoid, (o["mcal"], o["mag"]), extra=_bad_objects() + [("ax", ax)]),
        Entry("plot.spectrum", plot.spectrum, (o["f"], o["pxx"]), {"peaks": o["pk"], "unit": "g", "label": "PSD"}),
        Entry("plot.spectrogram", plot.spectrogram, (o["ff"], o["tt"], o["sxx"]), {"unit": "g"}),
        Entry("plot.strength", plot.strength, (o["st"],), extra=_bad_objects()),
        Entry("plot.balance", plot.balance, (o["bal"],), extra=_bad_objects()),
        Entry("plot.response", plot.response, (o["tr"].response,), extra=_bad_objects()),
        Entry("plot.convergence", plot.convergence, (o["tr"],), extra=_bad_objects()),
        Entry("plot.coefficient_fit", plot.coefficient_fit, (o["bed"].kt_fit,), extra=_bad_objects()),
        Entry("plot.test_bed", plot.test_bed, (o["bed"],), extra=_bad_objects()),
        Entry("plot.experiment", plot.experiment, (o["bif"],), {"keys": ["angle"]}, extra=_bad_objects() + [("keys", ["nope"])]),
        Entry("plot.rig_run", plot.rig_run, (o["rig"],), extra=_bad_objects()),
        Entry("plot.attitude", plot.attitude, (np.column_stack([o["f"], o["f"]]), TS), {"labels": ["roll", "pitch"]}),
        Entry("plot.cutoff", plot.cutoff, (o["prop"],), {"unit": "g"}, extra=_bad_objects()),
        Entry("plot.timeline", plot.timeline, (o["log"],), {"topics": ["sensor_x"], "max_topics": 5}, extra=_bad_objects()),
        Entry("plot.bode", plot.bode, (o["fr"],), {"k": 2.0}, extra=_bad_objects() + bad_ax),
        Entry("plot.bode(spa)", plot.bode, (o["sp"],), extra=[("ax", two), ("k", True)]),
        Entry(
            "plot.bode_overlay",
            plot.bode_overlay,
            (o["sw"].best, o["sp"]),
            {"k": 1.0},
            extra=_bad_objects() + [("arg1", o["fr"]), ("arg1", object())] + bad_ax,
        ),
        Entry("plot.bode_overlay(fr)", plot.bode_overlay, (o["fr"], o["sp"]), extra=[("arg0", o["net"])]),
        Entry("plot.model_comparison", plot.model_comparison, (o["mc"],), extra=_bad_objects() + bad_ax),
        Entry("plot.pem_sweep", plot.pem_sweep, (o["psw"],), extra=_bad_objects() + bad_ax),
        Entry("plot.mf_values", plot.mf_values, ("bell", np.array([1.0, 2.0, 0.0]), np.linspace(-2.0, 2.0, 9))),
        Entry(
            "plot.mf_values(trapezoidal)",
            plot.mf_values,
            ("trapezoidal", np.array([-1.0, 0.0, 0.5, 1.0]), np.linspace(-2.0, 2.0, 9)),
        ),
        Entry(
            "plot.mf_values(triangular)", plot.mf_values, ("triangular", np.array([-1.0, 0.0, 1.0]), np.linspace(-2.0, 2.0, 9))
        ),
        Entry("plot.mf_values(gaussian)", plot.mf_values, ("gaussian", np.array([0.0, 0.5]), np.linspace(-2.0, 2.0, 9))),
        Entry("plot.anfis_mfs", plot.anfis_mfs, (o["net"],), extra=_bad_objects() + bad_ax),
        Entry("plot.anfis_mfs(narx)", plot.anfis_mfs, (o["nx"],)),
        Entry("plot.anfis_history", plot.anfis_history, (o["net"],), extra=_bad_objects() + bad_ax),
        Entry("plot.selection", plot.selection, (o["sel"],), extra=_bad_objects() + bad_ax),
        Entry("plot.step_response", plot.step_response, (o["srs"],), extra=_bad_objects() + bad_ax),
        Entry(
            "plot.fleet",
            plot.fleet,
            (o["br"],),
            {"figures": ["dc_gain", "fit_percent"]},
            extra=_bad_objects() + [("figures", ["nope"]), ("figures", []), ("figures", "dc_gain")],
        ),
        # result methods
        Entry("FrequencyResponse.plot", o["fr"].plot, (), extra=[("ax", ax), ("ax", 3)]),
        Entry("ModelComparison.plot", o["mc"].plot, ()),
        Entry("PemSweepResult.plot", o["psw"].plot, ()),
        Entry("AnfisModel.plot", o["net"].plot, (), extra=[("ax", ax)]),
        Entry("NarxModel.plot", o["nx"].plot, ()),
        Entry("Selection.plot", o["sel"].plot, ()),
        Entry("StepResponse.plot", o["srs"].plot, ()),
        Entry("BatchResult.plot", o["br"].plot, ()),
        Entry("FrequencyResponse._repr_html_", o["fr"]._repr_html_, ()),
        Entry("ModelComparison._repr_html_", o["mc"]._repr_html_, ()),
        Entry("PemSweepResult._repr_html_", o["psw"]._repr_html_, ()),
        Entry("AnfisModel._repr_html_", o["net"]._repr_html_, ()),
        Entry("NarxModel._repr_html_", o["nx"]._repr_html_, ()),
        Entry("Selection._repr_html_", o["sel"]._repr_html_, ()),
        Entry("StepResponse._repr_html_", o["srs"]._repr_html_, ()),
        Entry("BatchResult._repr_html_", o["br"]._repr_html_, ()),
        Entry("IdData.plot", o["d"].plot, ()),
        Entry("AccelCalibration.plot", o["cal"].plot, (o["means"],)),
        Entry("MagCalibration.plot_ellipsoid", o["mcal"].plot_ellipsoid, (o["mag"],)),
        Entry("PeaksResult.plot", o["pk"].plot, (o["f"], o["pxx"])),
        Entry("StrengthResult.plot", o["st"].plot, ()),
        Entry("BalanceReport.plot", o["bal"].plot, ()),
        Entry("TuneResult.plot", o["tr"].plot, ()),
        Entry("TuneResult.plot_response", o["tr"].plot_response, ()),
        Entry("LqrResult.plot", o["lq"].plot, ()),
        Entry("TestBedResult.plot", o["bed"].plot, ()),
        Entry("Experiment.plot", o["bif"].plot, (["angle", "rate"],)),
        Entry("RigRun.plot", o["rig"].plot, ()),
        Entry("CutoffProposal.plot", o["prop"].plot, ()),
        Entry("PolyModel.plot", o["sw"].best.plot, ()),
        Entry("PolyModel.plot_compare", o["sw"].best.plot_compare, (o["val"],), {"horizon": 2}, extra=_bad_objects()),
        Entry("SweepResult.plot", o["sw"].plot, (), extra=[("ax", ax.figure), ("ax", 3)]),
        Entry("ResidResult.plot", o["rr"].plot, (two,), extra=[("arg0", ax), ("arg0", [ax])]),
        Entry("CompareResult.plot", o["cmp"].plot, (), extra=[("ax", 3)]),
        Entry("FlightLog.plot", o["log"].plot, ()),
        Entry("PolyModel._repr_html_", o["sw"].best._repr_html_, ()),
        Entry("SweepResult._repr_html_", o["sw"]._repr_html_, ()),
        Entry("ResidResult._repr_html_", o["rr"]._repr_html_, ()),
        Entry("CompareResult._repr_html_", o["cmp"]._repr_html_, ()),
        Entry("FlightLog._repr_html_", o["log"]._repr_html_, ()),
        Entry("IdData._repr_html_", o["d"]._repr_html_, ()),
        # dispatch
        Entry("plot.draw", plot.draw, (o["rr"],), {"ax": two}, extra=_bad_objects() + [("ax", ax)]),
        Entry("plot.figures", plot.figures, (o["mcal"],), {"data": o["mag"]}, extra=_bad_objects()),
        Entry("plot.register", plot.register, ("fuzz.Kind", plot.sweep), {"data": False}, extra=[("arg1", 3)]),
        Entry("plot.kinds", plot.kinds, ()),
        Entry("plot.has_figures", plot.has_figures, (o["sw"],)),
        Entry("plot.compare_result", plot.compare_result, (o["cmp"],), extra=_bad_objects() + [("arg0", [])]),
        Entry("plot.peaks", plot.peaks, (o["pk"], (o["f"], o["pxx"])), extra=[("arg1", (o["f"],)), ("arg1", 3)]),
        Entry("reproduce.pending", reproduce.pending, ()),
        Entry("_repr_html_", o["cal"]._repr_html_, ()),
        Entry("BalanceReport._repr_html_", o["bal"]._repr_html_, ()),
        # report
        Entry("report.summary_rows", report.summary_rows, (o["lq"],)),
        Entry("report.summary_html", report.summary_html, (o["tr"],)),
        # A Section holds what it is given (it is checked when rendered): a NaN object stays NaN.
        Entry("report.Section", Section, (o["lq"],), {"title": "t", "text": "x"}, nan_ok=("obj",)),
        Entry(
            "report.render", report.render, (NOTE,), {"title": "t", "settings": {"a": 1}, "seeds": {"s": 1}}, extra=_bad_objects()
        ),
        Entry(
            "report.render(Section)",
            report.render,
            (Section(o["mcal"], data=o["mag"], table=[("a", 1)], warnings=["w"], grid=[["a", "b"], [1, 2]]),),
            extra=[
                ("arg0", Section(o["lq"], table="ab")),
                ("arg0", Section(o["lq"], grid=[["a"], [1, 2]])),
                ("arg0", Section(o["lq"], warnings=[3])),
                ("arg0", Section(title=3, text="x")),
                ("arg0", Section()),
                ("arg0", Section(o["lq"], figures=[3])),
                ("arg0", Section(o["lq"], settings=[1])),
            ],
        ),
        Entry("report.report", report.report, (NOTE,), {"path": Path_("r.html"), "title": "t"}),
        Entry(
            "qi.report(...)", qi.report, (o["sw"],), {"path": Path_("q.html")}, skip={"arg0": "drawn in report.render's cases"}
        ),
        Entry("report.register_section", report.register_section, ("fuzz.Kind", lambda s: {})),
        Entry("report.cli_main", report.cli_main, (["--help"],), extra=[("arg0", [1]), ("arg0", ["nope.json"]), ("arg0", "x")]),
        # reproduce
        Entry("reproduce.Context", reproduce.Context, (7,)),
        Entry("reproduce.close", reproduce.close, ("q", "-", 1.0, 1.0, 0.1, "why"), {"rel": True}),
        # An open accepted range is documented as lo = -inf or hi = inf.
        Entry("reproduce.bounded", reproduce.bounded, ("q", "-", 1.0, 1.0, 0.0, 2.0, "why"), nan_ok=("lo", "hi")),
        Entry(
            "reproduce.register",
            reproduce.register,
            ("5.20", reproduce._ENTRIES["5.20"].title, reproduce._ENTRIES["5.20"].compute),
        ),
        Entry("reproduce.entries", reproduce.entries, ()),
        Entry("reproduce.run", reproduce.run, (5,), {"only": ["fuzz"]}, extra=[("only", ["nope"]), ("only", "5.20")]),
        Entry(
            "reproduce.format_table",
            reproduce.format_table,
            (reproduce.run(only=["fuzz"]),),
            extra=[("arg0", {"kind": "reproduce"})],
        ),
        Entry("reproduce.write", reproduce.write, (reproduce.run(only=["fuzz"]), Path_("out"))),
        Entry("reproduce.cli_main", reproduce.cli_main, (["--only", "fuzz"],), extra=[("arg0", [1]), ("arg0", ["--seed", "-3"])]),
    ]
    return e


def test_fuzz_plot_report_reproduce(objs, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    # The hostile cases register results and figures under odd names: on copies of the
    # registries, so that nothing stays registered after this test.
    monkeypatch.setattr(reproduce, "_ENTRIES", dict(reproduce._ENTRIES))
    monkeypatch.setattr(plot, "_FIGURES", {k: list(v) for k, v in plot._FIGURES.items()})
    # A cheap registered result, so the reproduce entries' hostile cases run in milliseconds.
    monkeypatch.setitem(reproduce._ENTRIES, "fuzz", reproduce.Entry("fuzz", "fuzz entry", _fuzz_entry))
    entries = _entries(objs)
    # Row results hold -inf lower bounds where the accepted range is open (documented in Row).
    for e in entries:
        if e.name in ("reproduce.run", "reproduce.format_table", "reproduce.write"):
            e.nan_ok = ("results",)
    n = assert_clean(entries, str(tmp_path), min_cases=600)
    capsys.readouterr()
    assert n >= 600
