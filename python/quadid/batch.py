"""Batch identification over many flight logs: a resumable local engine, a SQLite catalogue,
Dask when one machine is not enough, and fleet summaries.

Owns: the per-log job (read, rate-loop extraction, model fit, validation, residual tests,
optional vibration and step-response figures), the engines that run it over many logs (local
threads or processes, Dask distributed), the SQLite catalogue of logs, runs, results and
failures, its queries and exports, fleet summaries and deviation flags, and ``quadid batch``.
Leaves to others: reading logs and their rate-loop presets (:mod:`quadid.logs`), the estimators
(:mod:`quadid.ident`, ``quadcore::ident``; the parallel in-memory fits are
``quadcore::batch``), vibration figures (:mod:`quadid.vibration`).

>>> import quadid as qi
>>> spec = qi.batch.Spec(axes=["roll", "pitch"], na=range(1, 6), nb=range(1, 6), nk=range(1, 3))
>>> res = qi.batch.run(["logs/"], spec, catalog="fleet.sqlite")     # doctest: +SKIP
>>> cat = qi.batch.open("fleet.sqlite"); table = cat.results()     # doctest: +SKIP
>>> cat.summary()["flagged"]                                        # doctest: +SKIP

Conventions (CONVENTIONS.md, batch):

- A log is identified by its content hash (BLAKE3-256 of the file's bytes), a spec by the
  SHA-256 of its canonical JSON (:meth:`Spec.to_dict`); a result belongs to the pair. With
  ``resume=True`` a log whose (content hash, spec hash) already has an outcome is not
  recomputed, except outcomes of the transient stages ``timeout`` and ``worker``.
- Each log's outcome (its logs row, every axis' results row, or its failure row) is written in
  one SQLite transaction (WAL journal, ``synchronous=NORMAL``): a batch killed at any moment
  keeps every finished log and holds no part of an unfinished one. A log is all or nothing: if
  any stage of any axis fails, the log has one failure row and no results.
- Figures: ``poles`` are the discrete-time poles of A(q); the dominant pole is the one of
  largest modulus, mapped to continuous time by ``s = ln(z) / ts``: ``dominant_hz = |s| / 2 pi``,
  ``dominant_zeta = -Re(s) / |s|``. ``dc_gain = B(1) / A(1)`` (rad/s per unit torque setpoint
  for the rate-loop preset). ``bandwidth_hz``: the first frequency at which the model's gain
  falls 3 dB below its DC gain; ``crossover_hz``: the first frequency at which the gain
  crosses 1 (0 dB); both on 400 logarithmically spaced frequencies from 1e-3 x Nyquist to
  Nyquist, interpolated linearly in log frequency, None when there is no crossing.
  ``fit_percent``: simulation fit on the validation part (:func:`quadid.compare`; the mean
  over the experiments of a log), on the estimation data when ``split`` is None.
- Fleet deviation: a log's figure deviates when its robust z score against the same vehicle's
  earlier undeviating logs (the last ``window`` of them, in flight order) exceeds
  ``threshold``: ``z = (x - median) / max(1.4826 MAD, rel_floor |median|, 1e-12)``, with
  ``rel_floor = 0.05`` so that a few per cent of estimation scatter never flags.

Engines: ``engine="local"`` runs the built-in job on threads (reading and fitting are Rust and
release the GIL; each fit runs on a one-thread Rust pool, so ``workers`` threads use
``workers`` cores) and a Python callable, or any job with ``timeout_per_log``, on worker
processes (which can be killed when a log runs past its timeout or crashes its worker).
``engine="threads"`` / ``"processes"`` choose explicitly. ``engine="dask"`` submits one task
per log to a ``dask.distributed`` client (``client=`` or ``dask=ADDRESS``), with retries on
lost workers, results written to the catalogue as they finish. Results do not depend on the
engine or the worker count: bit for bit.
"""

from __future__ import annotations

import argparse
import builtins
import csv
import glob
import hashlib
import io as _io
import json
import math
import multiprocessing
import os
import sqlite3
import sys
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Any, Callable, Dict, Iterable, Iterator, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from . import _core
from ._arrays import as_float_array, nonneg_int, positive
from .errors import InvalidParameterError, QuadidError, QuadidWarning, ResourceLimitError, ShapeError

__all__ = [
    "Spec",
    "BatchResult",
    "Catalog",
    "run",
    "open",
    "identify_log",
    "fit_records",
    "sweep_records",
    "fleet_summary",
    "STAGES",
    "MAX_SOURCES",
    "MAX_WORKERS",
    "cli_main",
]


def __dir__() -> List[str]:
    return sorted(__all__)


#: Most log files one batch accepts (after expanding directories and globs).
MAX_SOURCES = 10_000_000
#: Most workers of one batch (local threads or processes).
MAX_WORKERS = 1024
#: Most record sets of one in-memory call (:func:`fit_records`, :func:`sweep_records`).
MAX_RECORDS = 10_000_000
#: Stages a failure is recorded under.
STAGES = ("hash", "read", "extract", "fit", "validate", "vibration", "step", "job", "timeout", "worker")
#: Stages whose failures are retried on resume (they say nothing about the log).
TRANSIENT_STAGES = ("timeout", "worker")
#: Figures compared against a vehicle's history by default.
DEVIATION_FIGURES = ("dc_gain", "bandwidth_hz", "dominant_hz", "vib_strength")

_AXES = ("roll", "pitch", "yaw")
_MODELS = ("arx_sweep", "arx", "iv")
_ENGINES = ("local", "threads", "processes", "dask")
_SCHEMA = 1


def _version() -> str:
    from . import __version__

    return str(__version__)


# -- the spec ---------------------------------------------------------------------------------


def _bool(v: Any, name: str) -> bool:
    if not isinstance(v, (bool, np.bool_)):
        raise InvalidParameterError(f"{name} = {v!r}: must be True or False")
    return bool(v)


def _int_list(v: Any, name: str, limit: int = 2000) -> List[int]:
    if isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)):
        v = [v]
    if isinstance(v, (str, bytes, Mapping)) or not isinstance(v, Iterable):
        raise InvalidParameterError(f"{name} = {v!r}: expected an integer or a list/range of integers")
    out: List[int] = []
    for x in v:
        out.append(nonneg_int(x, name))
        if out[-1] > limit:
            raise InvalidParameterError(f"{name}: {out[-1]} exceeds the largest order {limit}")
        if len(out) > 10_000:
            raise ResourceLimitError(f"{name}: more than 10000 values")
    if not out:
        raise InvalidParameterError(f"{name}: expected at least one value")
    return sorted(set(out))


