"""What a tuning run reports about itself: gains on the bounds of the search box (with a wider
box to try), stability margins checked independently with python-control, margin warnings,
the CLI's text and help, and the firmware export's refusal to replace a device node."""

from __future__ import annotations

import json
import os
import stat

import control
import numpy as np
import pytest

import quadid as qi
from quadid import firmware, tune
from quadid.sim import thesis_arx10105

TS = 0.004
A, B = thesis_arx10105()
PLANT = (A, B, TS)
GENES = tune.CASCADE_GENES


def _tf_q(b, a, ts):
    n = max(len(a), len(b))
    return control.tf(np.pad(b, (0, n - len(b))), np.pad(a, (0, n - len(a))), ts)


def _loops(g, sign=-1.0, fc=None):
    """Inner loop sign C2 P and outer loop C1 G1 T2, built here from the block diagram of
    THESIS §7 (eq 4.25 PID with Kid = Ki ts, Kdd = Kd / ts), independently of quadid."""
    z = control.tf([1, 0], [1], TS)
    one = control.tf([1], [1], TS)
    P = _tf_q(B, A, TS)
    d = (g["c2_kd"] / TS) * (z - 1) / z
    if fc is not None:
        alpha = TS / (TS + 1.0 / (2 * np.pi * fc))
        d = d * alpha * z / (z - (1 - alpha))
    C2 = g["c2_kp"] * one + g["c2_ki"] * TS * z / (z - 1) + d
    L2 = sign * C2 * P
    T2 = control.feedback(L2, 1)
    G1 = TS * z / (z - 1)
    L1 = g["c1_kp"] * G1 * T2
    return {"inner": L2, "outer": L1}


# -- gains on the bounds ---------------------------------------------------------------------


def _bowl(centre, scale):
    def f(g):
        return float(sum(((g[k] - centre[k]) / scale[k]) ** 2 for k in GENES))

    return f


def test_bound_flags_match_the_box_by_construction():
    # A bowl whose minimum lies outside the box for c1_kp (above) and c2_kd (below) and inside
    # it for c2_kp and c2_ki: the constrained optimum is the projection of the centre onto the
    # box, so exactly c1_kp (upper) and c2_kd (lower) sit on bounds.
    centre = dict(tune.THESIS_GA_GAINS)
    scale = {"c1_kp": 1.0, "c2_kp": 0.1, "c2_ki": 0.01, "c2_kd": 0.01}
    box = {"c1_kp": (0.5, 2.0), "c2_kp": (0.3, 0.8), "c2_ki": (0.0, 0.1), "c2_kd": (0.03, 0.05)}
    f = _bowl(centre, scale)
    res = tune.pid_cascade(PLANT, bounds=box, population=30, generations=40, seed=4, t_end=1.0, objective=f, margins=False)
    hits = {h["gene"]: h for h in res.at_bounds}
    assert set(hits) == {"c1_kp", "c2_kd"}
    assert hits["c1_kp"]["bound"] == "upper" and hits["c1_kp"]["limit"] == 2.0
    assert hits["c2_kd"]["bound"] == "lower" and hits["c2_kd"]["limit"] == 0.03
    # The objective falls just outside each flagged bound and rises just inside it.
    for gene, h in hits.items():
        width = box[gene][1] - box[gene][0]
        out = 1.0 if h["bound"] == "upper" else -1.0
        at = dict(res.gains)
        outside = dict(at, **{gene: h["limit"] + out * 0.01 * width})
        inside = dict(at, **{gene: h["limit"] - out * 0.01 * width})
        assert f(outside) < f(at) < f(inside)
    # Suggested boxes widen the violated side by the box's width.
    assert hits["c1_kp"]["suggested_bounds"] == [0.5, 3.5]
    assert hits["c2_kd"]["suggested_bounds"] == pytest.approx([0.01, 0.05])
    assert res.suggested_bounds()["c1_kp"] == [0.5, 3.5]
    text = res.summary()
    assert "ON BOUND: c1_kp = 2 1/s sits on its upper bound 2" in text
    assert "search 0.5:3.5" in text
    assert "--bounds 0.5:3.5,0.3:0.8,0:0.1,0.01:0.05" in text
    # The field survives a save / load round trip.
    back = tune.TuneResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.at_bounds == res.at_bounds


