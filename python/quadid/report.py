"""Self-contained HTML reports of quadid results: ``qi.report(...)`` and ``quadid report``.

A report is one HTML file that needs nothing else: figures are inlined as SVG (glyphs drawn as
paths, so no font is fetched), the style sheet is inline, there is no script, no link to a
network resource, no CDN. Each result gets a section with its summary table, its figures
(:mod:`quadid.plot`), its warnings in plain words (for example a failed residual test and what
it means) and its text summary; a provenance block at the end records the quadid version, the
versions of the numeric libraries, a SHA-256 of every result and data set, the settings and the
seeds. The file is written atomically (:func:`quadid.io.write_text_atomic`).

A section draws the figures :mod:`quadid.plot` registers for the result's kind
(:func:`quadid.plot.register`), lists the result's own ``warnings`` and tabulates its
``to_dict()``; a handler registered per result class (:func:`register_section`) adds warnings
in plain words and rows of its own. A new kind of result joins the reports with its figure's
registration alone.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import html
import io as _io
import json
import math
import platform
import sys
import types
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .errors import InvalidParameterError, LogFormatError, QuadidError, ResourceLimitError

__all__ = ["Section", "report", "render", "register_section", "summary_html", "summary_rows", "cli_main", "MAX_SECTIONS"]

#: results one report may hold
MAX_SECTIONS = 500
#: rows of a summary table at most (longer tables end with a row saying how many were left out)
MAX_ROWS = 60


def __dir__() -> List[str]:
    return sorted(__all__)


@dataclass
class Section:
    """One section of a report: ``obj`` (a result, or None), ``title``, ``data`` (what some
    figures need besides the result: the raw samples of a calibration, the validation
    :class:`~quadid.IdData` of a model), extra ``figures`` (matplotlib figures or axes),
    ``table`` rows ``(name, value)``, a ``grid`` (a table with a header row), ``warnings`` and
    free ``text``. The handler registered for
    ``obj``'s class adds its own table, figures and warnings to these."""

    obj: Any = None
    title: Optional[str] = None
    data: Any = None
    figures: Sequence[Any] = ()
    table: Sequence[Tuple[str, Any]] = ()
    warnings: Sequence[str] = ()
    text: str = ""
    settings: Mapping[str, Any] = field(default_factory=dict)
    #: a table with a header row: ``[[col, col, ...], [value, value, ...], ...]``
    grid: Sequence[Sequence[Any]] = ()


#: (qualified class name or JSON kind) -> handler(section) -> dict(figures=, warnings=, table=)
_HANDLERS: Dict[str, Callable[[Section], Dict[str, Any]]] = {}


def register_section(name: str, handler: Callable[[Section], Dict[str, Any]]) -> None:
    """Makes reports draw results of class ``name`` (``"quadid.ident.PolyModel"``, the class's
    module and name, base classes included) or of the saved JSON ``kind`` with ``handler``:
    ``handler(section)`` returns a dict with optional ``figures`` (list of matplotlib figures
    or axes), ``warnings`` (list of str) and ``table`` (list of (name, value))."""
    if not isinstance(name, str) or not name:
        raise InvalidParameterError(f"name = {name!r}: expected a class name such as 'quadid.ident.PolyModel' or a kind")
    if not callable(handler):
        raise InvalidParameterError(f"handler = {handler!r}: must be callable")
    _HANDLERS[name] = handler


def _handler(obj: Any) -> Optional[Callable[[Section], Dict[str, Any]]]:
    if isinstance(obj, Mapping) and isinstance(obj.get("kind"), str) and obj["kind"] in _HANDLERS:
        return _HANDLERS[obj["kind"]]
    for cls in type(obj).__mro__:
        h = _HANDLERS.get(f"{cls.__module__}.{cls.__qualname__}")
        if h is not None:
            return h
    return None