class Spec:
    """What to compute per log, as plain data (JSON-able and hashed, :attr:`hash`).

    ``axes``: rate-loop axes (``"roll"``, ``"pitch"``, ``"yaw"``). ``rate``, ``max_gap``,
    ``min_duration``, ``armed_only``, ``setpoint``: the rate-loop preset
    (:func:`quadid.logs.rate_loop`). ``model``: ``"arx_sweep"`` (default: the grid
    ``na x nb x nk`` scored by ``criterion``, the best refitted with :func:`quadid.arx`),
    ``"arx"`` or ``"iv"`` (then ``na``, ``nb``, ``nk`` are single integers). ``split``: the
    estimation fraction of each experiment (the rest validates; None: no validation part).
    ``detrend``: None, ``"constant"`` or ``"linear"`` applied before the split. ``resid``:
    residual whiteness / independence tests (``max_lag``, ``confidence``). ``vibration``:
    strength, dominant peaks and notch advice from the log's accelerometer. ``step``: the step
    response figures when :func:`quadid.logs.step_response` exists. ``job``: a callable
    ``job(path, spec_dict) -> dict`` that replaces the built-in job (picklable by reference,
    i.e. a module-level function, to leave the process); see :func:`identify_log` for the dict.
    """

    _FIELDS = (
        "axes",
        "rate",
        "max_gap",
        "min_duration",
        "armed_only",
        "setpoint",
        "model",
        "na",
        "nb",
        "nk",
        "criterion",
        "require_stable",
        "split",
        "detrend",
        "resid",
        "max_lag",
        "confidence",
        "vibration",
        "step",
        "job",
    )

    def __init__(
        self,
        axes: Any = ("roll",),
        *,
        rate: Optional[float] = None,
        max_gap: Optional[float] = None,
        min_duration: float = 1.0,
        armed_only: bool = True,
        setpoint: bool = False,
        model: str = "arx_sweep",
        na: Any = range(1, 11),
        nb: Any = range(1, 11),
        nk: Any = range(1, 10),
        criterion: str = "aic",
        require_stable: bool = True,
        split: Optional[float] = 0.7,
        detrend: Optional[str] = None,
        resid: bool = True,
        max_lag: int = 25,
        confidence: float = 0.99,
        vibration: bool = False,
        step: bool = False,
        job: Optional[Callable[[str, Dict[str, Any]], Dict[str, Any]]] = None,
    ) -> None:
        if isinstance(axes, str):
            axes = [axes]
        if not isinstance(axes, (list, tuple)) or not axes or not all(isinstance(a, str) and a in _AXES for a in axes):
            raise InvalidParameterError(f"axes = {axes!r}: expected a non-empty list of {list(_AXES)}")
        if len(set(axes)) != len(axes):
            raise InvalidParameterError(f"axes = {axes!r}: an axis is listed twice")
        self.axes: Tuple[str, ...] = tuple(axes)
        self.rate = None if rate is None else positive(rate, "rate")
        self.max_gap = None if max_gap is None else positive(max_gap, "max_gap")
        self.min_duration = positive(min_duration, "min_duration")
        self.armed_only = _bool(armed_only, "armed_only")
        self.setpoint = _bool(setpoint, "setpoint")
        if not isinstance(model, str) or model not in _MODELS:
            raise InvalidParameterError(f"model = {model!r}: expected one of {list(_MODELS)}")
        self.model = model
        if model == "arx_sweep":
            self.na: Any = _int_list(na, "na")
            self.nb: Any = _int_list(nb, "nb")
            self.nk: Any = _int_list(nk, "nk")
            count = len(self.na) * len(self.nb) * len(self.nk)
            if count > 1_000_000:
                err = ResourceLimitError(f"na x nb x nk = {count} structures: at most 1000000 per sweep")
                err.what, err.requested, err.limit = "structures", count, 1_000_000
                raise err
        else:
            self.na, self.nb, self.nk = (nonneg_int(v, n) for v, n in ((na, "na"), (nb, "nb"), (nk, "nk")))
            for v, n in ((self.na, "na"), (self.nb, "nb"), (self.nk, "nk")):
                if v > 2000:
                    raise InvalidParameterError(f"{n} = {v}: exceeds the largest order 2000")
        if not isinstance(criterion, str) or criterion not in ("aic", "fpe", "val_fit"):
            raise InvalidParameterError(f"criterion = {criterion!r}: must be 'aic', 'fpe' or 'val_fit'")
        self.criterion = criterion
        self.require_stable = _bool(require_stable, "require_stable")
        if split is not None:
            split = positive(split, "split")
            if not split < 1.0:
                raise InvalidParameterError(f"split = {split!r}: the estimation fraction must be in (0, 1)")
        if criterion == "val_fit" and split is None:
            raise InvalidParameterError("criterion 'val_fit' needs a validation part (split=0.7, say)")
        self.split = split
        if detrend is not None and (not isinstance(detrend, str) or detrend not in ("constant", "linear")):
            raise InvalidParameterError(f"detrend = {detrend!r}: expected None, 'constant' or 'linear'")
        self.detrend = detrend
        self.resid = _bool(resid, "resid")
        self.max_lag = nonneg_int(max_lag, "max_lag")
        if not 1 <= self.max_lag <= 10_000:
            raise InvalidParameterError(f"max_lag = {max_lag!r}: expected 1 .. 10000")
        self.confidence = positive(confidence, "confidence")
        if not self.confidence < 1.0:
            raise InvalidParameterError(f"confidence = {confidence!r}: must be in (0, 1)")
        self.vibration = _bool(vibration, "vibration")
        self.step = _bool(step, "step")
        if job is not None and not callable(job):
            raise InvalidParameterError(f"job = {job!r}: expected a callable job(path, spec_dict) -> dict, or None")
        self.job = job

    def to_dict(self) -> Dict[str, Any]:
        """The spec as plain JSON-able data (``job`` as ``"module:qualname"``)."""
        d = {k: getattr(self, k) for k in self._FIELDS if k != "job"}
        d["axes"] = list(self.axes)
        d["job"] = (
            None
            if self.job is None
            else f"{getattr(self.job, '__module__', '?')}:{getattr(self.job, '__qualname__', repr(self.job))}"
        )
        d["schema"] = _SCHEMA
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Spec":
        """A spec from :meth:`to_dict` output; a ``job`` entry is resolved by import."""
        if not isinstance(d, Mapping):
            raise InvalidParameterError(f"d: expected a dict from Spec.to_dict(), got {type(d).__name__}")
        unknown = set(d) - set(cls._FIELDS) - {"schema"}
        if unknown:
            raise InvalidParameterError(f"d: unknown spec field(s) {sorted(unknown)}")
        kw = {k: d[k] for k in cls._FIELDS if k in d}
        job = kw.pop("job", None)
        if isinstance(job, str):
            job = _resolve(job)
        elif job is not None and not callable(job):
            raise InvalidParameterError(f"d['job'] = {job!r}: expected 'module:qualname' or None")
        axes = kw.pop("axes", ("roll",))
        return cls(axes, job=job, **kw)

    @property
    def hash(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`to_dict` (hex)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":")).encode()).hexdigest()

    def __eq__(self, other: Any) -> bool:
        return isinstance(other, Spec) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self.hash)

    def __repr__(self) -> str:
        return f"Spec({self.to_dict()!r})"


def _resolve(ref: str) -> Callable[..., Any]:
    import importlib

    mod, _, qual = ref.partition(":")
    try:
        obj: Any = importlib.import_module(mod)
        for part in qual.split("."):
            obj = getattr(obj, part)
    except Exception:
        raise InvalidParameterError(f"job = {ref!r}: cannot import it (expected 'module:qualname' of a function)") from None
    if not callable(obj):
        raise InvalidParameterError(f"job = {ref!r}: is not callable")
    return obj


def _spec(spec: Any) -> Spec:
    if spec is None:
        return Spec()
    if isinstance(spec, Spec):
        return spec
    if isinstance(spec, Mapping):
        return Spec.from_dict(spec)
    raise InvalidParameterError(f"spec: expected a qi.batch.Spec or its dict, got {type(spec).__name__}")


# -- in-memory batches (quadcore::batch) --------------------------------------------------------


def _workers(workers: Any, name: str = "workers") -> int:
    if workers is None:
        return 0
    w = nonneg_int(workers, name)
    if w > MAX_WORKERS:
        err = ResourceLimitError(f"{name} = {w}: at most {MAX_WORKERS}")
        err.what, err.requested, err.limit = name, w, MAX_WORKERS
        raise err
    return w


def _channel(x: Any, name: str, ndim: Optional[int]) -> np.ndarray:
    """A record's channel as the core reads it: float64, C-contiguous.

    A float64 array is passed as it is when already contiguous (the core only reads it, so the
    caller's data is still never modified): copying and scanning 200 records of 20 000 samples
    in this thread costs as much as fitting them on two. Finiteness and the magnitude limit
    (1e150, ``quadid.ident.MAX_ABS``) are checked by the core inside each set's job, in
    parallel, and a failing set gets its typed error as its entry. Anything else (other
    dtypes, lists) goes through :func:`as_float_array`.
    """
    if isinstance(x, np.ndarray) and x.dtype == np.float64 and (ndim is None or x.ndim == ndim) and x.ndim in (1, 2):
        return np.ascontiguousarray(x)
    return as_float_array(x, name, ndim=ndim, finite=False, max_abs=None)


def _record_sets(records: Any, name: str = "records") -> Tuple[List[List[np.ndarray]], List[List[np.ndarray]], List[Any]]:
    from .data import IdData

    if isinstance(records, (str, bytes, Mapping)) or not isinstance(records, Sequence):
        raise InvalidParameterError(f"{name}: expected a list of IdData or of (y, u) pairs")
    if len(records) > MAX_RECORDS:
        err = ResourceLimitError(f"{name}: {len(records)} record sets, at most {MAX_RECORDS}")
        err.what, err.requested, err.limit = name, len(records), MAX_RECORDS
        raise err
    ys: List[List[np.ndarray]] = []
    us: List[List[np.ndarray]] = []
    datas: List[Any] = []
    nu = None
    for i, r in enumerate(records):
        if isinstance(r, IdData):
            y, u = r._channels()
            datas.append(r)
        elif isinstance(r, (tuple, list)) and len(r) == 2:
            yy = _channel(r[0], f"{name}[{i}] y", 1)
            uu = _channel(r[1], f"{name}[{i}] u", None)
            if uu.ndim == 1:
                uu = uu[None, :]
            elif uu.ndim == 2:
                uu = np.ascontiguousarray(uu.T) if uu.shape[0] == yy.shape[0] and uu.shape[1] != yy.shape[0] else uu
            else:
                raise ShapeError(f"{name}[{i}] u: expected (N,) or (N, nu), got shape {uu.shape}")
            if uu.shape[1] != yy.shape[0]:
                raise ShapeError(f"{name}[{i}]: y has {yy.shape[0]} samples, u {uu.shape[1]}")
            y, u = [yy], [np.ascontiguousarray(uu)]
            datas.append(None)
        else:
            raise InvalidParameterError(f"{name}[{i}]: expected an IdData or a (y, u) pair, got {type(r).__name__}")
        n_in = u[0].shape[0]
        if nu is None:
            nu = n_in
        elif n_in != nu:
            raise ShapeError(f"{name}[{i}]: {n_in} input(s), the first record set has {nu}")
        ys.append(y)
        us.append(u)
    return ys, us, datas


def _raise_or(v: Any) -> Any:
    return v


def fit_records(
    records: Any, na: int, nb: Any, nk: Any, *, workers: Optional[int] = None, check_excitation: bool = True
) -> List[Any]:
    """ARX(na, nb, nk) fitted to every record set of ``records`` in parallel (``quadcore::batch``).

    ``records``: a list of :class:`~quadid.IdData` or of ``(y, u)`` pairs (``u`` (N,) or
    (N, nu)); ``workers``: threads (None or 0: every core). Returns one entry per set, in
    order: a :class:`~quadid.ident.PolyModel` (for a ``(y, u)`` pair: ts = 1 s), or the typed
    exception that set's fit raised (returned, not raised, so one bad set costs only its entry;
    NaN/inf and values beyond 1e150 in magnitude are such errors, ``NonFiniteError`` and
    ``DataError``). Each set is fitted on a one-thread pool: the result does not depend on
    ``workers``. Models are built without the stability and conditioning warnings of
    :func:`quadid.arx`; read ``m.is_stable`` and ``m.cond``.
    """
    from .ident import _arx_model_trusted, _order, _per_input

    w = _workers(workers)
    ys, us, datas = _record_sets(records)
    na = _order(na, "na")
    nu = us[0][0].shape[0] if us else 1
    nbl = _per_input(nb, nu, "nb")
    nkl = _per_input(nk, nu, "nk")
    check_excitation = _bool(check_excitation, "check_excitation")
    fits = _core.batch_arx(ys, us, na, nbl, nkl, check_excitation, False, w)
    out: List[Any] = []
    default_inputs = [f"u{i}" for i in range(nu)]
    for f, d in zip(fits, datas):
        if isinstance(f, BaseException):
            out.append(f)
        elif d is None:
            out.append(_arx_model_trusted(f, 1.0, na, nbl, nkl, default_inputs, "y", 1))
        else:
            out.append(_arx_model_trusted(f, d.ts, na, nbl, nkl, d.input_names, d.output_names[0], d.n_experiments))
    return out


