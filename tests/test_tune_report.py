"""What a tuning run reports about itself: gains on the bounds of the search box (with a wider
box to try), stability margins checked independently with python-control, margin warnings,
the CLI's text and help, and the firmware export's refusal to replace a device node."""

from __future__ import annotations

import json
import os
import stat
import warnings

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
    # The built-in ITAE criterion with c1_kp and c2_kd boxed far below the thesis' GA optimum
    # (2.82 and 0.0254, Table 5.18): they end on their upper bounds, and the criterion of the
    # loop (simulated here) improves just outside each flagged bound.
    box = {"c1_kp": (0.1, 0.8), "c2_kp": (0.01, 3.0), "c2_ki": (0.0, 1.0), "c2_kd": (0.0, 0.002)}
    kw = dict(t_end=5.0, reference="square", period=5.0, amplitude=1.0)
    res = tune.pid_cascade(PLANT, bounds=box, population=20, generations=15, seed=2, margins=False, **kw)
    hits = {h["gene"]: h for h in res.at_bounds}
    assert {"c1_kp", "c2_kd"} <= set(hits)
    assert hits["c1_kp"]["bound"] == "upper" and hits["c2_kd"]["bound"] == "upper"

    def cost(g):
        return tune.simulate_cascade(PLANT, g, **kw).metrics["itae"]

    for gene, h in hits.items():
        width = box[gene][1] - box[gene][0]
        out = 1.0 if h["bound"] == "upper" else -1.0
        moved = dict(res.gains, **{gene: h["limit"] + out * 0.02 * width})
        if h["bound"] == "lower" and box[gene][0] == 0.0:
            assert h["suggested_bounds"] is None  # gains keep their sign: no wider box below 0
            continue
        assert cost(moved) < cost(res.gains), gene
    # Genes not flagged are further than the tolerance from both bounds.
    for gene in set(GENES) - set(hits):
        lo, hi = box[gene]
        x = res.gains[gene]
        assert min(x - lo, hi - x) > tune.BOUND_TOLERANCE * (hi - lo)


# -- margins --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "g, fc",
    [
        (dict(tune.THESIS_GA_GAINS), None),
        (dict(tune.THESIS_FLOWN_GAINS), 40.0),
        ({"c1_kp": 5.0, "c2_kp": 1.3, "c2_ki": 0.01, "c2_kd": 0.025}, None),
    ],
)
def test_margins_agree_with_python_control_on_the_same_loop(g, fc):
    ours = tune.margins(PLANT, g, sign=-1.0, d_cutoff_hz=fc)
    for loop, L in _loops(g, fc=fc).items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gm, pm, _, wpc, wgc, _ = control.stability_margins(L)
        m = ours[loop]
        if np.isfinite(gm):
            assert m["gain_margin_db"] == pytest.approx(20 * np.log10(gm), rel=1e-6, abs=1e-6)
            assert m["phase_crossover_rad_s"] == pytest.approx(wpc, rel=1e-6)
        else:
            assert m["gain_margin_db"] is None
        if np.isfinite(pm):
            assert m["phase_margin_deg"] == pytest.approx(pm, rel=1e-6, abs=1e-6)
            assert m["gain_crossover_rad_s"] == pytest.approx(wgc, rel=1e-6)
        else:
            assert m["phase_margin_deg"] is None


def test_margin_limits_are_checked_against_the_independent_margins():
    # C2 Kp of 2.5 with no derivative leaves the inner loop with little phase margin.
    g = {"c1_kp": 3.0, "c2_kp": 2.5, "c2_ki": 0.0, "c2_kd": 0.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, *_ = control.stability_margins(_loops(g)["inner"])
    low = pm < tune.PHASE_MARGIN_MIN_DEG or 20 * np.log10(gm) < tune.GAIN_MARGIN_MIN_DB
    assert low, (gm, pm)  # the case is what the test needs
    msgs = tune.check_margins(tune.margins(PLANT, g, sign=-1.0))
    inner = [m for m in msgs if m.startswith("inner loop")]
    assert inner
    if pm < tune.PHASE_MARGIN_MIN_DEG:
        assert any(f"phase margin {pm:.1f} deg" in m for m in inner)
    if 20 * np.log10(gm) < tune.GAIN_MARGIN_MIN_DB:
        assert any(f"gain margin {20 * np.log10(gm):.1f} dB" in m for m in inner)
    # The thesis' GA gains pass both limits on both loops (margins computed here).
    ok = tune.THESIS_GA_GAINS
    for L in _loops(ok).values():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gm, pm, *_ = control.stability_margins(L)
        assert (not np.isfinite(pm) or pm >= 30) and (not np.isfinite(gm) or 20 * np.log10(gm) >= 6)
    assert tune.check_margins(tune.margins(PLANT, ok, sign=-1.0)) == []


def test_tuning_into_low_margins_warns_and_records_it():
    # A box that forces a large C2 Kp and no derivative: every candidate has a thin margin.
    box = {"c1_kp": (2.9, 3.0), "c2_kp": (2.4, 2.5), "c2_ki": (0.0, 0.001), "c2_kd": (0.0, 0.0)}
    with pytest.warns(tune.LowMarginWarning, match="inner loop"):
        res = tune.pid_cascade(PLANT, bounds=box, population=6, generations=2, seed=1, t_end=2.0)
    assert res.margin_warnings
    assert issubclass(tune.LowMarginWarning, qi.QuadidWarning)
    assert all(f"WARNING: {w}" in res.summary() for w in res.margin_warnings)
    # The recorded text quotes the margin computed independently on the tuned gains.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, *_ = control.stability_margins(_loops(res.gains)["inner"])
    assert any(f"{pm:.1f} deg" in w or f"{20 * np.log10(gm):.1f} dB" in w for w in res.margin_warnings)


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
    rc = tune.cli_main(
        [str(model), "--bounds", "0.1:0.8,0.01:3,0:1,0:0.002", "--population", "12", "--generations", "6", "--t-end", "3"]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "ON BOUND: c1_kp" in out and "ON BOUND: c2_kd" in out
    assert "wider search box: --bounds " in out
    assert " dB" in out and " deg" in out and " rad/s" in out
    rc = tune.cli_main(
        [str(model), "--bounds", "2.9:3,2.4:2.5,0:0.001,0:0", "--population", "4", "--generations", "1", "--t-end", "1", "--json"]
    )
    cap = capsys.readouterr()
    assert rc == 0
    d = json.loads(cap.out)
    assert d["margin_warnings"] and "quadid tune: warning: inner loop" in cap.err
    assert {h["gene"] for h in d["at_bounds"]} >= {"c2_kd"}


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