# -- summary tables ---------------------------------------------------------------------------


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        return "NaN" if math.isnan(x) else (f"{x:.6g}" if math.isfinite(x) else str(x))
    if isinstance(v, (complex, np.complexfloating)):
        return f"{complex(v):.4g}"
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        inner = ", ".join(_fmt(x) for x in list(v)[:12])
        return f"[{inner}{', ...' if len(v) > 12 else ''}]"
    if isinstance(v, Mapping):
        inner = ", ".join(f"{k}: {_fmt(x)}" for k, x in list(v.items())[:12])
        return "{" + inner + (", ..." if len(v) > 12 else "") + "}"
    s = str(v)
    return s if len(s) <= 200 else s[:197] + "..."


def _small(v: Any) -> bool:
    if v is None or isinstance(v, (bool, str, int, float, np.integer, np.floating)):
        return not isinstance(v, str) or len(v) <= 200
    if isinstance(v, (list, tuple)) and len(v) <= 12:
        return all(isinstance(x, (bool, int, float, str, np.integer, np.floating)) or x is None for x in v)
    if isinstance(v, Mapping) and len(v) <= 8:
        return all(_small(x) and not isinstance(x, Mapping) for x in v.values())
    return False


def _to_dict(obj: Any) -> Optional[Dict[str, Any]]:
    if isinstance(obj, Mapping):
        return dict(obj)
    fn = getattr(obj, "to_dict", None)
    if callable(fn):
        try:
            d = fn()
        except QuadidError:
            return None
        return d if isinstance(d, dict) else None
    return None


def _summary_dict(obj: Any) -> Optional[Dict[str, Any]]:
    # to_dict() first; a result that is not saved (a flight log) has its summary() as plain data.
    d = _to_dict(obj)
    if d is None and callable(getattr(obj, "summary", None)):
        try:
            sm = obj.summary()
        except (QuadidError, TypeError):
            return None
        d = dict(sm) if isinstance(sm, Mapping) else None
    return d


def summary_rows(obj: Any) -> List[Tuple[str, str]]:
    """The (name, formatted value) rows of ``obj``'s summary table: the short entries of its
    ``to_dict()`` (or ``summary()`` dict: numbers, flags, names and lists of up to 12 numbers),
    the schema left out."""
    d = _summary_dict(obj)
    rows: List[Tuple[str, str]] = []
    if d is None:
        if isinstance(obj, float):
            return [("value", _fmt(float(obj)))]
        return [("object", type(obj).__name__)]
    for k, v in d.items():
        if k in ("schema",) or not isinstance(k, str):
            continue
        if _small(v):
            rows.append((k, _fmt(v)))
    if len(rows) > MAX_ROWS:
        n = len(rows) - MAX_ROWS
        rows = rows[:MAX_ROWS] + [("...", f"{n} more rows left out")]
    return rows


def _table_html(rows: Sequence[Tuple[str, Any]]) -> str:
    if not rows:
        return ""
    body = "".join(
        f"<tr><th scope='row'>{html.escape(str(k))}</th><td>{html.escape(v if isinstance(v, str) else _fmt(v))}</td></tr>"
        for k, v in rows
    )
    return f"<table class='qi-summary'><tbody>{body}</tbody></table>"


def summary_html(obj: Any) -> str:
    """``obj``'s summary table as an HTML fragment (the ``_repr_html_`` of quadid results)."""
    title = html.escape(type(obj).__name__)
    return f"<div class='qi-repr'><strong>{title}</strong>{_table_html(summary_rows(obj))}</div>"


# -- handlers ---------------------------------------------------------------------------------
#
# A section's figures come from quadid.plot's registry (plot.figures: every figure registered
# for the result's kind, those that need data when the section has data); its warnings from the
# result's own ``warnings`` (a list of str) when it has them; its table from its to_dict() (or
# summary() dict). A section handler adds what those cannot say: warnings in plain words, rows of
# its own, or (a "figures" entry) figures that replace the registered ones. A new kind of result
# therefore appears in reports as soon as it has a registered figure (quadid.plot.register).


def _p() -> Any:
    from . import plot

    return plot


def _h_sweep(s: Section) -> Dict[str, Any]:
    sw = s.obj
    warn = []
    for e in sw.edges:
        warn.append(
            f"the chosen {e.get('order')} = {e.get('value')} sits on the {e.get('bound')} bound of the grid: "
            "the best structure may lie outside it; widen the grid and sweep again"
        )
    r = sw.best_row
    table = [("chosen structure", f"na={r['na']} nb={r['nb']} nk={r['nk']}"), ("structures", len(sw.table))]
    return {"warnings": warn + list(sw.best.warnings), "table": table}