def sweep_records(
    records: Any,
    na: Any = range(1, 11),
    nb: Any = range(1, 11),
    nk: Any = range(1, 10),
    *,
    criterion: str = "aic",
    require_stable: bool = True,
    workers: Optional[int] = None,
) -> List[Any]:
    """The ARX structure sweep of :func:`quadid.arx_sweep` on every record set, in parallel.

    Returns per set ``{"na", "nb", "nk", "aic_sweep", "n_sweep", "params"}`` of the chosen row
    (its parameters on the sweep's common rows), or the typed exception of that set.
    """
    from .ident import _grid

    w = _workers(workers)
    ys, us, _ = _record_sets(records)
    if not isinstance(criterion, str) or criterion not in ("aic", "fpe"):
        raise InvalidParameterError(f"criterion = {criterion!r}: must be 'aic' or 'fpe' (no validation data here)")
    require_stable = _bool(require_stable, "require_stable")
    ga, gb, gk = _grid(na, "na"), _grid(nb, "nb"), _grid(nk, "nk")
    if len(ga) * len(gb) * len(gk) > 1_000_000:
        raise ResourceLimitError(f"na x nb x nk = {len(ga) * len(gb) * len(gk)} structures: at most 1000000 per sweep")
    outs = _core.batch_sweep(ys, us, ga, gb, gk, None, None, criterion, require_stable, w)
    res: List[Any] = []
    for o in outs:
        if isinstance(o, BaseException):
            res.append(o)
            continue
        b = o["best"]
        res.append(
            {
                "na": o["na"][b],
                "nb": o["nb"][b],
                "nk": o["nk"][b],
                "aic_sweep": float(o["aic"][b]),
                "n_sweep": int(o["n_obs"]),
                "params": np.asarray(o["params"][b], dtype=float),
            }
        )
    return res


# -- the per-log job ------------------------------------------------------------------------------


class _StageError(Exception):
    def __init__(self, stage: str, exc: BaseException) -> None:
        super().__init__(stage)
        self.stage = stage
        self.exc = exc


def _stage(stage: str, fn: Callable[..., Any], *a: Any, **k: Any) -> Any:
    try:
        return fn(*a, **k)
    except Exception as exc:  # noqa: BLE001 - every failure of a stage is that log's failure
        raise _StageError(stage, exc) from None


def _finite(x: Any) -> Optional[float]:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _freq_figures(a: np.ndarray, b: np.ndarray, ts: float) -> Tuple[Optional[float], Optional[float]]:
    """(bandwidth_hz, crossover_hz) of B(q)/A(q), see the module conventions."""
    nyq = 0.5 / ts
    f = np.geomspace(1e-3 * nyq, nyq, 400)
    z = np.exp(-1j * 2 * np.pi * f * ts)  # q^-1 on the unit circle
    num = np.polyval(b[::-1], z)
    den = np.polyval(a[::-1], z)
    with np.errstate(all="ignore"):
        g = np.abs(num / den)
        dc = abs(float(np.sum(b)) / float(np.sum(a))) if float(np.sum(a)) != 0.0 else float("inf")
    if not np.all(np.isfinite(g)) or not math.isfinite(dc):
        return None, None

    def crossing(level: float) -> Optional[float]:
        above = g >= level
        if not above[0]:
            return None
        idx = np.flatnonzero(~above)
        if idx.size == 0:
            return None
        i = int(idx[0])
        lf0, lf1 = math.log(f[i - 1]), math.log(f[i])
        g0, g1 = g[i - 1], g[i]
        frac = (g0 - level) / (g0 - g1) if g0 != g1 else 0.0
        return float(math.exp(lf0 + frac * (lf1 - lf0)))

    return crossing(dc / math.sqrt(2.0)), crossing(1.0)


def model_figures(m: Any) -> Dict[str, Any]:
    """Poles, dominant pole, DC gain, bandwidth and crossover of a SISO PolyModel (see the module
    conventions)."""
    from .ident import PolyModel

    if not isinstance(m, PolyModel):
        raise InvalidParameterError(f"m: expected a qi.PolyModel, got {type(m).__name__}")
    poles = np.asarray(m.poles(), dtype=complex)
    dom_r = dom_hz = dom_z = None
    if poles.size:
        zd = poles[int(np.argmax(np.abs(poles)))]
        dom_r = float(abs(zd))
        if dom_r > 0:
            s = np.log(zd) / m.ts
            w = abs(s)
            dom_hz = float(w / (2 * np.pi))
            dom_z = float(-s.real / w) if w > 0 else None
    b = np.asarray(m.b, dtype=float)
    b0 = b[0] if b.ndim == 2 else b
    bw, xo = _freq_figures(np.asarray(m.a, dtype=float), b0, m.ts)
    dc = m.dc_gain
    dc = float(np.ravel(dc)[0]) if np.ndim(dc) else float(dc)
    return {
        "poles": [[float(p.real), float(p.imag)] for p in poles],
        "dominant_radius": dom_r,
        "dominant_hz": _finite(dom_hz),
        "dominant_zeta": _finite(dom_z),
        "dc_gain": _finite(dc),
        "bandwidth_hz": bw,
        "crossover_hz": xo,
    }


def _fit_axis(data: Any, spec: Dict[str, Any]) -> Dict[str, Any]:
    """The model, validation and residual figures of one axis' identification data."""
    from . import ident

    if spec["detrend"]:
        data = _stage("extract", data.detrend, spec["detrend"])
    if spec["split"] is not None:
        est, val = _stage("extract", data.split, spec["split"])
    else:
        est, val = data, None
    _stage("fit", ident._check_magnitude, est, "est")
    ys, us = est._channels()
    nu = est.n_inputs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QuadidWarning)
        if spec["model"] == "arx_sweep":
            vys = vus = None
            if spec["criterion"] == "val_fit" and val is not None:
                vy, vu = val._channels()
                vys, vus = [vy], [vu]
            out = _stage(
                "fit",
                _core.batch_sweep,
                [ys],
                [us],
                spec["na"],
                spec["nb"],
                spec["nk"],
                vys,
                vus,
                spec["criterion"],
                spec["require_stable"],
                1,
            )[0]
            if isinstance(out, BaseException):
                raise _StageError("fit", out)
            bi = out["best"]
            na, nb, nk = int(out["na"][bi]), int(out["nb"][bi]), int(out["nk"][bi])
        else:
            na, nb, nk = spec["na"], spec["nb"], spec["nk"]
        nbl, nkl = [nb] * nu, [nk] * nu
        if spec["model"] == "iv":
            m = _stage("fit", ident.iv, est, na, nbl, nkl)
        else:
            fit = _stage("fit", _core.batch_arx, [ys], [us], na, nbl, nkl, True, False, 1)[0]
            if isinstance(fit, BaseException):
                raise _StageError("fit", fit)
            m = _stage("fit", ident._build_model, fit, est, na, nbl, nkl, "arx")
        vdata = val if val is not None else est
        cmp = _stage("validate", ident.compare, m, vdata)
        fits = cmp if isinstance(cmp, list) else [cmp]
        fit_pct = float(np.mean([float(c) for c in fits]))
        r: Dict[str, Any] = {}
        if spec["resid"]:
            rr = _stage("validate", ident.resid, m, vdata, spec["max_lag"], spec["confidence"])
            r = {
                "white": bool(rr.white),
                "independent": bool(rr.independent),
                "p_white": _finite(rr.p_white),
                "p_indep": _finite(min(rr.p_indep)) if rr.p_indep else None,
            }
    out_d = {
        "model": spec["model"],
        "na": na,
        "nb": nb,
        "nk": nk,
        "n_params": int(len(m.params)),
        "params": [float(v) for v in m.params],
        "cov": [[float(v) for v in row] for row in np.asarray(m.cov)],
        "fit_percent": _finite(fit_pct),
        "aic": _finite(m.aic),
        "n_obs": int(m.n_obs),
        "ts": float(m.ts),
        "white": r.get("white"),
        "independent": r.get("independent"),
        "p_white": r.get("p_white"),
        "p_indep": r.get("p_indep"),
    }
    out_d.update(model_figures(m))
    return out_d


def _vibration(log: Any) -> Optional[Dict[str, Any]]:
    from . import vibration as vib

    if "sensor_combined" not in log:
        return None
    td = log["sensor_combined"]
    keys = [f"accelerometer_m_s2[{i}]" for i in range(3)]
    if not all(k in td for k in keys):
        return None
    acc = np.column_stack([np.asarray(td[k], dtype=float) for k in keys])
    ok = np.all(np.isfinite(acc), axis=1)
    acc = acc[ok]
    fs = float(td.rate)
    if not math.isfinite(fs) or fs <= 0 or acc.shape[0] < 64:
        return None
    window = min(5.0, acc.shape[0] / fs)
    st = vib.strength(acc, fs, window=window)
    mag = np.linalg.norm(acc - acc.mean(axis=0), axis=1)
    f, pxx = vib.welch(mag, fs, nperseg=min(1024, mag.size))
    pk = vib.peaks(f, pxx, n=3)
    adv = vib.filter_advice(f, pxx, fs=fs)
    return {
        "strength": _finite(np.mean(st.mean)),
        "peaks_hz": [_finite(p.get("f")) for p in pk.peaks],
        "lowpass_hz": _finite(adv.lowpass_hz) if adv.lowpass_hz is not None else None,
        "notches_hz": [_finite(n.get("f0", n.get("f"))) for n in adv.notches],
    }


def _log_meta(log: Any) -> Dict[str, Any]:
    info = log.info

    def s(k: str) -> Optional[str]:
        v = info.get(k)
        return None if v is None else str(v)

    vehicle = s("sys_uuid") or s("vehicle_name")
    flight_time = info.get("time_ref_utc")
    return {
        "format": log.format,
        "complete": bool(log.complete),
        "damage": len(log.damage),
        "vehicle": vehicle,
        "firmware": s("ver_sw") or s("firmware"),
        "hardware": s("ver_hw"),
        "duration_s": float(log.duration),
        "flight_time": float(flight_time)
        if isinstance(flight_time, (int, float)) and not isinstance(flight_time, bool)
        else None,
    }


