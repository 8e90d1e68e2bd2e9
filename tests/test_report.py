"""quadid.report: one self-contained HTML file per report, its sections, warnings and provenance."""

from __future__ import annotations

import hashlib
import json
import os
import re
from html.parser import HTMLParser

import numpy as np
import pytest

import quadid as qi
from quadid import calib, cli, report, tune
from quadid import sim as qsim
from quadid.report import Section


class _Tags(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list = []
        self.stack: list = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def _tags(text: str) -> list:
    p = _Tags()
    p.feed(text)
    return p.tags


@pytest.fixture(scope="module")
def results():
    rng = np.random.default_rng(21)
    u = np.sign(rng.standard_normal(900))
    y = np.zeros(900)
    e = rng.standard_normal(900)
    for k in range(2, 900):
        # Coloured noise: an ARX model leaves correlated residuals (the whiteness test fails).
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.4 * u[k - 1] + 0.3 * (e[k] + 0.9 * e[k - 1])
    d = qi.IdData(y, u, 0.01)
    est, val = d.split(0.6)
    sw = qi.arx_sweep(est, val, na=range(1, 3), nb=range(1, 3), nk=range(1, 3))
    return d, val, sw, qi.resid(sw.best, val)


def test_a_report_is_one_self_contained_file(results, tmp_path):
    d, val, sw, rr = results
    path = tmp_path / "r.html"
    out = qi.report(d, sw, rr, Section(sw.best, data=val), path=path, title="identification")
    assert out == str(path)
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>")
    tags = _tags(text)
    # Nothing that could reach outside the file: no script, no stylesheet link, no external source.
    assert not [t for t, a in tags if t in ("script", "link", "iframe", "object", "embed")]
    for t, a in tags:
        for k in ("src", "href"):
            v = a.get(k)
            assert v is None or v.startswith("#") or v.startswith("data:"), (t, k, v)
    assert not re.search(r"url\(\s*['\"]?(?!#|data:)", text)  # no CSS url() to a resource
    assert "@import" not in text and "@font-face" not in text
    # Every figure is an inline SVG with a caption.
    figures = re.findall(r"<figure class='qi-figure'.*?</figure>", text, re.S)
    assert len(figures) == 1 + 2 + 1 + 2  # iddata; sweep + poles; resid; compare + poles
    for f in figures:
        assert "<svg" in f and "<figcaption>" in f
    # Glyphs are drawn as paths: no font is named in the figures.
    assert "font-family" not in "".join(figures)
    # One section per result, then the provenance.
    assert [a.get("id") for t, a in tags if t == "section"] == ["s1", "s2", "s3", "s4", "provenance"]


def test_a_failed_residual_test_is_a_warning_with_its_meaning(results):
    d, val, sw, rr = results
    assert not rr.white  # the data were made with coloured noise
    text = report.render(rr)
    warn = re.search(r"<ul class='qi-warnings'>(.*?)</ul>", text, re.S).group(1)
    assert "residual whiteness test failed" in warn
    assert f"p = {rr.p_white:.3g}" in warn
    assert "noise polynomial" in warn  # what to do about it


def test_the_summary_table_holds_the_results_numbers(results):
    d, val, sw, rr = results
    text = report.render(sw.best)
    m = sw.best
    rows = dict(re.findall(r"<tr><th scope='row'>(.*?)</th><td>(.*?)</td></tr>", text))
    assert rows["na"] == str(m.na)
    assert float(rows["aic"]) == pytest.approx(m.aic, rel=1e-5)
    assert float(rows["noise_variance"]) == pytest.approx(m.noise_variance, rel=1e-5)


def test_provenance_has_version_hashes_settings_and_seeds(results, tmp_path):
    d, val, sw, rr = results
    res = tune.pid_cascade((*qsim.thesis_arx10105(), 0.004), population=4, generations=1, seed=77, t_end=0.5)
    text = report.render(d, res, settings={"grid": "na 1..2"}, seeds={"split": 5})
    prov = text[text.index("id='provenance'") :]
    assert qi.__version__ in prov and np.__version__ in prov
    h = hashlib.sha256()
    for y, u in zip(d._y, d._u):
        h.update(np.ascontiguousarray(y, dtype="<f8").tobytes())
        h.update(np.ascontiguousarray(u, dtype="<f8").tobytes())
    assert h.hexdigest() in prov  # the data's hash, computed independently
    assert "grid" in prov and "na 1..2" in prov
    assert ">77<" in prov and ">5<" in prov  # the tuning's own seed and the given one


def test_repr_html_shows_the_summary_table():
    ex = qsim.accel_session(24, seed=1)
    cal = calib.accelerometer(ex.means, g=1.0, model="9")
    h = cal._repr_html_()
    assert h.startswith("<div class='qi-repr'>") and "AccelCalibration" in h
    assert f"<th scope='row'>rmse_after</th><td>{cal.rmse_after:.6g}</td>" in h
    lq = tune.lqr(*tune.hover_axis(0.0124)[:2], np.diag([100.0, 30.0]), 1.0, ts=0.004)
    assert "<table class='qi-summary'>" in lq._repr_html_()


def test_calibration_sections_draw_with_their_raw_data():
    ex = qsim.mag_session(duration=20.0, seed=2)
    cal = calib.magnetometer(ex.mag, field_norm=float(ex.truth["field_norm"]))
    text = report.render(Section(cal, data=ex.mag, title="compass"))
    assert text.count("<figure class='qi-figure'") == 2  # norms and the ellipsoid
    assert report.render(cal).count("<figure") == 0  # without raw samples: the table only


def test_figures_and_titled_pairs_are_sections():
    from matplotlib.figure import Figure

    fig = Figure()
    fig.add_subplot(1, 1, 1).plot([0, 1], [1, 0])
    text = report.render(fig, ("the gains", tune.discrete_gains({"c2_kp": 1.0, "c2_ki": 0.1, "c2_kd": 0.01}, 0.004)))
    assert "<h2>Figure 1</h2>" in text and "<h2>the gains</h2>" in text


def test_written_atomically_and_refusing_bad_targets_before_drawing(results, tmp_path, monkeypatch):
    d, val, sw, rr = results
    with pytest.raises(qi.PathError):
        qi.report(d, path=tmp_path)  # a directory
    with pytest.raises(qi.PathError):
        qi.report(d, path="/dev/null")
    target = tmp_path / "keep.html"
    target.write_text("old")
    # A failure while rendering leaves the old file and no temporary file.
    with pytest.raises(qi.InvalidParameterError):
        qi.report(d, object(), path=target)
    assert target.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["keep.html"]


def test_bad_results_are_refused_with_a_typed_error():
    with pytest.raises(qi.InvalidParameterError, match="nothing to report"):
        report.render()
    with pytest.raises(qi.InvalidParameterError, match="cannot report"):
        report.render(object())
    with pytest.raises(qi.InvalidParameterError, match="title"):
        report.render({"kind": "x", "a": 1}, title="")
    with pytest.raises(qi.ResourceLimitError):
        report.render(*([{"a": 1}] * (report.MAX_SECTIONS + 1)))


def test_register_section_plugs_in_a_new_result_kind():
    class Thing:
        def to_dict(self):
            return {"schema": "quadid/1", "kind": "thing", "value": 3.5}

    name = f"{Thing.__module__}.{Thing.__qualname__}"
    report.register_section(name, lambda s: {"warnings": ["thing warning"], "table": [("extra", 1)]})
    text = report.render(Thing())
    assert "thing warning" in text and "<th scope='row'>extra</th>" in text and "<td>3.5</td>" in text


def test_the_report_verb_writes_a_report_of_saved_results(results, tmp_path, capsys):
    d, val, sw, rr = results
    qi.save(sw.best, tmp_path / "model.json")
    qi.save(d, tmp_path / "data.json")
    with open(tmp_path / "other.json", "w") as f:  # a kind without a loader is reported from its dict
        json.dump({"schema": "quadid/1", "kind": "bench_note", "temperature_C": 21.5}, f)
    out = tmp_path / "r.html"
    files = [str(tmp_path / n) for n in ("model.json", "data.json", "other.json")]
    code = cli.main(["report", *files, "-o", str(out), "--json"])
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert info == {"path": str(out), "sections": 3}
    text = out.read_text()
    assert text.count("<figure class='qi-figure'") == 2  # poles of the model, the data's signals
    assert "bench_note" in text and "<th scope='row'>temperature_C</th><td>21.5</td>" in text
    assert cli.main(["report", str(tmp_path / "missing.json"), "-o", str(out)]) == 2
    assert cli.main(["report", str(tmp_path / "model.json"), "-o", str(tmp_path)]) == 2
    assert "PathError" in capsys.readouterr().err


_DEMO: dict = {}


@pytest.fixture(scope="session")
def demo_dir(tmp_path_factory):
    """One demo run for every test that looks at its report (the browser tests too)."""
    if "run" not in _DEMO:
        out = tmp_path_factory.mktemp("demo") / "quadid-demo"
        _DEMO["run"] = (out, qi.demo(str(out), quiet=True))
    return _DEMO["run"]


def test_demo_writes_its_report(demo_dir):
    out, s = demo_dir
    path = out / "report.html"
    assert "report.html" in s["artefacts"]
    text = path.read_text()
    for title in ("Accelerometer calibration", "Balancing", "ARX sweep", "Residual analysis", "GA tuning", "LQR"):
        assert title in text
    assert text.count("<figure class='qi-figure'") >= 12