def _h_resid(s: Section) -> Dict[str, Any]:
    r = s.obj
    warn = []
    if not r.white:
        warn.append(
            f"residual whiteness test failed (Ljung-Box p = {r.p_white:.3g}, {r.n_outside_auto} of {r.max_lag} lags outside "
            "the band): the one-step errors are still correlated, so the model leaves dynamics or coloured noise "
            "unexplained; try higher orders or a model with a noise polynomial (ARMAX, BJ)"
        )
    if not r.independent:
        warn.append(
            f"input-residual independence test failed (p = {', '.join(f'{p:.3g}' for p in r.p_indep)}): the errors still "
            "depend on the input, so the input-output dynamics are not fully captured (or the data were taken in "
            "closed loop, where feedback correlates input and noise)"
        )
    return {"warnings": warn, "table": [("verdict", r.verdict)]}


def _h_compare(s: Section) -> Dict[str, Any]:
    out: Dict[str, Any] = {"table": [("description", s.obj.describe())]}
    if getattr(s.obj, "_trace", None) is None:
        out["figures"] = []  # a loaded fit carries no series: its section is the table alone
    return out


def _h_cal(s: Section) -> Dict[str, Any]:
    c = s.obj
    warn = []
    if not getattr(c, "converged", True):
        warn.append(f"the calibration fit did not converge ({getattr(c, 'termination', '')}); do not use it")
    if hasattr(c, "coverage") and c.coverage < 0.5:
        warn.append(
            f"only {100 * c.coverage:.0f} % of the sphere of directions was visited: the ellipsoid is poorly constrained "
            "in the missing directions; rotate the sensor through more orientations"
        )
    return {"warnings": warn}


def _h_balance(s: Section) -> Dict[str, Any]:
    b = s.obj
    ch = b.change_percent()
    warn = [
        f"{m}: vibration strength rose by {ch[m]:.1f} % from {b.conditions[0]!r} to {b.conditions[-1]!r}"
        for m in b.motors
        if math.isfinite(ch[m]) and ch[m] > 0
    ]
    return {"warnings": warn}


def _h_response(s: Section) -> Dict[str, Any]:
    warn = [] if s.obj.stable else [f"the closed loop is unstable (largest pole radius {s.obj.max_pole_radius:.4f})"]
    return {"warnings": warn}


def _h_tune(s: Section) -> Dict[str, Any]:
    t = s.obj
    figs = [_p().convergence(t)] if t.history else []
    if t.response is not None:
        figs.append(_p().response(t.response))
    warn = list(t.margin_warnings)
    for hit in t.at_bounds:
        warn.append(
            f"gain {hit.get('gene')} = {_fmt(hit.get('value'))} sits at the {hit.get('bound')} bound of the search box: "
            f"the optimum may lie outside it; search again in {_fmt(hit.get('suggested_bounds'))}"
        )
    table = [(k, _fmt(v)) for k, v in t.gains.items()] + [("cost", _fmt(t.cost)), ("seed", t.seed)]
    return {"figures": figs, "warnings": warn, "table": table}


def _h_lqr(s: Section) -> Dict[str, Any]:
    return {"table": [("K", _fmt(np.asarray(s.obj.K)))]}


def _h_experiment(s: Section) -> Dict[str, Any]:
    # An experiment without a time axis (a static session) has no time-series figure.
    return {} if "t" in s.obj.data else {"figures": []}


def _h_rig(s: Section) -> Dict[str, Any]:
    return {"table": [("samples", len(s.obj["reference"])), ("seed", s.obj.get("seed"))]}


def _h_cutoff(s: Section) -> Dict[str, Any]:
    c = s.obj
    warn = [] if c.satisfied else [f"the proposed cut-off {c.cutoff:.3g} Hz is above Nyquist ({c.fs / 2:g} Hz): sample faster"]
    return {"warnings": warn}