def _csv_data(path: str, spec: Dict[str, Any]) -> Any:
    """A CSV log: a header row with ``y`` and ``u`` columns (or ``y0``/``u0``...) and ``t`` (s)."""
    from .data import IdData
    from .errors import DataError

    with builtins.open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise DataError(f"{path}: empty CSV file")
    head = [h.strip() for h in rows[0]]
    need = ["t", "u", "y"]
    if not all(n in head for n in need):
        raise DataError(f"{path}: a CSV log needs the columns t (s), u and y; the header has {head[:10]}")
    idx = [head.index(n) for n in need]
    try:
        vals = np.array([[float(r[i]) for i in idx] for r in rows[1:] if r], dtype=float)
    except (ValueError, IndexError):
        raise DataError(f"{path}: a row of t, u, y is missing or not numeric") from None
    if vals.shape[0] < 3:
        raise DataError(f"{path}: fewer than 3 samples")
    dt = np.diff(vals[:, 0])
    ts = float(np.median(dt))
    if not (ts > 0) or np.max(np.abs(dt - ts)) > 1e-6 * ts + 1e-9:
        raise DataError(f"{path}: the t column is not equally spaced")
    return IdData(vals[:, 2], vals[:, 1], ts)


def identify_log(path: str, spec: Mapping[str, Any]) -> Dict[str, Any]:
    """The built-in job: one log file through ``spec`` (a :meth:`Spec.to_dict`).

    Returns plain data: ``{"ok": bool, "meta": {format, complete, vehicle, firmware, ...},
    "results": [one dict per axis: axis, model, na, nb, nk, params, cov, fit_percent, aic,
    white, independent, poles, dominant_*, dc_gain, bandwidth_hz, crossover_hz, vibration,
    step], "failure": None or {stage, error_type, message}}``. A job given as ``Spec(job=...)``
    returns the same shape (``meta`` and per-result figures it does not know may be absent).
    It never raises for a bad log: the failure is returned with its stage.
    """
    from . import logs as qlogs

    if not isinstance(path, (str, os.PathLike)) or not str(path):
        raise InvalidParameterError(f"path = {path!r}: expected the path of a log file")
    path = os.fspath(path)
    if not isinstance(spec, Mapping):
        raise InvalidParameterError(f"spec: expected a dict from Spec.to_dict(), got {type(spec).__name__}")
    # Checked and normalised as a Spec would be (a bad field is the caller's error, not the log's).
    spec = Spec.from_dict({k: v for k, v in spec.items() if k != "job"}).to_dict()
    meta: Dict[str, Any] = {}
    try:
        if str(path).lower().endswith(".csv"):
            data = _stage("read", _csv_data, path, spec)
            meta = {
                "format": "csv",
                "complete": True,
                "damage": 0,
                "vehicle": None,
                "firmware": None,
                "hardware": None,
                "duration_s": float(data.n_samples * data.ts),
                "flight_time": None,
            }
            per_axis = [("csv", data)]
            log = None
        else:
            log = _stage("read", qlogs.open, path)
            meta = _log_meta(log)
            per_axis = []
            for ax in spec["axes"]:
                d = _stage(
                    "extract",
                    qlogs.rate_loop,
                    log,
                    axis=ax,
                    rate=spec["rate"],
                    max_gap=spec["max_gap"],
                    min_duration=spec["min_duration"],
                    armed_only=spec["armed_only"],
                    setpoint=spec["setpoint"],
                )
                per_axis.append((ax, d))
        vib = None
        if spec.get("vibration") and log is not None:
            vib = _stage("vibration", _vibration, log)
        results = []
        for ax, d in per_axis:
            r = _fit_axis(d, spec)
            r["axis"] = ax
            r["vibration"] = vib
            r["vib_strength"] = vib["strength"] if vib else None
            r["step"] = None
            if spec.get("step") and log is not None and hasattr(qlogs, "step_response"):
                sr = _stage("step", qlogs.step_response, log, ax)
                r["step"] = _jsonable(sr.to_dict() if hasattr(sr, "to_dict") else sr)
            results.append(r)
        return {"ok": True, "meta": meta, "results": results, "failure": None}
    except _StageError as e:
        return {"ok": False, "meta": meta, "results": [], "failure": _failure(e.stage, e.exc)}


def _failure(stage: str, exc: BaseException) -> Dict[str, Any]:
    msg = str(exc) or repr(exc)
    return {"stage": stage, "error_type": type(exc).__name__, "message": msg[:2000]}


def _jsonable(x: Any) -> Any:
    """``x`` as JSON-ready Python (non-finite floats to None, arrays to lists, other objects to
    their repr). Exact-type tests first: a log's outcome holds thousands of floats, and the
    abstract-class ``isinstance`` checks cost more than the JSON encoding itself."""
    t = type(x)
    if t is float:
        return x if math.isfinite(x) else None
    if t is str or t is int or t is bool or x is None:
        return x
    if t is list or t is tuple:
        return [_jsonable(v) for v in x]
    if t is dict:
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "iu" or (x.dtype.kind == "f" and bool(np.isfinite(x).all())):
            return x.tolist()  # nested lists of int / finite float: already JSON-ready
        return _jsonable(x.tolist())
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return _finite(x)
    if isinstance(x, (bool, int, str)):
        return x
    return repr(x)


def _json_text(v: Any) -> Optional[str]:
    """A result field's JSON text (None stays SQL NULL). Float arrays and lists of floats
    (parameters, covariance, poles) are written by the core (``quadcore::batch::json_array``),
    the same floats as ``json.dumps`` would write at a tenth of the cost; anything else goes
    through :func:`_jsonable` and ``json.dumps``."""
    if v is None:
        return None
    if type(v) is list or isinstance(v, np.ndarray):
        try:
            a = np.asarray(v)
        except (ValueError, TypeError):  # ragged
            a = None
        if a is not None and a.dtype == np.float64 and a.ndim <= 3:
            return str(_core.batch_json_array(np.ascontiguousarray(a)))
    return json.dumps(_jsonable(v))


def _run_job(job: Optional[Callable[..., Any]], path: str, spec_d: Dict[str, Any]) -> Dict[str, Any]:
    """Runs a job and normalises what it returns (a callable's exception or odd return value
    becomes a ``job`` failure)."""
    if job is None:
        return identify_log(path, spec_d)
    try:
        out = job(path, spec_d)
    except Exception as exc:  # noqa: BLE001 - a user job's failure is that log's failure
        return {"ok": False, "meta": {}, "results": [], "failure": _failure("job", exc)}
    if not isinstance(out, Mapping) or "ok" not in out:
        return {
            "ok": False,
            "meta": {},
            "results": [],
            "failure": {
                "stage": "job",
                "error_type": "InvalidParameterError",
                "message": f"job returned {type(out).__name__}, expected a dict with 'ok'",
            },
        }
    return _jsonable(out)


# -- the catalogue --------------------------------------------------------------------------------

_SCHEMA_SQL = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS logs (
    path TEXT PRIMARY KEY, size INTEGER, mtime_ns INTEGER, content_hash TEXT, format TEXT,
    complete INTEGER, damage INTEGER, vehicle TEXT, firmware TEXT, hardware TEXT, duration_s REAL,
    flight_time REAL, seen TEXT);
CREATE INDEX IF NOT EXISTS logs_hash ON logs(content_hash);
CREATE TABLE IF NOT EXISTS runs (
    run_id INTEGER PRIMARY KEY AUTOINCREMENT, spec TEXT, spec_hash TEXT, quadid_version TEXT,
    engine TEXT, workers INTEGER, started REAL, ended REAL, status TEXT, n_logs INTEGER,
    n_done INTEGER, n_failed INTEGER, n_skipped INTEGER);
CREATE TABLE IF NOT EXISTS outcomes (
    content_hash TEXT, spec_hash TEXT, path TEXT, status TEXT, stage TEXT, run_id INTEGER,
    finished REAL, PRIMARY KEY (content_hash, spec_hash));
CREATE TABLE IF NOT EXISTS results (
    content_hash TEXT, spec_hash TEXT, axis TEXT, run_id INTEGER, path TEXT, model TEXT,
    na INTEGER, nb INTEGER, nk INTEGER, n_params INTEGER, params TEXT, cov TEXT,
    fit_percent REAL, aic REAL, n_obs INTEGER, ts REAL, white INTEGER, independent INTEGER,
    p_white REAL, p_indep REAL, poles TEXT, dominant_radius REAL, dominant_hz REAL,
    dominant_zeta REAL, dc_gain REAL, bandwidth_hz REAL, crossover_hz REAL, vib_strength REAL,
    vibration TEXT, step TEXT, PRIMARY KEY (content_hash, spec_hash, axis));
CREATE TABLE IF NOT EXISTS failures (
    content_hash TEXT, spec_hash TEXT, path TEXT, run_id INTEGER, stage TEXT, error_type TEXT,
    message TEXT, PRIMARY KEY (content_hash, spec_hash));
