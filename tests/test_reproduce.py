"""quadid reproduce: every reproduced chapter-5 number in its accepted range, beside the thesis."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from quadid import cli, reproduce

# The thesis' values, copied here from the thesis (chapter 5) independently of quadid.reproduce.
THESIS = {
    "accelerometer RMSE of |a| - g before": 0.015470,
    "accelerometer RMSE of |a| - g after": 0.000426,
    "M1 before balancing": (1.09, 1.99),  # (Table 5.9, Table 5.10)
    "total after balancing": (0.43, 1.09),
    "thrust coefficient kT": 1.075e-5,
    "drag coefficient ktau": 9.7e-6,
    "Ix (roll)": 0.0124,
    "Iy (pitch)": 0.0128,
    "Iz (yaw)": 0.0281,
    "ARX10105 fit, validation PRBS": 75.84,
    "ARMAX4342 fit, validation PRBS": 57.38,
    "ARMAX4342 fit, validation square": 79.18,
    "ARMAX3331 fit, validation square": 75.2,
    "BJ23221 fit, validation PRBS": 58.33,
    "BJ23221 fit, training (1-step)": 98.09,
    "RMSE training": 1.4977,
    "RMSE checking": 1.5074,
    "rules": 8,
    "a1": -0.579,
    "a10": 0.055,
    "b5": -0.005,
    "b14": -0.0007,
    "GA c1_kp": 2.82,
    "GA c2_kp": 0.523,
    "GA c2_ki": 0.0289,
    "GA c2_kd": 0.0254,
    "K1[1]": 6.2724,
    "K1[2]": 3.3090,
    "K2[1]": 4.9891,
    "K3[1]": 35.2289,
    "K4[2]": 3.5831,
    "Bryson Q11 = 1/0.35^2": 8.16,
    "Bryson R = 1/u_max^2": 0.0025,
}


@pytest.fixture(scope="module")
def summary():
    return reproduce.run(seed=2024)


def _rows(summary, key=None):
    return [row for r in summary["results"] if key is None or r["key"] == key for row in r["rows"]]


def test_every_registered_result_is_computed(summary):
    keys = [r["key"] for r in summary["results"]]
    assert keys == ["5.5", "5.9", "5.10", "5.11-5.13", "5.15", "5.15-pem", "5.16", "5.7.3", "5.18", "5.20"]
    assert summary["rows"] == sum(len(r["rows"]) for r in summary["results"]) >= 60


@pytest.mark.parametrize("key", ["5.5", "5.9", "5.10", "5.11-5.13", "5.15", "5.15-pem", "5.16", "5.7.3", "5.18", "5.20"])
def test_each_number_lies_in_its_accepted_range(summary, key):
    rows = _rows(summary, key)
    assert rows
    for row in rows:
        assert math.isfinite(row["thesis"]) and row["why"], row
        assert row["lo"] <= row["ours"] <= row["hi"], row
        assert row["agrees"]


def test_the_thesis_values_are_the_published_ones(summary):
    by_name = {}
    for r in summary["results"]:
        for row in r["rows"]:
            by_name.setdefault(row["quantity"], []).append(row["thesis"])
    for name, want in THESIS.items():
        want = list(want) if isinstance(want, tuple) else [want]
        assert by_name[name] == pytest.approx(want, rel=1e-12), name


def test_tolerances_are_tight_where_the_simulation_is_built_to_reproduce(summary):
    rows = {row["quantity"]: row for row in _rows(summary)}
    # LQR on the printed realisation: to the 4th decimal the table prints.
    for k in ("K1[1]", "K1[2]"):
        assert rows[k]["hi"] - rows[k]["lo"] <= 4e-4 + 1e-12
        assert abs(rows[k]["ours"] - rows[k]["thesis"]) <= 2e-4
    # Inertias within 1 %, coefficients within their 3-sigma band of 0.1 % of the value.
    for k in ("Ix (roll)", "Iy (pitch)", "Iz (yaw)"):
        assert abs(rows[k]["ours"] / rows[k]["thesis"] - 1.0) <= 0.01
    assert abs(rows["thrust coefficient kT"]["ours"] / 1.075e-5 - 1.0) < 1e-3
    # Vibration: each motor 0-12 % above the thesis' value (the simulated rotor harmonics).
    for k in ("M1 before balancing", "M3 after balancing"):
        for row in [r for r in _rows(summary) if r["quantity"] == k]:
            assert 1.0 <= row["ours"] / row["thesis"] <= 1.12


def test_the_chosen_structure_and_coefficients(summary):
    rows = {row["quantity"]: row for row in _rows(summary, "5.16")}
    assert rows["chosen na (AIC)"]["ours"] == 10 and rows["chosen nk (AIC)"]["ours"] == 5
    a = np.array([rows[f"a{i}"]["ours"] for i in range(1, 11)])
    a_thesis = np.array([-0.579, -0.115, -0.571, -0.010, 0.0728, 0.035, -0.012, 0.075, 0.052, 0.055])
    assert np.max(np.abs(a - a_thesis)) < 0.03


def test_terminal_table_json_and_html(tmp_path, capsys):
    assert cli.main(["reproduce", "--only", "5.20", "5.11-5.13", "--out", str(tmp_path), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert [r["key"] for r in payload["results"]] == ["5.11-5.13", "5.20"]
    assert payload["agree"] == payload["rows"]
    saved = json.loads((tmp_path / "reproduce.json").read_text())
    assert saved["rows"] == payload["rows"] and saved["kind"] == "reproduce"
    text = (tmp_path / "reproduce.txt").read_text()
    assert "K1[1]" in text and "6.2724" in text and f"{payload['agree']} of {payload['rows']}" in text
    html = (tmp_path / "reproduce.html").read_text()
    assert "<table class='qi-summary qi-grid'>" in html and "35.2289" in html
    assert html.count("<figure class='qi-figure'") >= 2  # the test bed and the LQR poles
    assert cli.main(["reproduce", "--only", "9.99"]) == 2
    assert "unknown result" in capsys.readouterr().err


def test_a_result_is_added_with_a_few_lines():
    def compute(ctx):
        return [reproduce.close("one plus one", "-", 2.0, 1.0 + 1.0, 0.0, "arithmetic")], []

    reproduce.register("9.1", "an added result", compute)
    try:
        s = reproduce.run(only=["9.1"])
        assert s["results"][0]["rows"][0]["agrees"] and s["agree"] == 1
    finally:
        reproduce._ENTRIES.pop("9.1")
    with pytest.raises(Exception, match="callable"):
        reproduce.register("9.2", "x", None)


def test_every_chapter_5_result_is_computed_and_none_is_pending(summary):
    assert summary["pending"] == [] and reproduce.pending() == []


def test_a_result_waiting_for_a_method_is_listed_with_the_thesis_numbers(tmp_path, monkeypatch):
    monkeypatch.setitem(reproduce.PENDING, "9.8", ("a later result (Table 9.8)", "fit 12.34 %", "a method not written yet"))
    s = reproduce.run(only=["5.20"])
    pend = {p["key"]: p for p in s["pending"]}
    assert set(pend) == {"9.8"}
    assert "12.34" in pend["9.8"]["thesis"] and "not written yet" in pend["9.8"]["needs"]
    text = reproduce.format_table(s)
    assert "9.8  a later result" in text and "not computed yet" in text
    html = (Path(reproduce.write(s, tmp_path)["html"])).read_text()
    assert "Not computed yet" in html and "12.34" in html
    # Registering the result takes it off the list.
    reproduce.register("9.8", "later", lambda ctx: ([], []))
    try:
        assert "9.8" not in {p["key"] for p in reproduce.pending()}
    finally:
        reproduce._ENTRIES.pop("9.8")


def test_the_prediction_error_rows_and_the_anfis_selection(summary):
    pem = {row["quantity"]: row for row in _rows(summary, "5.15-pem")}
    assert len(pem) == 9  # 3 models x (PRBS, square, training)
    for row in pem.values():
        assert row["ours"] >= row["thesis"] - 10.0
    (cmp,) = summary["objects"]["5.15-pem"]
    assert cmp.names == ["ARMAX4342", "ARMAX3331", "BJ23221"] and cmp.datasets == ["PRBS", "square", "estimation"]
    an = {row["quantity"]: row for row in _rows(summary, "5.7.3")}
    assert an["first selected input: lag of y"]["ours"] == 1 and an["rules"]["ours"] == 8
    assert 0.0 < an["RMSE checking"]["ours"] < 1.5074