def test_narrow_box_on_the_closed_loop_flags_the_active_bounds():
    # The built-in ITAE criterion with c1_kp boxed far below the thesis' GA optimum (2.82,
    # Table 5.18): it ends on its upper bound. Every flagged gene is within the tolerance of
    # its bound and the criterion of the loop (simulated here) improves just outside it; every
    # other gene is further than the tolerance from both bounds.
    box = {"c1_kp": (0.1, 0.8), "c2_kp": (0.01, 3.0), "c2_ki": (0.0, 1.0), "c2_kd": (0.0, 0.1)}
    kw = dict(t_end=5.0, reference="square", period=5.0, amplitude=1.0)
    res = tune.pid_cascade(PLANT, bounds=box, population=20, generations=15, seed=2, margins=False, **kw)
    hits = {h["gene"]: h for h in res.at_bounds}
    assert "c1_kp" in hits and hits["c1_kp"]["bound"] == "upper"

    def cost(g):
        return tune.simulate_cascade(PLANT, g, **kw).metrics["itae"]

    for gene, h in hits.items():
        lo, hi = box[gene]
        assert abs(res.gains[gene] - h["limit"]) <= tune.BOUND_TOLERANCE * (hi - lo)
        if h["bound"] == "lower" and lo == 0.0:
            assert h["suggested_bounds"] is None  # gains keep their sign: no wider box below 0
            continue
        out = 1.0 if h["bound"] == "upper" else -1.0
        moved = dict(res.gains, **{gene: h["limit"] + out * 0.02 * (hi - lo)})
        assert cost(moved) < cost(res.gains), gene
    for gene in set(GENES) - set(hits):
        lo, hi = box[gene]
        x = res.gains[gene]
        assert min(x - lo, hi - x) > tune.BOUND_TOLERANCE * (hi - lo)


# -- margins --------------------------------------------------------------------------------


GAIN_SETS = [
    (dict(tune.THESIS_GA_GAINS), None),
    (dict(tune.THESIS_FLOWN_GAINS), 40.0),
    (dict(tune.THESIS_ID_GAINS), None),
    ({"c1_kp": 3.0, "c2_kp": 2.4, "c2_ki": 0.0, "c2_kd": 0.0}, None),
]


def _pc_margins(L):
    """Margins from python-control's own evaluation of the loop built here, on a dense grid
    over (0, Nyquist): linear interpolation of |L| = 1 and of Im L = 0 (Re L < 0) crossings;
    the smallest margin over all crossings. (control.stability_margins is not used as the
    reference: on these 17th-order loops its polynomial method reports a spurious crossover
    near 450 rad/s where |L| is 0.02.)"""
    w = np.linspace(1e-3, np.pi / TS, 400_000)
    resp = control.frequency_response(L, w)
    h = resp.magnitude.ravel() * np.exp(1j * resp.phase.ravel())
    mag = np.abs(h)
    pms, gms = [], []
    for k in np.flatnonzero(np.diff(np.sign(np.log(mag))) != 0):
        f = (0 - np.log(mag[k])) / (np.log(mag[k + 1]) - np.log(mag[k]))
        ph = np.angle(h[k] + f * (h[k + 1] - h[k]), deg=True)
        pms.append((ph + 180.0, w[k] + f * (w[k + 1] - w[k])))
    for k in np.flatnonzero(np.diff(np.sign(h.imag)) != 0):
        if h[k].real < 0:
            f = -h[k].imag / (h[k + 1].imag - h[k].imag)
            gms.append((1.0 / abs(h[k].real + f * (h[k + 1].real - h[k].real)), w[k] + f * (w[k + 1] - w[k])))
    return min(pms) if pms else (None, None), min(gms) if gms else (None, None)


@pytest.mark.parametrize("g, fc", GAIN_SETS)
def test_margins_agree_with_python_control_on_the_same_loop(g, fc):
    ours = tune.margins(PLANT, g, sign=-1.0, d_cutoff_hz=fc)
    for loop, L in _loops(g, fc=fc).items():
        (pm, wgc), (gm, wpc) = _pc_margins(L)
        m = ours[loop]
        if pm is None:
            assert m["phase_margin_deg"] is None
        else:
            assert m["phase_margin_deg"] == pytest.approx(pm, abs=1e-3)
            assert m["gain_crossover_rad_s"] == pytest.approx(wgc, rel=1e-5)
            # python-control's response at our crossover has magnitude 1.
            r = control.frequency_response(L, [m["gain_crossover_rad_s"]])
            assert float(r.magnitude.ravel()[0]) == pytest.approx(1.0, abs=1e-8)
        if gm is None:
            assert m["gain_margin_db"] is None
        else:
            assert m["gain_margin_db"] == pytest.approx(20 * np.log10(gm), abs=1e-4)
            assert m["phase_crossover_rad_s"] == pytest.approx(wpc, rel=1e-5)