"""

#: Columns of :meth:`Catalog.results` (with the log's path, vehicle and flight time).
RESULT_COLUMNS = (
    "path", "vehicle", "flight_time", "axis", "model", "na", "nb", "nk", "n_params", "fit_percent", "aic", "n_obs",
    "ts", "white", "independent", "p_white", "p_indep", "dominant_radius", "dominant_hz", "dominant_zeta", "dc_gain",
    "bandwidth_hz", "crossover_hz", "vib_strength", "params", "cov", "poles", "vibration", "step",
    "content_hash", "spec_hash",
)  # fmt: skip
_NUMERIC = {
    "flight_time", "na", "nb", "nk", "n_params", "fit_percent", "aic", "n_obs", "ts", "p_white", "p_indep",
    "dominant_radius", "dominant_hz", "dominant_zeta", "dc_gain", "bandwidth_hz", "crossover_hz", "vib_strength",
}  # fmt: skip
_RESULT_FIELDS = (
    "model", "na", "nb", "nk", "n_params", "params", "cov", "fit_percent", "aic", "n_obs", "ts", "white",
    "independent", "p_white", "p_indep", "poles", "dominant_radius", "dominant_hz", "dominant_zeta", "dc_gain",
    "bandwidth_hz", "crossover_hz", "vib_strength", "vibration", "step",
)  # fmt: skip
_JSON_FIELDS = ("params", "cov", "poles", "vibration", "step")
_INSERT_RESULT = (
    f"INSERT INTO results (content_hash, spec_hash, axis, run_id, path, {', '.join(_RESULT_FIELDS)}) "
    f"VALUES ({', '.join('?' * (5 + len(_RESULT_FIELDS)))})"
)


def _catalog_path(catalog: Any, must_exist: bool) -> str:
    from .io import _as_path

    p = str(_as_path(catalog, "catalog"))
    if os.path.isdir(p):
        raise InvalidParameterError(f"catalog: {p!r} is a directory, expected an SQLite file")
    if os.path.exists(p) and not os.path.isfile(p):
        raise InvalidParameterError(f"catalog: {p!r} exists and is not a regular file")
    if must_exist and not os.path.isfile(p):
        raise InvalidParameterError(f"catalog: {p!r} does not exist")
    parent = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(parent):
        raise InvalidParameterError(f"catalog: the folder {parent!r} does not exist")
    if os.path.isfile(p):
        with builtins.open(p, "rb") as f:
            head = f.read(16)
        if head and head != b"SQLite format 3\x00":
            raise InvalidParameterError(f"catalog: {p!r} is not an SQLite database (first bytes {head[:8]!r})")
    return p


class Catalog:
    """The SQLite catalogue of a batch (tables ``logs``, ``runs``, ``outcomes``, ``results``,
    ``failures``; see the module conventions). Open one with :func:`open`."""

    def __init__(self, path: Any, create: bool = True) -> None:
        self.path = _catalog_path(path, must_exist=not create)
        try:
            self._db = sqlite3.connect(self.path, timeout=120.0, isolation_level=None, check_same_thread=False)
            self._db.execute("PRAGMA busy_timeout = 120000")
            self._db.execute("PRAGMA journal_mode = WAL")
            self._db.execute("PRAGMA synchronous = NORMAL")
            if create:
                self._db.execute("BEGIN IMMEDIATE")
                self._db.executescript(_SCHEMA_SQL.replace("BEGIN", ""))
                self._db.execute("INSERT OR IGNORE INTO meta VALUES ('schema', ?)", (str(_SCHEMA),))
                self._db.execute("COMMIT") if self._db.in_transaction else None
            else:
                self._db.execute("SELECT count(*) FROM results").fetchone()
        except sqlite3.DatabaseError as exc:
            raise InvalidParameterError(f"catalog: {self.path!r} cannot be used as a quadid catalogue ({exc})") from None

    def close(self) -> None:
        """Closes the connection."""
        self._db.close()

    def __enter__(self) -> "Catalog":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def plot(self, ax: Any = None) -> Any:
        """Fleet distributions of the identified figures per vehicle, flagged logs marked (see :func:`quadid.plot.fleet`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def __repr__(self) -> str:
        n = self._db.execute("SELECT count(*) FROM results").fetchone()[0]
        f = self._db.execute("SELECT count(*) FROM failures").fetchone()[0]
        return f"Catalog({self.path!r}: {n} results, {f} failures)"

    # writing (used by run) ------------------------------------------------------------------
    def _begin_run(self, spec: Spec, engine: str, workers: int, n_logs: int) -> int:
        cur = self._db.execute(
            "INSERT INTO runs (spec, spec_hash, quadid_version, engine, workers, started, status, n_logs) VALUES (?,?,?,?,?,?,?,?)",
            (json.dumps(spec.to_dict(), sort_keys=True), spec.hash, _version(), engine, workers, time.time(), "running", n_logs),
        )
        return int(cur.lastrowid or 0)

    def _end_run(self, run_id: int, status: str, done: int, failed: int, skipped: int) -> None:
        self._db.execute(
            "UPDATE runs SET ended=?, status=?, n_done=?, n_failed=?, n_skipped=? WHERE run_id=?",
            (time.time(), status, done, failed, skipped, run_id),
        )

    def _known_hash(self, path: str, size: int, mtime_ns: int) -> Optional[str]:
        row = self._db.execute(
            "SELECT content_hash FROM logs WHERE path=? AND size=? AND mtime_ns=?", (path, size, mtime_ns)
        ).fetchone()
        return None if row is None else str(row[0])

    def _done(self, spec_hash: str) -> set:
        rows = self._db.execute(
            "SELECT content_hash FROM outcomes WHERE spec_hash=? AND NOT (status='failed' AND stage IN (?, ?))",
            (spec_hash, *TRANSIENT_STAGES),
        )
        return {r[0] for r in rows}

    def _record(
        self, run_id: int, spec_hash: str, path: str, st: Tuple[int, int], content_hash: str, out: Mapping[str, Any]
    ) -> None:
        """One log's outcome in one transaction."""
        meta = out.get("meta") or {}
        db = self._db
        # The rows are formed before the transaction opens: the write lock is held only for
        # the statements themselves.
        rows = []
        if out.get("ok"):
            for r in out.get("results") or []:
                vals = []
                for k in _RESULT_FIELDS:
                    v = r.get(k)
                    if k in _JSON_FIELDS:
                        v = _json_text(v)
                    elif isinstance(v, bool):
                        v = int(v)
                    vals.append(v)
                rows.append((content_hash, spec_hash, str(r.get("axis")), run_id, path, *vals))
        db.execute("BEGIN IMMEDIATE")
        try:
            db.execute(
                "INSERT OR REPLACE INTO logs VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    path, st[0], st[1], content_hash, meta.get("format"),
                    None if meta.get("complete") is None else int(bool(meta.get("complete"))),
                    meta.get("damage"), meta.get("vehicle"), meta.get("firmware"), meta.get("hardware"),
                    meta.get("duration_s"), meta.get("flight_time"), time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                ),
            )  # fmt: skip
            db.execute("DELETE FROM results WHERE content_hash=? AND spec_hash=?", (content_hash, spec_hash))
            db.execute("DELETE FROM failures WHERE content_hash=? AND spec_hash=?", (content_hash, spec_hash))
            if out.get("ok"):
                db.executemany(_INSERT_RESULT, rows)
                stage = None
            else:
                fl = out.get("failure") or {}
                stage = str(fl.get("stage", "job"))
                db.execute(
                    "INSERT INTO failures VALUES (?,?,?,?,?,?,?)",
                    (content_hash, spec_hash, path, run_id, stage, str(fl.get("error_type", "")), str(fl.get("message", ""))),
                )
            db.execute(
                "INSERT OR REPLACE INTO outcomes VALUES (?,?,?,?,?,?,?)",
                (content_hash, spec_hash, path, "ok" if out.get("ok") else "failed", stage, run_id, time.time()),
            )
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise

    # queries --------------------------------------------------------------------------------
    def _spec_filter(self, spec: Any) -> Tuple[str, Tuple[Any, ...]]:
        if spec is None:
            return "", ()
        h = spec if isinstance(spec, str) else _spec(spec).hash
        return " WHERE r.spec_hash = ?", (h,)

    def rows(self, spec: Any = None) -> List[Dict[str, Any]]:
        """The results as a list of dicts (JSON columns decoded), ordered by path and axis."""
        where, args = self._spec_filter(spec)
        cols = ", ".join(("r." + c if c not in ("vehicle", "flight_time") else "l." + c) for c in RESULT_COLUMNS)
        q = f"SELECT {cols} FROM results r LEFT JOIN logs l ON l.path = r.path{where} ORDER BY r.path, r.axis, r.spec_hash"
        out = []
        for row in self._db.execute(q, args):
            d = dict(zip(RESULT_COLUMNS, row))
            for k in _JSON_FIELDS:
                if d[k] is not None:
                    d[k] = json.loads(d[k])
            for k in ("white", "independent"):
                if d[k] is not None:
                    d[k] = bool(d[k])
            out.append(d)
        return out

    def results(self, spec: Any = None, kind: str = "numpy") -> Any:
        """The results table: ``kind="numpy"`` a record array (JSON columns as objects),
        ``"pandas"`` / ``"polars"`` a data frame (when installed), ``"dicts"`` a list of dicts.
        ``spec``: a Spec, its dict or its hash to select one spec's results (default all)."""
        if not isinstance(kind, str) or kind not in ("numpy", "pandas", "polars", "dicts"):
            raise InvalidParameterError(f"kind = {kind!r}: expected 'numpy', 'pandas', 'polars' or 'dicts'")
        rows = self.rows(spec)
        if kind == "dicts":
            return rows
        if kind == "pandas":
            try:
                import pandas as pd
            except ImportError:
                raise InvalidParameterError("kind='pandas' needs pandas (pip install pandas)") from None
            return pd.DataFrame(rows, columns=list(RESULT_COLUMNS))
        if kind == "polars":
            try:
                import polars as pl
            except ImportError:
                raise InvalidParameterError("kind='polars' needs polars (pip install polars)") from None
            return pl.DataFrame([{k: (json.dumps(v) if k in _JSON_FIELDS else v) for k, v in r.items()} for r in rows])
        dtype = [(c, "f8") if c in _NUMERIC else (c, "O") for c in RESULT_COLUMNS]
        arr = np.empty(len(rows), dtype=dtype)
        for i, r in enumerate(rows):
            arr[i] = tuple((np.nan if r[c] is None else r[c]) if c in _NUMERIC else r[c] for c in RESULT_COLUMNS)
        return arr.view(np.recarray)

    def failures(self) -> List[Dict[str, Any]]:
        """Failures: path, stage, error_type, message, content_hash, spec_hash, run_id."""
        cols = ("path", "stage", "error_type", "message", "content_hash", "spec_hash", "run_id")
        return [dict(zip(cols, r)) for r in self._db.execute(f"SELECT {', '.join(cols)} FROM failures ORDER BY path, spec_hash")]

    def runs(self) -> List[Dict[str, Any]]:
        """Runs with their spec, engine, times and counts."""
        cur = self._db.execute("SELECT * FROM runs ORDER BY run_id")
        names = [c[0] for c in cur.description]
        return [dict(zip(names, r)) for r in cur]

    def logs(self) -> List[Dict[str, Any]]:
        """Logs seen: path, size, mtime, content hash, format, completeness, vehicle, firmware."""
        cur = self._db.execute("SELECT * FROM logs ORDER BY path")
        names = [c[0] for c in cur.description]
        return [dict(zip(names, r)) for r in cur]

    def to_csv(self, path: Any, spec: Any = None) -> str:
        """Writes the results table as CSV (atomically; JSON columns as JSON text)."""
        from .io import check_target, write_text_atomic

        p = check_target(path, "path")
        buf = _io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(RESULT_COLUMNS)
        for r in self.rows(spec):
            w.writerow([json.dumps(r[c]) if c in _JSON_FIELDS else ("" if r[c] is None else r[c]) for c in RESULT_COLUMNS])
        write_text_atomic(p, buf.getvalue())
        return str(p)

    def to_parquet(self, path: Any, spec: Any = None) -> str:
        """Writes the results table as Parquet (needs pyarrow: ``pip install quadid[arrow]``)."""
        from .io import check_target

        p = check_target(path, "path")
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise InvalidParameterError("to_parquet needs pyarrow, which is not installed (pip install quadid[arrow])") from None
        rows = self.rows(spec)
        table = pa.table({c: [json.dumps(r[c]) if c in _JSON_FIELDS else r[c] for r in rows] for c in RESULT_COLUMNS})
        tmp = f"{p}.tmp{os.getpid()}"
        pq.write_table(table, tmp)
        os.replace(tmp, p)
        return str(p)

    def summary(self, spec: Any = None, **kw: Any) -> Dict[str, Any]:
        """:func:`fleet_summary` of this catalogue's results."""
        return fleet_summary(self.rows(spec), **kw)