def _h_log(s: Section) -> Dict[str, Any]:
    lg = s.obj
    warn = []
    if lg.damage:
        warn.append(f"{len(lg.damage)} byte range(s) of the file could not be decoded (damage); data there is missing")
    if lg.dropouts:
        lost = sum(d.duration for d in lg.dropouts)
        warn.append(f"the logger reported {len(lg.dropouts)} dropout(s), {lost:.3f} s of data lost")
    if not lg.complete:
        warn.append("the log is incomplete (the file ends inside a record)")
    return {"warnings": warn}


def _h_fleet(s: Section) -> Dict[str, Any]:
    # A batch's fleet report: every log whose identified figure deviates from its vehicle's
    # own history, with the figure, its value, the vehicle's median and the robust z score; and
    # every failed log with its stage and reason.
    obj = s.obj
    summ = obj.summary()
    fails = obj.failures if isinstance(getattr(obj, "failures", None), list) else obj.failures()
    warn = [
        f"{f['path']} ({f['vehicle']}, {f['axis']}): {f['figure']} = {f['value']:.4g} against the vehicle's median "
        f"{f['median']:.4g} (z = {f['z']:.3g})"
        for f in summ.get("flagged", [])
    ]
    for f in fails:
        warn.append(
            f"failed: {f.get('path')} at stage {f.get('stage')}: {f.get('error_type', '')} {f.get('message', '')}".rstrip()
        )
    n_rows = len(obj.rows())
    return {"warnings": warn, "table": [("results", n_rows), ("flagged", len(summ.get("flagged", []))), ("failed", len(fails))]}


for _name, _h in (
    ("quadid.ident.SweepResult", _h_sweep),
    ("quadid.ident.ResidResult", _h_resid),
    ("quadid.ident.CompareResult", _h_compare),
    ("quadid.calib.AccelCalibration", _h_cal),
    ("quadid.calib.MagCalibration", _h_cal),
    ("quadid.calib.GyroCalibration", _h_cal),
    ("quadid.vibration.BalanceReport", _h_balance),
    ("quadid.tune.CascadeResponse", _h_response),
    ("quadid.tune.TuneResult", _h_tune),
    ("quadid.tune.LqrResult", _h_lqr),
    ("quadid.quadsim.Experiment", _h_experiment),
    ("quadid.sim.RigRun", _h_rig),
    ("quadid.filters.CutoffProposal", _h_cutoff),
    ("quadid.logs.FlightLog", _h_log),
    ("quadid.batch.BatchResult", _h_fleet),
    ("quadid.batch.Catalog", _h_fleet),
):
    register_section(_name, _h)