@pytest.mark.parametrize("g, fc", GAIN_SETS)
def test_margin_warnings_follow_the_independent_margins(g, fc):
    msgs = tune.check_margins(tune.margins(PLANT, g, sign=-1.0, d_cutoff_hz=fc))
    expected = 0
    for loop, L in _loops(g, fc=fc).items():
        (pm, _), (gm, _) = _pc_margins(L)
        if pm is not None and pm < 30.0:
            expected += 1
            assert any(m.startswith(f"{loop} loop: phase margin {pm:.1f} deg") for m in msgs)
        if gm is not None and 20 * np.log10(gm) < 6.0:
            expected += 1
            assert any(m.startswith(f"{loop} loop: gain margin {20 * np.log10(gm):.1f} dB") for m in msgs)
    assert len(msgs) == expected
    if g["c2_kp"] == 2.4:
        assert expected >= 1  # the aggressive set is the case that must warn


def test_tuning_into_low_margins_warns_and_records_it():
    # A box that forces a large C2 Kp and no derivative: every candidate has a thin margin.
    box = {"c1_kp": (2.9, 3.0), "c2_kp": (2.4, 2.5), "c2_ki": (0.0, 0.001), "c2_kd": (0.0, 0.0)}
    with pytest.warns(tune.LowMarginWarning, match="inner loop"):
        res = tune.pid_cascade(PLANT, bounds=box, population=6, generations=2, seed=1, t_end=2.0)
    assert res.margin_warnings
    assert issubclass(tune.LowMarginWarning, qi.QuadidWarning)
    assert all(f"WARNING: {w}" in res.summary() for w in res.margin_warnings)
    (pm, _), (gm, _) = _pc_margins(_loops(res.gains)["inner"])
    assert pm < 30.0 or 20 * np.log10(gm) < 6.0


def test_sign_nan_in_margins_is_a_typed_refusal_naming_sign():
    with pytest.raises(qi.InvalidParameterError, match="sign"):
        tune.margins(PLANT, tune.THESIS_GA_GAINS, sign=float("nan"))


# -- the command line -----------------------------------------------------------------------


def test_every_tune_option_has_help_and_bounds_syntax_is_described():
    p = tune._parser()
    for action in p._actions:
        if action.dest == "help":
            continue
        assert action.help and action.help.strip(), action.dest
    bounds = next(a for a in p._actions if a.dest == "bounds")
    assert "LOW:HIGH" in bounds.help and "comma" in bounds.help