def open(catalog: Any) -> Catalog:
    """Opens an existing batch catalogue for queries."""
    return Catalog(catalog, create=False)


# -- fleet summaries --------------------------------------------------------------------------


def fleet_summary(
    rows: Any,
    figures: Sequence[str] = DEVIATION_FIGURES,
    threshold: float = 6.0,
    window: int = 20,
    min_history: int = 5,
    rel_floor: float = 0.05,
) -> Dict[str, Any]:
    """Distributions of the identified figures per vehicle and axis, and the logs that deviate
    from their vehicle's own history (see the module conventions).

    ``rows``: :meth:`Catalog.rows` / :meth:`BatchResult.rows` or a :class:`Catalog`. Returns
    ``{"vehicles": {vehicle: {axis: {figure: {"n", "median", "mad", "q25", "q75"}}}},
    "flagged": [{"path", "vehicle", "axis", "figure", "value", "median", "z"}]}``; logs without
    a vehicle name are grouped under ``"(unknown)"``, in order of flight time (the log's UTC
    reference, else its path).
    """
    if isinstance(rows, Catalog):
        rows = rows.rows()
    if isinstance(rows, (str, bytes, Mapping)) or not isinstance(rows, Sequence) or not all(isinstance(r, Mapping) for r in rows):
        raise InvalidParameterError("rows: expected a list of result dicts (Catalog.rows())")
    if isinstance(figures, str) or not isinstance(figures, (list, tuple)) or not all(isinstance(f, str) for f in figures):
        raise InvalidParameterError(f"figures = {figures!r}: expected a list of figure names")
    bad = [f for f in figures if f not in _NUMERIC]
    if bad:
        raise InvalidParameterError(f"figures: unknown figure(s) {bad}; choose from {sorted(_NUMERIC)}")
    threshold = positive(threshold, "threshold")
    rel_floor = positive(rel_floor, "rel_floor")
    window = nonneg_int(window, "window")
    min_history = nonneg_int(min_history, "min_history")
    if window < 1 or min_history < 1 or min_history > window:
        raise InvalidParameterError(f"window = {window}, min_history = {min_history}: need 1 <= min_history <= window")
    groups: Dict[Tuple[str, str], List[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r.get("vehicle") or "(unknown)"), str(r.get("axis"))), []).append(r)
    vehicles: Dict[str, Dict[str, Any]] = {}
    flagged: List[Dict[str, Any]] = []
    for (veh, ax), rs in sorted(groups.items()):
        rs = sorted(
            rs, key=lambda r: (r.get("flight_time") if r.get("flight_time") is not None else math.inf, str(r.get("path")))
        )
        stats: Dict[str, Any] = {}
        for fig in sorted(
            set(figures)
            | {
                "dc_gain",
                "bandwidth_hz",
                "dominant_hz",
                "dominant_zeta",
                "dominant_radius",
                "crossover_hz",
                "vib_strength",
                "fit_percent",
            }
        ):
            v = np.array([float(r[fig]) for r in rs if r.get(fig) is not None and math.isfinite(float(r[fig]))])
            if v.size:
                med = float(np.median(v))
                stats[fig] = {
                    "n": int(v.size),
                    "median": med,
                    "mad": float(np.median(np.abs(v - med))),
                    "q25": float(np.quantile(v, 0.25)),
                    "q75": float(np.quantile(v, 0.75)),
                }
        vehicles.setdefault(veh, {})[ax] = stats
        history: Dict[str, List[float]] = {f: [] for f in figures}
        for r in rs:
            devs = []
            for fig in figures:
                x = r.get(fig)
                if x is None or not math.isfinite(float(x)):
                    continue
                h = history[fig][-window:]
                if len(h) >= min_history:
                    med = float(np.median(h))
                    mad = float(np.median(np.abs(np.array(h) - med)))
                    scale = max(1.4826 * mad, rel_floor * abs(med), 1e-12)
                    z = (float(x) - med) / scale
                    if abs(z) > threshold:
                        devs.append({"figure": fig, "value": float(x), "median": med, "z": float(z)})
            for d in devs:
                flagged.append({"path": r.get("path"), "vehicle": veh, "axis": ax, **d})
            if not devs:
                for fig in figures:
                    x = r.get(fig)
                    if x is not None and math.isfinite(float(x)):
                        history[fig].append(float(x))
    return {"vehicles": vehicles, "flagged": flagged}


# -- sources ------------------------------------------------------------------------------------


def _expand(sources: Any, skip: Sequence[str]) -> List[str]:
    if isinstance(sources, (str, os.PathLike)):
        sources = [sources]
    if isinstance(sources, (bytes, Mapping)) or not isinstance(sources, Iterable):
        raise InvalidParameterError("sources: expected a path, a directory, a glob, or a list of them")
    skipset = {os.path.abspath(s) for s in skip}
    out: List[str] = []
    seen = set()

    def add(p: str) -> None:
        a = os.path.abspath(p)
        if a in seen or a in skipset or not os.path.isfile(a):
            return
        seen.add(a)
        out.append(a)
        if len(out) > MAX_SOURCES:
            err = ResourceLimitError(f"sources: more than {MAX_SOURCES} files")
            err.what, err.requested, err.limit = "sources", len(out), MAX_SOURCES
            raise err

    srcs = list(sources)
    if not srcs:
        raise InvalidParameterError("sources: empty list")
    for i, s in enumerate(srcs):
        if not isinstance(s, (str, os.PathLike)) or not str(s) or "\x00" in str(s):
            raise InvalidParameterError(f"sources[{i}] = {s!r}: expected a path, a directory or a glob")
        s = os.fspath(s)
        if os.path.isdir(s):
            for root, dirs, files in os.walk(s):
                dirs.sort()
                for f in sorted(files):
                    add(os.path.join(root, f))
        elif os.path.isfile(s):
            add(s)
        elif any(c in s for c in "*?["):
            for p in sorted(glob.glob(s, recursive=True)):
                if os.path.isdir(p):
                    for root, dirs, files in os.walk(p):
                        dirs.sort()
                        for f in sorted(files):
                            add(os.path.join(root, f))
                else:
                    add(p)
        elif os.path.exists(s):
            raise InvalidParameterError(f"sources[{i}] = {s!r}: not a regular file or a directory")
        else:
            raise InvalidParameterError(f"sources[{i}] = {s!r}: does not exist (and matches no file as a glob)")
    return out


def _hash_file(path: str) -> str:
    """Hex BLAKE3-256 of the file's bytes, hashed in the core with the GIL released."""
    return _core.batch_hash_file(os.fspath(path))


# -- results ----------------------------------------------------------------------------------------