# -- rendering --------------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:0 auto;max-width:1000px;padding:1em 2em;color:#222}
h1{font-size:1.6em;border-bottom:2px solid #246;padding-bottom:.2em}
h2{font-size:1.25em;margin-top:2em;border-bottom:1px solid #ccc}
table.qi-summary{border-collapse:collapse;margin:.5em 0;font-size:.9em}
table.qi-summary th,table.qi-summary td{border:1px solid #ddd;padding:2px 8px;text-align:left;vertical-align:top}
table.qi-summary th{background:#f3f5f8;font-weight:600}
figure.qi-figure{margin:1em 0;display:block}
figure.qi-figure svg{max-width:100%;height:auto;display:block}
figcaption{font-size:.85em;color:#444;margin-top:.3em}
ul.qi-warnings{background:#fff4e5;border-left:4px solid #e69500;padding:.5em 1em .5em 2em}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto;font-size:.8em}
section.qi-provenance{font-size:.85em}
"""


def _figure_of(x: Any) -> Any:
    from matplotlib.figure import Figure

    if isinstance(x, (list, tuple)) and x:
        x = x[0]
    if isinstance(x, np.ndarray) and x.size:
        x = x.ravel()[0]
    if isinstance(x, Figure):
        return x
    fig = getattr(x, "figure", None)
    if isinstance(fig, Figure):
        return fig
    raise InvalidParameterError(f"figures: expected matplotlib figures or axes, got {type(x).__name__}")


def _svg(fig: Any) -> str:
    import matplotlib

    buf = _io.StringIO()
    with matplotlib.rc_context({"svg.fonttype": "path", "svg.hashsalt": "quadid", "svg.image_inline": True}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    start = text.find("<svg")
    if start < 0:  # pragma: no cover - matplotlib always writes an <svg> element
        raise InvalidParameterError("a figure did not render as SVG")
    return text[start:]


def _close(fig: Any) -> None:
    # Figures a caller drew through pyplot are released once they are in the report.
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close(fig)


def _sha(obj: Any) -> Optional[str]:
    from .data import IdData

    h = hashlib.sha256()
    if isinstance(obj, IdData):
        for y, u in zip(obj._y, obj._u):
            h.update(np.ascontiguousarray(y, dtype="<f8").tobytes())
            h.update(np.ascontiguousarray(u, dtype="<f8").tobytes())
        return h.hexdigest()
    if isinstance(obj, np.ndarray) and obj.dtype.kind in "fiub":
        h.update(np.ascontiguousarray(obj, dtype="<f8").tobytes())
        return h.hexdigest()
    d = _to_dict(obj)
    if d is None:
        return None
    from .io import _clean

    try:
        h.update(json.dumps(_clean(d), sort_keys=True, allow_nan=False, default=str).encode())
    except (TypeError, ValueError):
        return None
    return h.hexdigest()


def _seed_of(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return obj.get("seed")
    s = getattr(obj, "seed", None)
    return s if isinstance(s, (int, np.integer)) and not isinstance(s, bool) else None


def _as_section(x: Any, k: int) -> Section:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    if isinstance(x, Section):
        return x
    if isinstance(x, (Figure, Axes)):
        return Section(obj=None, title=f"Figure {k + 1}", figures=[x])
    if isinstance(x, tuple) and len(x) == 2 and isinstance(x[0], str):
        return Section(obj=x[1], title=x[0])
    return Section(obj=x)


def _check_section(s: Section, k: int) -> None:
    if s.title is not None and not isinstance(s.title, str):
        raise InvalidParameterError(f"results[{k}].title = {s.title!r}: expected a string")
    if not isinstance(s.text, str):
        raise InvalidParameterError(f"results[{k}].text: expected a string")
    for name in ("figures", "table", "warnings", "grid"):
        v = getattr(s, name)
        if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple)):
            raise InvalidParameterError(f"results[{k}].{name}: expected a list")
    if not all(isinstance(w, str) for w in s.warnings):
        raise InvalidParameterError(f"results[{k}].warnings: expected a list of strings")
    if not all(isinstance(r, (list, tuple)) and len(r) == 2 for r in s.table):
        raise InvalidParameterError(f"results[{k}].table: expected (name, value) rows")
    if not isinstance(s.settings, Mapping):
        raise InvalidParameterError(f"results[{k}].settings: expected a dict")
    if s.grid and not all(isinstance(r, (list, tuple)) and len(r) == len(s.grid[0]) for r in s.grid):
        raise InvalidParameterError(f"results[{k}].grid: expected rows of {len(s.grid[0])} values (the header's length)")
    if s.obj is None and not s.figures and not s.table and not s.text and not s.grid:
        raise InvalidParameterError(f"results[{k}]: nothing to report (no result, figure, table or text)")
    if (
        s.obj is not None
        and _handler(s.obj) is None
        and _to_dict(s.obj) is None
        and not isinstance(s.obj, float)
        and not _p().has_figures(s.obj)
    ):
        raise InvalidParameterError(
            f"results[{k}]: cannot report a {type(s.obj).__name__} (no registered section handler and no to_dict())"
        )


def _section_html(s: Section, k: int, prov: Dict[str, Any]) -> str:
    obj = s.obj
    title = s.title or (type(obj).__name__ if obj is not None else f"Section {k + 1}")
    if isinstance(obj, Mapping) and isinstance(obj.get("kind"), str) and s.title is None:
        title = obj["kind"]
    out = [f"<section class='qi-section' id='s{k + 1}'><h2>{html.escape(title)}</h2>"]
    extra: Dict[str, Any] = {}
    h = _handler(obj) if obj is not None else None
    if h is not None:
        extra = dict(h(s) or {})
    if obj is not None and "figures" not in extra:
        extra["figures"] = _p().figures(obj, s.data) if _p().has_figures(obj) else []
    if obj is not None and "warnings" not in extra:
        own = getattr(obj, "warnings", None)
        extra["warnings"] = list(own) if isinstance(own, list) and all(isinstance(w, str) for w in own) else []
    rows = list(s.table) + list(extra.get("table", []))
    if obj is not None:
        rows += summary_rows(obj)
    out.append(_table_html(rows))
    if s.grid:
        head = "".join(f"<th scope='col'>{html.escape(str(c))}</th>" for c in s.grid[0])
        body = "".join(
            "<tr>" + "".join(f"<td>{html.escape(c if isinstance(c, str) else _fmt(c))}</td>" for c in r) + "</tr>"
            for r in s.grid[1:]
        )
        out.append(f"<table class='qi-summary qi-grid'><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
    warns = list(s.warnings) + list(extra.get("warnings", []))
    if warns:
        out.append("<ul class='qi-warnings'>" + "".join(f"<li>{html.escape(w)}</li>" for w in warns) + "</ul>")
    from .plot import caption

    for j, f in enumerate(list(extra.get("figures", [])) + list(s.figures)):
        fig = _figure_of(f)
        cap = caption(fig)
        try:
            svg = _svg(fig)
        finally:
            _close(fig)
        cap_html = f"<figcaption>Figure {k + 1}.{j + 1}. {html.escape(cap)}</figcaption>"
        out.append(f"<figure class='qi-figure' id='f{k + 1}-{j + 1}'>{svg}{cap_html}</figure>")
    text = s.text
    if not text and obj is not None and callable(getattr(obj, "summary", None)):
        try:
            sm = obj.summary()
        except (QuadidError, TypeError):
            sm = None
        text = sm if isinstance(sm, str) else ""
    if text:
        out.append(f"<pre>{html.escape(text)}</pre>")
    out.append("</section>")
    for name, v in (("result", obj), ("data", s.data)):
        if v is None:
            continue
        digest = _sha(v)
        if digest:
            prov["hashes"].append((f"{k + 1}. {title}: {name} ({type(v).__name__})", digest))
    seed = _seed_of(obj) if obj is not None else None
    if seed is not None:
        prov["seeds"].append((f"{k + 1}. {title}", seed))
    for key, v in s.settings.items():
        prov["settings"].append((f"{k + 1}. {title}: {key}", _fmt(v)))
    return "".join(out)


def render(
    *results: Any,
    title: str = "quadid report",
    settings: Optional[Mapping[str, Any]] = None,
    seeds: Optional[Mapping[str, Any]] = None,
) -> str:
    """The HTML text of the report of ``results`` (see :func:`report`)."""
    from . import __version__

    if not isinstance(title, str) or not title.strip():
        raise InvalidParameterError(f"title = {title!r}: expected a non-empty string")
    for name, m in (("settings", settings), ("seeds", seeds)):
        if m is not None and not isinstance(m, Mapping):
            raise InvalidParameterError(f"{name} = {m!r}: expected a dict")
    if not results:
        raise InvalidParameterError("results: nothing to report (give at least one result)")
    if len(results) > MAX_SECTIONS:
        raise ResourceLimitError(f"results: {len(results)} results, more than MAX_SECTIONS = {MAX_SECTIONS} per report")
    sections = [_as_section(x, k) for k, x in enumerate(results)]
    for k, s in enumerate(sections):
        _check_section(s, k)
    import matplotlib

    prov: Dict[str, Any] = {"hashes": [], "seeds": [], "settings": []}
    body = [_section_html(s, k, prov) for k, s in enumerate(sections)]
    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    versions = [
        ("quadid", __version__),
        ("python", platform.python_version()),
        ("numpy", np.__version__),
        ("matplotlib", matplotlib.__version__),
        ("platform", platform.platform()),
        ("generated (UTC)", now),
    ]
    prov["settings"] = [(k, _fmt(v)) for k, v in (settings or {}).items()] + prov["settings"]
    prov["seeds"] = [(k, _fmt(v)) for k, v in (seeds or {}).items()] + prov["seeds"]
    pv = ["<section class='qi-provenance' id='provenance'><h2>Provenance</h2>", "<h3>Software</h3>", _table_html(versions)]
    pv += ["<h3>SHA-256 of results and data</h3>", _table_html(prov["hashes"]) or "<p>none</p>"]
    pv += ["<h3>Settings</h3>", _table_html(prov["settings"]) or "<p>none given</p>"]
    pv += ["<h3>Seeds</h3>", _table_html(prov["seeds"]) or "<p>none (no stochastic result)</p>", "</section>"]
    toc = "".join(
        f"<li><a href='#s{k + 1}'>{html.escape(s.title or (type(s.obj).__name__ if s.obj is not None else f'Section {k + 1}'))}</a></li>"
        for k, s in enumerate(sections)
    )
    t = html.escape(title)
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        # Nothing in the page may reach the network: this policy makes the browser refuse it.
        "<meta http-equiv='Content-Security-Policy' content=\"default-src 'none'; style-src 'unsafe-inline'; img-src data:\">"
        f"<title>{t}</title><style>{_CSS}</style></head><body>"
        f"<h1>{t}</h1><nav><ol>{toc}<li><a href='#provenance'>Provenance</a></li></ol></nav>"
        + "".join(body)
        + "".join(pv)
        + "</body></html>\n"
    )


def report(
    *results: Any,
    path: Any = "report.html",
    title: str = "quadid report",
    settings: Optional[Mapping[str, Any]] = None,
    seeds: Optional[Mapping[str, Any]] = None,
) -> str:
    """Writes one self-contained HTML report of ``results`` to ``path`` (atomically) and returns
    the path written.

    Each result is a quadid result object, a dict read from a saved JSON file, a matplotlib
    figure, a ``(title, result)`` pair or a :class:`Section` (which also carries the data some
    figures need: ``Section(model, data=validation)`` adds the validation overlay,
    ``Section(mag_cal, data=raw_points)`` the calibrated norms and the ellipsoid). ``settings``
    and ``seeds`` go into the provenance block, with the seeds the results carry themselves.
    The target is checked before anything is drawn (:func:`quadid.io.check_target`)."""
    from .io import check_target, write_text_atomic

    check_target(path)
    text = render(*results, title=title, settings=settings, seeds=seeds)
    return str(write_text_atomic(path, text))


# -- command line -----------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:  # argparse's own exit code for usage errors is 2 too
        raise InvalidParameterError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="quadid report",
        description="Writes one self-contained HTML report (figures inlined, no network access) of saved quadid results.",
    )
    p.add_argument("files", nargs="+", metavar="RESULT.json", help="results saved by quadid (qi.save, --out, quadid demo)")
    p.add_argument("-o", "--out", default="report.html", metavar="FILE", help="the HTML file to write (default report.html)")
    p.add_argument("--title", default="quadid report", help="the report's title")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    return p


def _read_result(path: str) -> Any:
    from .io import check_source, load

    try:
        return load(path)
    except LogFormatError as exc:
        # A quadid file of a kind without a loader is still reported, from its dict.
        if "unknown kind" not in str(exc):
            raise
    text = check_source(path).read_text(encoding="utf-8")
    return json.loads(text)


def cli_main(argv: Sequence[str]) -> int:
    """``quadid report RESULT.json... -o report.html``."""
    if isinstance(argv, (str, bytes)) or not isinstance(argv, (list, tuple)) or not all(isinstance(a, str) for a in argv):
        raise InvalidParameterError(f"argv = {argv!r}: expected a list of strings")
    try:
        args = _parser().parse_args(list(argv))
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else 0
    from .io import check_target

    check_target(args.out, "--out")
    results = [(p, _read_result(p)) for p in args.files]
    out = report(*[(f"{p}", r) for p, r in results], path=args.out, title=args.title)
    if args.json:
        print(json.dumps({"path": out, "sections": len(results)}))
    else:
        print(f"wrote {out} ({len(results)} section(s))")
    return 0


class _CallableModule(types.ModuleType):
    """``qi.report(...)`` calls :func:`report`; ``qi.report`` stays this module (its
    ``__name__`` is ``quadid.report``, its functions stay reachable as attributes)."""

    def __call__(self, *results: Any, **kwargs: Any) -> str:
        return report(*results, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