def test_cli_prints_bounds_margins_and_warnings(tmp_path, capsys):
    model = tmp_path / "arx.json"
    model.write_text(json.dumps({"a": A.tolist(), "b": B.tolist(), "ts": TS}))
    args = [str(model), "--bounds", "0.1:0.8,0.01:3,0:1,0:0.002", "--population", "12", "--generations", "6", "--t-end", "3"]
    assert tune.cli_main(args) == 0
    out = capsys.readouterr().out
    assert tune.cli_main(args + ["--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    flagged = {h["gene"] for h in d["at_bounds"]}
    assert "c2_kd" in flagged  # Kd boxed at 0.002, a tenth of the thesis' optimum
    for gene in GENES:
        assert (f"ON BOUND: {gene} = " in out) == (gene in flagged)
    widened = ",".join(
        f"{tune._fmt(lo)}:{tune._fmt(hi)}"
        for lo, hi in tune.TuneResult(bounds=d["bounds"], at_bounds=d["at_bounds"]).suggested_bounds().values()
    )
    assert f"wider search box: --bounds {widened}" in out
    assert " dB at " in out and " deg at " in out and " rad/s" in out
    # A box that forces thin margins: the warning is in the JSON and on stderr.
    rc = tune.cli_main(
        [str(model), "--bounds", "2.9:3,2.4:2.5,0:0.001,0:0", "--population", "4", "--generations", "1", "--t-end", "1", "--json"]
    )
    cap = capsys.readouterr()
    assert rc == 0
    d = json.loads(cap.out)
    assert d["margin_warnings"] and "quadid tune: warning: inner loop" in cap.err


def test_cli_refuses_bad_ranges_with_a_readable_line(tmp_path, capsys):
    model = tmp_path / "arx.json"
    model.write_text(json.dumps({"a": A.tolist(), "b": B.tolist(), "ts": TS}))
    with pytest.raises(SystemExit):
        tune.cli_main([str(model), "--bounds", "1-2"])
    assert "low:high pairs separated by commas" in capsys.readouterr().err
    assert tune.cli_main([str(model), "--bounds", "3:1,0.01:3,0:1,0:0.1"]) == 2
    assert "low must be <= high" in capsys.readouterr().err
    assert tune.cli_main([str(model), "--d-cutoff", "-1"]) == 2
    assert "d_cutoff_hz" in capsys.readouterr().err
    for extra, word in (
        (["--population", "1000000000"], "population"),
        (["--generations", "1000000000"], "generations"),
        (["--seed", "-1"], "seed"),
        (["--t-end", "nan"], "t_end"),
        (["--u-limit", "-1"], "u_limit"),
        (["--period", "0"], "period"),
        (["--state-feedback", "--d-cutoff", "10"], "d-cutoff"),
    ):
        assert tune.cli_main([str(model)] + extra) == 2, extra
        err = capsys.readouterr().err
        assert err.startswith("quadid tune: ") and word in err and "Traceback" not in err
    assert tune.cli_main([str(tmp_path / "missing.json")]) == 2


# -- firmware export ------------------------------------------------------------------------


def test_export_header_refuses_a_device_node_and_leaves_it():
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    with pytest.raises(qi.QuadidError, match="path"):
        firmware.export_header("/dev/null", ts=TS, gains=tune.THESIS_GA_GAINS)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_export_header_refuses_a_directory(tmp_path):
    with pytest.raises(qi.QuadidError):
        firmware.export_header(tmp_path, ts=TS, gains=tune.THESIS_GA_GAINS)
    assert tmp_path.is_dir()


# -- module surface ---------------------------------------------------------------------------


@pytest.mark.parametrize("mod", [tune, qi.sim, qi.greybox, firmware])
def test_modules_declare_their_api_and_hide_the_rest(mod):
    assert dir(mod) == sorted(mod.__all__)
    for name in mod.__all__:
        assert hasattr(mod, name), name
    assert not any(n.startswith("_") for n in dir(mod))


def test_result_reprs_are_readable():
    res = tune.pid_cascade(PLANT, population=4, generations=1, t_end=0.5, seed=1, margins=False)
    r = repr(res)
    assert r.startswith("TuneResult(cascade: c1_kp=") and "array" not in r and len(r) < 300
    sim = tune.simulate_cascade(PLANT, tune.THESIS_GA_GAINS, 0.5)
    assert repr(sim).startswith("CascadeResponse(n=126, stable=True")
    run = qi.sim.rig(A, B, TS, np.zeros(50), np.zeros(50))
    assert repr(run) == "RigRun(n=50, ts=0.004, sign=-1.0, seed=0)"
    lq = tune.lqr(*tune.hover_axis(0.01)[:2], np.diag([8.16, 0.416]), np.array([[0.0025]]))
    assert repr(lq).startswith("LqrResult(K=[[")


# -- the fuzzing reports, one by one ----------------------------------------------------------


def test_rig_with_a_negative_u_limit_is_a_typed_refusal():
    with pytest.raises(qi.InvalidParameterError, match="u_limit"):
        qi.sim.rig(A, B, TS, np.ones(20), np.zeros(20), u_limit=-1.0)


@pytest.mark.parametrize("bad", [True, float("nan"), -0.004, 0.0, "0.004", None, float("inf")])
def test_a_plant_tuple_with_a_bad_ts_is_refused(bad):
    with pytest.raises(qi.InvalidParameterError, match="ts"):
        tune.plant_polynomials((A, B, bad))
    with pytest.raises(qi.InvalidParameterError, match="ts"):
        tune.simulate_cascade((A, B, bad), tune.THESIS_GA_GAINS, 0.5)


def test_a_plant_tuple_and_a_different_ts_are_refused():
    with pytest.raises(qi.InvalidParameterError, match="differs"):
        tune.plant_polynomials(PLANT, ts=0.002)


def test_overflowing_metrics_bryson_and_fits_are_refused_not_inf():
    with pytest.raises(qi.QuadidError):
        tune.loop_metrics(np.full(100, 1e300), TS)
    # Inside the signal limit but with a sample time that makes ITAE = sum t |e| ts overflow.
    with pytest.raises(qi.InvalidParameterError, match="overflow"):
        tune.loop_metrics(np.full(100, 1e90), 1e150)
    with pytest.raises(qi.QuadidError):
        tune.step_metrics(np.ones(50), np.full(50, 1e300), TS)
    with pytest.raises(qi.InvalidParameterError, match="overflow"):
        tune.bryson([1e-300, 1.0], [20.0])
    with pytest.raises(qi.InvalidParameterError, match="overflow"):
        qi.greybox.fit_through_origin(np.full(10, 1e300), np.full(10, 1e300))
    # Finite figures near the limit stay finite (ISE of a constant e over N samples: e^2 (N-1) ts).
    m = tune.loop_metrics(np.full(101, 1e100), 1.0)
    assert m["ise"] == pytest.approx(1e200 * 100, rel=1e-12)


def test_sizes_are_checked_before_allocating():
    for kw in ({"population": 10**6}, {"generations": 10**7}, {"t_end": 1e9}):
        with pytest.raises(qi.ResourceLimitError):
            tune.pid_cascade(PLANT, **kw)
    with pytest.raises(qi.ResourceLimitError):
        tune.ga_minimize(lambda x: 0.0, [(0.0, 1.0)], population=10**5, generations=10**5)
    with pytest.raises(qi.ResourceLimitError):
        tune.simulate_cascade(PLANT, tune.THESIS_GA_GAINS, 1e12)