class BatchResult:
    """What :func:`run` did: counts, failures with their reasons, wall time, logs/s, and the
    table of this spec's results (:meth:`results`)."""

    def __init__(
        self,
        catalog: str,
        spec: Spec,
        run_id: int,
        n_logs: int,
        done: int,
        failed: int,
        skipped: int,
        wall_s: float,
        status: str,
        failures: List[Dict[str, Any]],
        engine: str,
        workers: int,
    ) -> None:
        self.catalog = catalog
        self.spec = spec
        self.run_id = run_id
        self.n_logs = n_logs
        self.n_done = done
        self.n_failed = failed
        self.n_skipped = skipped
        self.wall_s = wall_s
        self.status = status
        self.failures = failures
        self.engine = engine
        self.workers = workers

    @property
    def logs_per_s(self) -> float:
        """Logs processed (done + failed) per second of wall time."""
        n = self.n_done + self.n_failed
        return n / self.wall_s if self.wall_s > 0 else 0.0

    def rows(self) -> List[Dict[str, Any]]:
        """This spec's results from the catalogue as dicts."""
        with Catalog(self.catalog, create=False) as c:
            return c.rows(self.spec.hash)

    def results(self, kind: str = "numpy") -> Any:
        """This spec's results table (see :meth:`Catalog.results`)."""
        with Catalog(self.catalog, create=False) as c:
            return c.results(self.spec.hash, kind=kind)

    def summary(self, **kw: Any) -> Dict[str, Any]:
        """:func:`fleet_summary` of this spec's results."""
        return fleet_summary(self.rows(), **kw)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "catalog": self.catalog,
            "spec_hash": self.spec.hash,
            "run_id": self.run_id,
            "status": self.status,
            "engine": self.engine,
            "workers": self.workers,
            "logs": self.n_logs,
            "done": self.n_done,
            "failed": self.n_failed,
            "skipped": self.n_skipped,
            "wall_s": self.wall_s,
            "logs_per_s": self.logs_per_s,
            "failures": self.failures,
        }

    def plot(self, ax: Any = None) -> Any:
        """Fleet distributions of the identified figures per vehicle, flagged logs marked (see :func:`quadid.plot.fleet`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        return (
            f"BatchResult({self.status}: {self.n_logs} logs, {self.n_done} done, {self.n_failed} failed, "
            f"{self.n_skipped} skipped, {self.wall_s:.2f} s, {self.logs_per_s:.1f} logs/s)"
        )


class _Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.done, self.failed = total, enabled, 0, 0
        self.t0 = time.perf_counter()
        self.bar: Any = None
        self._last = 0.0
        if enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, unit="log", file=sys.stderr)
            except ImportError:
                self.bar = None

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 else 0.0
        if self.bar is not None:
            self.bar.set_postfix(failures=self.failed)
            self.bar.update(1)
            return
        now = time.perf_counter()
        if now - self._last > 0.5 or self.done == self.total:
            self._last = now
            eta = (self.total - self.done) / rate if rate > 0 else float("inf")
            sys.stderr.write(f"\r{self.done}/{self.total} logs, {self.failed} failures, {rate:.1f} logs/s, ETA {eta:.0f} s ")
            sys.stderr.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.enabled:
            sys.stderr.write("\n")


# -- engines --------------------------------------------------------------------------------------

_BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS")


def _proc_worker(conn: Any) -> None:  # pragma: no cover - runs in the child process
    warnings.simplefilter("ignore", QuadidWarning)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        idx, job, path, spec_d = msg
        # The parent's clock for timeout_per_log starts here, not at the send: a worker that
        # is still importing does not eat into the log's time.
        conn.send((idx, None))
        try:
            out = _run_job(job, path, spec_d)
        except BaseException as exc:  # noqa: BLE001 - reported as this log's failure
            out = {"ok": False, "meta": {}, "results": [], "failure": _failure("job", exc)}
        try:
            conn.send((idx, out))
        except Exception as exc:  # noqa: BLE001 - an unpicklable result
            conn.send((idx, {"ok": False, "meta": {}, "results": [], "failure": _failure("job", exc)}))


class _ProcessPool:
    """Worker processes that can be killed one at a time (a log past its timeout, a crashed
    worker); each runs one log at a time with its numeric libraries on one thread."""

    def __init__(self, n: int) -> None:
        # forkserver: workers fork from a clean server process that has imported quadid once,
        # so a replaced worker starts in milliseconds and no parent thread is forked.
        self.ctx: Any
        if "forkserver" in multiprocessing.get_all_start_methods():
            self.ctx = multiprocessing.get_context("forkserver")
            self.ctx.set_forkserver_preload(["quadid.batch"])
        else:
            self.ctx = multiprocessing.get_context("spawn")
        self.n = n
        self.procs: List[Any] = []
        for _ in range(n):
            self.procs.append(self._start())

    def _start(self) -> List[Any]:
        parent, child = self.ctx.Pipe()
        saved = {k: os.environ.get(k) for k in _BLAS_ENV}
        try:
            for k in _BLAS_ENV:
                os.environ[k] = "1"
            p = self.ctx.Process(target=_proc_worker, args=(child,), daemon=True)
            p.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        child.close()
        return [p, parent, None, 0.0]  # process, connection, task, start time

    def replace(self, slot: List[Any]) -> None:
        p = slot[0]
        if p.is_alive():
            p.kill()
        p.join(5)
        try:
            slot[1].close()
        except OSError:
            pass
        slot[:] = self._start()

    def close(self) -> None:
        for slot in self.procs:
            try:
                slot[1].send(None)
            except (OSError, BrokenPipeError):
                pass
        for slot in self.procs:
            slot[0].join(2)
            if slot[0].is_alive():
                slot[0].kill()
                slot[0].join(2)
            try:
                slot[1].close()
            except OSError:
                pass


def _iter_processes(
    tasks: List[Tuple[int, str]], job: Any, spec_d: Dict[str, Any], workers: int, timeout: Optional[float]
) -> Iterator[Tuple[int, Dict[str, Any]]]:
    from multiprocessing.connection import wait as mp_wait

    pool = _ProcessPool(workers)
    pending = list(reversed(tasks))
    try:
        while pending or any(s[2] is not None for s in pool.procs):
            for slot in pool.procs:
                if slot[2] is None and pending:
                    idx, path = pending.pop()
                    try:
                        slot[1].send((idx, job, path, spec_d))
                    except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable job
                        yield idx, {"ok": False, "meta": {}, "results": [], "failure": _failure("job", exc)}
                        continue
                    slot[2], slot[3] = idx, math.inf
            busy = [s for s in pool.procs if s[2] is not None]
            if not busy:
                continue
            wait_s = 0.5
            if timeout is not None:
                started = [s[3] for s in busy if s[3] != math.inf]
                if started:
                    wait_s = max(0.01, min(wait_s, min(t + timeout - time.monotonic() for t in started)))
            ready = mp_wait([s[1] for s in busy] + [s[0].sentinel for s in busy], timeout=wait_s)
            now = time.monotonic()
            for slot in busy:
                conn, proc = slot[1], slot[0]
                if conn in ready:
                    try:
                        idx, out = conn.recv()
                        if out is None:  # the worker took the log: its clock starts now
                            slot[3] = time.monotonic()
                            continue
                    except (EOFError, OSError):
                        code = proc.exitcode if proc.exitcode is not None else proc.join(1) or proc.exitcode
                        idx = slot[2]
                        out = {
                            "ok": False,
                            "meta": {},
                            "results": [],
                            "failure": {
                                "stage": "worker",
                                "error_type": "WorkerCrash",
                                "message": f"the worker process died while on this log (exit code {code})",
                            },
                        }
                        pool.replace(slot)
                    slot[2] = None
                    yield idx, out
                elif proc.sentinel in ready and not proc.is_alive():
                    idx = slot[2]
                    code = proc.exitcode
                    pool.replace(slot)
                    yield (
                        idx,
                        {
                            "ok": False,
                            "meta": {},
                            "results": [],
                            "failure": {
                                "stage": "worker",
                                "error_type": "WorkerCrash",
                                "message": f"the worker process died while on this log (exit code {code})",
                            },
                        },
                    )
                elif timeout is not None and now - slot[3] > timeout:
                    idx = slot[2]
                    pool.replace(slot)
                    yield (
                        idx,
                        {
                            "ok": False,
                            "meta": {},
                            "results": [],
                            "failure": {
                                "stage": "timeout",
                                "error_type": "TimeoutError",
                                "message": f"the log ran past timeout_per_log = {timeout:g} s and its worker was stopped",
                            },
                        },
                    )
    finally:
        pool.close()


def _iter_threads(
    tasks: List[Tuple[int, str]], job: Any, spec_d: Dict[str, Any], workers: int
) -> Iterator[Tuple[int, Dict[str, Any]]]:
    it = iter(tasks)
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="quadid-batch") as ex:
        running: Dict[Any, int] = {}
        try:
            for _ in range(2 * workers):
                t = next(it, None)
                if t is None:
                    break
                running[ex.submit(_run_job, job, t[1], spec_d)] = t[0]
            while running:
                doneset, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for f in doneset:
                    idx = running.pop(f)
                    t = next(it, None)
                    if t is not None:
                        running[ex.submit(_run_job, job, t[1], spec_d)] = t[0]
                    try:
                        out = f.result()
                    except BaseException as exc:  # noqa: BLE001 - recorded as the log's failure
                        out = {"ok": False, "meta": {}, "results": [], "failure": _failure("job", exc)}
                    yield idx, out
        finally:
            for f in running:
                f.cancel()


def _dask_job(job_ref: Any, path: str, spec_d: Dict[str, Any]) -> Dict[str, Any]:
    """The task a Dask worker runs for one log (numeric libraries already sized by the worker)."""
    warnings.simplefilter("ignore", QuadidWarning)
    return _run_job(job_ref, path, spec_d)


def _iter_dask(
    tasks: List[Tuple[int, str]], job: Any, spec_d: Dict[str, Any], client: Any, retries: int
) -> Iterator[Tuple[int, Dict[str, Any]]]:
    from distributed import as_completed

    key0 = hashlib.sha1(f"{time.time()}-{os.getpid()}".encode()).hexdigest()[:10]
    futs = {}
    for idx, path in tasks:
        f = client.submit(_dask_job, job, path, spec_d, key=f"quadid-batch-{key0}-{idx}", pure=False, retries=retries)
        futs[f] = idx
    try:
        for f in as_completed(list(futs)):
            idx = futs[f]
            try:
                out = f.result()
            except Exception as exc:  # noqa: BLE001 - a lost task (KilledWorker...) is this log's failure
                out = {
                    "ok": False,
                    "meta": {},
                    "results": [],
                    "failure": {"stage": "worker", "error_type": type(exc).__name__, "message": (str(exc) or repr(exc))[:2000]},
                }
            yield idx, out
    finally:
        for f in futs:
            if not f.done():
                f.cancel()


def run(
    sources: Any,
    spec: Any = None,
    *,
    catalog: Any = "quadid.sqlite",
    engine: str = "local",
    workers: Optional[int] = None,
    client: Any = None,
    dask: Optional[str] = None,
    resume: bool = True,
    progress: bool = True,
    timeout_per_log: Optional[float] = None,
    retries: int = 2,
) -> BatchResult:
    """Runs ``spec`` over every log of ``sources`` (paths, directories searched recursively, or
    globs) and writes each log's outcome to the SQLite ``catalog`` as it arrives.

    ``engine``: ``"local"`` (threads for the built-in job, processes for a Python callable or
    when ``timeout_per_log`` is set), ``"threads"``, ``"processes"``, or ``"dask"`` (with
    ``client`` a ``dask.distributed.Client`` or ``dask`` a scheduler address; ``retries`` per
    task on lost workers). ``workers``: local threads / processes (None: every core).
    ``resume``: skip logs whose content and spec already have an outcome. ``timeout_per_log``
    (seconds, local processes only): a log still running after it is stopped and recorded as a
    ``timeout`` failure. Ctrl-C stops cleanly: finished logs are kept, the run is marked
    ``interrupted`` and KeyboardInterrupt propagates. Returns a :class:`BatchResult`.
    """
    sp = _spec(spec)
    if not isinstance(engine, str) or engine not in _ENGINES:
        raise InvalidParameterError(f"engine = {engine!r}: expected one of {list(_ENGINES)}")
    w = _workers(workers)
    resume = _bool(resume, "resume")
    progress = _bool(progress, "progress")
    retries = nonneg_int(retries, "retries")
    if retries > 100:
        raise InvalidParameterError(f"retries = {retries}: at most 100")
    if timeout_per_log is not None:
        timeout_per_log = positive(timeout_per_log, "timeout_per_log")
    if engine == "dask":
        if timeout_per_log is not None:
            raise InvalidParameterError(
                "timeout_per_log: not available with engine='dask' (a running Dask task cannot be stopped); use a local engine"
            )
        if client is None and dask is None:
            raise InvalidParameterError("engine='dask' needs client=dask.distributed.Client(...) or dask='tcp://scheduler:8786'")
        if dask is not None and (not isinstance(dask, str) or not dask):
            raise InvalidParameterError(f"dask = {dask!r}: expected a scheduler address string")
    elif client is not None or dask is not None:
        raise InvalidParameterError("client / dask: only with engine='dask'")
    if sp.job is not None and engine in ("threads", "dask", "processes", "local"):
        try:
            import pickle

            pickle.dumps(sp.job)
        except Exception:
            if engine != "threads":
                raise InvalidParameterError(
                    f"job = {sp.job!r}: must be picklable (a module-level function) to leave the process"
                ) from None
    cpath = _catalog_path(catalog, must_exist=False)
    files = _expand(sources, [cpath, cpath + "-wal", cpath + "-shm", cpath + "-journal"])
    if engine == "local":
        engine = "processes" if (sp.job is not None or timeout_per_log is not None) else "threads"
    if engine == "threads" and timeout_per_log is not None:
        raise InvalidParameterError("timeout_per_log: needs engine='processes' or 'local' (a running thread cannot be stopped)")
    nw = int(_core.batch_worker_count(w, max(1, len(files))))
    cat = Catalog(cpath, create=True)
    spec_d = sp.to_dict()
    spec_d.pop("job", None)
    spec_d.pop("schema", None)
    spec_hash = sp.hash
    t0 = time.perf_counter()
    run_id = cat._begin_run(sp, engine, nw, len(files))
    done = failed = skipped = 0
    status = "running"
    # Identify every file by content; unchanged files reuse the catalogue's hash.
    todo: List[Tuple[int, str]] = []
    stats: Dict[int, Tuple[str, Tuple[int, int], str]] = {}
    done_keys = cat._done(spec_hash) if resume else set()
    hashes_seen: set = set()
    prog = None
    try:
        for i, p in enumerate(files):
            try:
                st = os.stat(p)
                key = (int(st.st_size), int(st.st_mtime_ns))
                h = cat._known_hash(p, *key) or _hash_file(p)
            except OSError as exc:
                cat._record(run_id, spec_hash, p, (0, 0), "unreadable:" + p, {"ok": False, "failure": _failure("hash", exc)})
                failed += 1
                continue
            if h in done_keys or h in hashes_seen:
                skipped += 1
                continue
            hashes_seen.add(h)
            stats[i] = (p, key, h)
            todo.append((i, p))
        prog = _Progress(len(todo), progress)
        if engine == "threads":
            it = _iter_threads(todo, sp.job, spec_d, nw)
        elif engine == "processes":
            it = _iter_processes(todo, sp.job, spec_d, nw, timeout_per_log)
        else:
            cl = client
            own = None
            if cl is None:
                from distributed import Client

                own = cl = Client(dask)
            try:
                it = _iter_dask(todo, sp.job, spec_d, cl, retries)
                for idx, out in it:
                    p, key, h = stats[idx]
                    cat._record(run_id, spec_hash, p, key, h, out)
                    done, failed = (done + 1, failed) if out.get("ok") else (done, failed + 1)
                    prog.update(bool(out.get("ok")))
            finally:
                if own is not None:
                    own.close()
            it = iter(())
        for idx, out in it:
            p, key, h = stats[idx]
            cat._record(run_id, spec_hash, p, key, h, out)
            if out.get("ok"):
                done += 1
            else:
                failed += 1
            prog.update(bool(out.get("ok")))
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        if prog is not None:
            prog.close()
        if status == "running":
            status = "failed"
        try:
            cat._end_run(run_id, status, done, failed, skipped)
            fails = [f for f in cat.failures() if f["run_id"] == run_id]
        finally:
            cat.close()
    return BatchResult(cpath, sp, run_id, len(files), done, failed, skipped, time.perf_counter() - t0, status, fails, engine, nw)


# -- command line ---------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    from .cli import _int_grid

    p = argparse.ArgumentParser(
        prog="quadid batch",
        description="Identify the rate loop of many logs into an SQLite catalogue; --summary for fleet figures.",
    )
    p.add_argument("sources", nargs="*", help="log files, directories (searched recursively) or globs")
    p.add_argument("--axis", action="append", choices=list(_AXES), help="axis to identify (repeatable; default roll)")
    p.add_argument("--na", type=_int_grid, default=list(range(1, 11)), help="A orders, e.g. 1:10 (default 1:10)")
    p.add_argument("--nb", type=_int_grid, default=list(range(1, 11)), help="B orders (default 1:10)")
    p.add_argument("--nk", type=_int_grid, default=list(range(1, 10)), help="delays (default 1:9)")
    p.add_argument("--split", type=float, default=0.7, help="estimation fraction (default 0.7)")
    p.add_argument("--vibration", action="store_true", help="add vibration strength, peaks and notch advice")
    p.add_argument("--catalog", default="quadid.sqlite", help="the SQLite catalogue (default quadid.sqlite)")
    p.add_argument("--workers", type=int, default=None, help="local workers (default: every core)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS")
    p.add_argument("--timeout", type=float, default=None, help="seconds per log before it is stopped (local processes)")
    p.add_argument("--no-resume", action="store_true", help="recompute logs that already have an outcome")
    p.add_argument("--summary", action="store_true", help="print the fleet summary of the catalogue instead of running")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def cli_main(argv: Optional[Sequence[str]] = None) -> int:
    """``quadid batch SOURCES... [--axis roll] [--na 1:10 --nb 1:10 --nk 1:9] [--catalog F]
    [--workers N] [--dask ADDRESS] [--json]`` and ``quadid batch --summary --catalog F``.
    Exit 0 done (failed logs are listed, they do not fail the batch), 2 bad input, 130 Ctrl-C
    (the catalogue is left resumable)."""
    if argv is None:
        argv = sys.argv[1:]
    if isinstance(argv, (str, bytes)) or not isinstance(argv, (list, tuple)) or not all(isinstance(a, str) for a in argv):
        raise InvalidParameterError(f"argv: expected a list of str arguments, got {argv!r}"[:200])
    try:
        args = _parser().parse_args(list(argv))
    except SystemExit as exc:
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    try:
        if args.summary:
            with open(args.catalog) as cat:
                s = cat.summary()
            if args.json:
                print(json.dumps(s, indent=1))
            else:
                _print_summary(s)
            return 0
        if not args.sources:
            raise InvalidParameterError("give at least one source (a log file, a directory or a glob), or --summary")
        spec = Spec(axes=args.axis or ["roll"], na=args.na, nb=args.nb, nk=args.nk, split=args.split, vibration=args.vibration)
        res = run(
            args.sources,
            spec,
            catalog=args.catalog,
            engine="dask" if args.dask else "local",
            workers=args.workers,
            dask=args.dask,
            resume=not args.no_resume,
            progress=not (args.quiet or args.json),
            timeout_per_log=args.timeout,
        )
        if args.json:
            print(json.dumps(res.to_dict(), indent=1))
        else:
            print(
                f"{res.n_logs} logs: {res.n_done} done, {res.n_failed} failed, {res.n_skipped} already in {res.catalog}; {res.wall_s:.1f} s, {res.logs_per_s:.1f} logs/s"
            )
            for f in res.failures[:50]:
                print(f"  failed [{f['stage']}] {f['path']}: {f['error_type']}: {f['message'][:160]}")
        return 0
    except KeyboardInterrupt:
        print("quadid batch: interrupted; finished logs are in the catalogue, run again to resume", file=sys.stderr)
        return 130
    except QuadidError as exc:
        print(f"quadid batch: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2


def _print_summary(s: Mapping[str, Any]) -> None:
    for veh, axes in s["vehicles"].items():
        for ax, figs in axes.items():
            parts = [
                f"{k} {v['median']:.4g} (MAD {v['mad']:.2g}, n {v['n']})"
                for k, v in figs.items()
                if k in ("dc_gain", "bandwidth_hz", "dominant_hz", "vib_strength")
            ]
            print(f"{veh} {ax}: " + "; ".join(parts))
    print(f"{len(s['flagged'])} deviating figure(s)")
    for f in s["flagged"][:100]:
        print(
            f"  {f['vehicle']} {f['axis']} {f['path']}: {f['figure']} = {f['value']:.4g} vs median {f['median']:.4g} (z {f['z']:+.1f})"
        )
