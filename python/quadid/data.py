"""Input-output data for identification: :class:`IdData`.

Sample times agree when ``|ts_a - ts_b| <= TS_RTOL * max(ts_a, ts_b)`` (relative tolerance
``TS_RTOL = 1e-6``, see CONVENTIONS.md): data read from logs whose time stamps were averaged
into a sample time still combine, a different rate never does.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ._arrays import as_float_array, positive
from .errors import InvalidParameterError, ShapeError, TooShortError

__all__ = ["IdData", "TS_RTOL", "MAX_CHANNELS", "same_ts"]

#: Relative tolerance within which two sample times are the same (see module docstring).
TS_RTOL = 1e-6

#: Largest number of input channels of one data set.
MAX_CHANNELS = 1000


def __dir__() -> List[str]:
    return sorted(__all__)


def same_ts(a: float, b: float) -> bool:
    """True when sample times ``a`` and ``b`` agree within :data:`TS_RTOL` (relative)."""
    return abs(a - b) <= TS_RTOL * max(abs(a), abs(b))


def _names(value: Any, n: int, name: str, default: List[str]) -> List[str]:
    if value is None:
        return list(default)
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise InvalidParameterError(f"{name} = {value!r}: expected a list of {n} channel name(s)")
    out = list(value)
    if len(out) != n:
        raise ShapeError(f"{name}: {n} name(s) expected, got {len(out)}")
    for v in out:
        if not isinstance(v, str) or not v.strip():
            raise InvalidParameterError(f"{name}: every channel name must be a non-empty string, got {v!r}")
    if len(set(out)) != len(out):
        raise InvalidParameterError(f"{name}: channel names must be distinct, got {out}")
    return out


def _finite_float(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"{name} = {value!r}: must be a finite number")
    v = float(value)
    if not math.isfinite(v):
        raise InvalidParameterError(f"{name} = {value!r}: must be finite")
    return v


class IdData:
    """One output and one or more inputs sampled every ``ts`` seconds.

    Parameters
    ----------
    y : array_like, shape (N,)
        Output (for example the measured roll rate).
    u : array_like, shape (N,) or (N, nu)
        Input channels (for example the rate-loop plant input).
    ts : float
        Sample time in seconds, > 0.
    output_names, input_names : names of the channels (default ``y``, ``u0``, ``u1``, ...).
    units : optional dict mapping channel names to unit strings.
    t_start : time of the first sample in seconds.

    Several experiments are combined with :meth:`merge`; estimators then build regressors per
    experiment, never across the boundary between two of them. Inputs are copied: the
    caller's arrays are never modified.
    """

    def __init__(
        self,
        y: Any,
        u: Any,
        ts: float,
        output_names: Optional[Sequence[str]] = None,
        input_names: Optional[Sequence[str]] = None,
        units: Optional[Dict[str, str]] = None,
        t_start: float = 0.0,
    ) -> None:
        self.ts = positive(ts, "ts")
        t0 = _finite_float(t_start, "t_start")
        y = as_float_array(y, "y")
        if y.ndim == 2 and y.shape[1] == 1:
            y = y[:, 0].copy()
        if y.ndim != 1:
            raise ShapeError(f"y: one output is supported, expected shape (N,), got {y.shape}")
        u = as_float_array(u, "u")
        if u.ndim == 1:
            u = u[:, None]
        if u.ndim != 2:
            raise ShapeError(f"u: expected shape (N,) or (N, nu), got {u.shape}")
        if u.shape[0] != y.shape[0]:
            if u.shape[1] == y.shape[0] and u.shape[0] < u.shape[1]:
                raise ShapeError(f"u has shape {u.shape}: inputs go in columns, pass u.T (expected ({y.shape[0]}, nu))")
            raise ShapeError(f"y has {y.shape[0]} samples but u has {u.shape[0]}")
        if y.shape[0] < 2:
            raise TooShortError(f"IdData needs at least 2 samples, got {y.shape[0]}")
        if u.shape[1] == 0:
            raise ShapeError("u has no input channel")
        if u.shape[1] > MAX_CHANNELS:
            raise ShapeError(f"u has {u.shape[1]} input channels (more than {MAX_CHANNELS}); inputs go in columns")
        self._y: List[np.ndarray] = [y]
        self._u: List[np.ndarray] = [u]
        self._t_start: List[float] = [t0]
        nu = u.shape[1]
        self.output_names = _names(output_names, 1, "output_names", ["y"])
        self.input_names = _names(input_names, nu, "input_names", [f"u{i}" for i in range(nu)])
        if units is not None and not isinstance(units, dict):
            raise InvalidParameterError(f"units = {units!r}: expected a dict of channel name to unit string")
        for k, v in (units or {}).items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise InvalidParameterError(f"units: keys and values must be strings, got {k!r}: {v!r}")
        self.units = dict(units or {})
        self.trend: List[Dict[str, Any]] = [{}]

    # -- construction helpers -------------------------------------------------------------
    @classmethod
    def _from_parts(
        cls,
        parent: "IdData",
        ys: List[np.ndarray],
        us: List[np.ndarray],
        starts: List[float],
        trend: Optional[List[Dict[str, Any]]] = None,
    ) -> "IdData":
        obj = cls.__new__(cls)
        obj.ts = parent.ts
        obj._y, obj._u, obj._t_start = ys, us, starts
        obj.output_names = list(parent.output_names)
        obj.input_names = list(parent.input_names)
        obj.units = dict(parent.units)
        obj.trend = trend if trend is not None else [dict(t) for t in parent.trend]
        return obj

    @staticmethod
    def merge(*datasets: "IdData") -> "IdData":
        """Combines experiments (same ts, same channels) into one multi-experiment data set."""
        if len(datasets) == 1 and isinstance(datasets[0], (list, tuple)):
            datasets = tuple(datasets[0])
        if not datasets:
            raise InvalidParameterError("merge needs at least one IdData")
        first = datasets[0]
        for d in datasets:
            if not isinstance(d, IdData):
                raise InvalidParameterError(f"merge takes IdData objects, got {type(d).__name__}")
        for d in datasets:
            if not same_ts(d.ts, first.ts):
                raise ShapeError(
                    f"cannot merge experiments with sample times {first.ts} and {d.ts} (relative tolerance {TS_RTOL:g})"
                )
            if d.n_inputs != first.n_inputs:
                raise ShapeError(f"cannot merge experiments with {first.n_inputs} and {d.n_inputs} inputs")
            if d.input_names != first.input_names or d.output_names != first.output_names:
                raise ShapeError(
                    f"cannot merge experiments with channels {first.output_names + first.input_names} and {d.output_names + d.input_names}"
                )
        ys = [y for d in datasets for y in d._y]
        us = [u for d in datasets for u in d._u]
        st = [s for d in datasets for s in d._t_start]
        tr = [t for d in datasets for t in d.trend]
        return IdData._from_parts(first, ys, us, st, tr)

    # -- properties -----------------------------------------------------------------------
    @property
    def n_experiments(self) -> int:
        return len(self._y)

    @property
    def n_inputs(self) -> int:
        return self._u[0].shape[1]

    @property
    def n_samples(self) -> int:
        """Total number of samples over all experiments."""
        return sum(len(y) for y in self._y)

    def _single(self, what: str) -> int:
        if self.n_experiments != 1:
            raise ShapeError(f"{what} is defined for one experiment; this data has {self.n_experiments} (use .experiment(i))")
        return 0

    @property
    def y(self) -> np.ndarray:
        """Output of a single-experiment data set (a copy)."""
        return self._y[self._single("y")].copy()

    @property
    def u(self) -> np.ndarray:
        """Inputs (N, nu) of a single-experiment data set (a copy)."""
        return self._u[self._single("u")].copy()

    @property
    def time(self) -> np.ndarray:
        i = self._single("time")
        return self._t_start[i] + self.ts * np.arange(len(self._y[i]))

    def experiment(self, i: int) -> "IdData":
        """Experiment ``i`` as its own data set."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise InvalidParameterError(f"i = {i!r}: must be an integer experiment index")
        if not -self.n_experiments <= i < self.n_experiments:
            raise InvalidParameterError(f"experiment index {i} out of range ({self.n_experiments} experiments)")
        return IdData._from_parts(self, [self._y[i]], [self._u[i]], [self._t_start[i]], [dict(self.trend[i])])

    def experiments(self) -> List["IdData"]:
        return [self.experiment(i) for i in range(self.n_experiments)]

    def __len__(self) -> int:
        return self.n_samples

    def __repr__(self) -> str:
        lengths = [len(y) for y in self._y]
        exp = f"{lengths[0]} samples" if len(lengths) == 1 else f"{len(lengths)} experiments of {lengths} samples"
        return f"IdData({exp}, ts={self.ts:g} s, output={self.output_names[0]!r}, inputs={self.input_names!r})"

    # -- transformations ------------------------------------------------------------------
    def __getitem__(self, key: slice) -> "IdData":
        """Sample slicing of a single-experiment data set: ``d[100:2000]``."""
        if not isinstance(key, slice):
            raise InvalidParameterError("IdData supports slicing by sample range only, e.g. data[100:2000]")
        i = self._single("slicing")
        n = len(self._y[i])
        for part in (key.start, key.stop, key.step):
            if part is not None and (isinstance(part, bool) or not isinstance(part, (int, np.integer))):
                raise InvalidParameterError(f"slice bounds must be integers or None, got {key!r}")
        start, stop, step = key.indices(n)
        if step != 1:
            raise InvalidParameterError("slicing with a step would change ts; resample explicitly")
        if stop - start < 2:
            raise TooShortError(f"slice [{start}:{stop}] keeps fewer than 2 samples")
        return IdData._from_parts(
            self, [self._y[i][start:stop].copy()], [self._u[i][start:stop].copy()], [self._t_start[i] + start * self.ts]
        )

    def time_slice(self, t_from: Optional[float] = None, t_to: Optional[float] = None) -> "IdData":
        """Samples with ``t_from <= t < t_to`` (seconds)."""
        t = self.time
        lo_t = None if t_from is None else _finite_float(t_from, "t_from")
        hi_t = None if t_to is None else _finite_float(t_to, "t_to")
        if lo_t is not None and hi_t is not None and not hi_t > lo_t:
            raise InvalidParameterError(f"t_to = {t_to!r} must be greater than t_from = {t_from!r}")
        lo = 0 if lo_t is None else int(np.searchsorted(t, lo_t - 1e-9 * self.ts, side="left"))
        hi = len(t) if hi_t is None else int(np.searchsorted(t, hi_t - 1e-9 * self.ts, side="left"))
        if hi - lo < 2:
            raise TooShortError(f"time_slice({t_from!r}, {t_to!r}) keeps {max(hi - lo, 0)} sample(s); at least 2 are needed")
        return self[lo:hi]

    def split(self, fraction: float = 0.7) -> Tuple["IdData", "IdData"]:
        """(estimation, validation): the first ``fraction`` of each experiment and the rest."""
        f = _finite_float(fraction, "fraction")
        if not (0.0 < f < 1.0):
            raise InvalidParameterError(f"fraction = {fraction!r}: must be in (0, 1)")
        est_y, est_u, val_y, val_u, est_s, val_s = [], [], [], [], [], []
        for y, u, s in zip(self._y, self._u, self._t_start):
            k = int(round(f * len(y)))
            if k < 2 or len(y) - k < 2:
                raise TooShortError(f"split({f}) of an experiment with {len(y)} samples leaves a part shorter than 2")
            est_y.append(y[:k].copy())
            est_u.append(u[:k].copy())
            val_y.append(y[k:].copy())
            val_u.append(u[k:].copy())
            est_s.append(s)
            val_s.append(s + k * self.ts)
        return IdData._from_parts(self, est_y, est_u, est_s), IdData._from_parts(self, val_y, val_u, val_s)

    def detrend(self, kind: str = "constant") -> "IdData":
        """Removes the mean (``"constant"``) or a least-squares line (``"linear"``) from every
        channel of every experiment; the removed trends are kept in ``.trend``."""
        if not isinstance(kind, str) or kind not in ("constant", "linear"):
            raise InvalidParameterError(f"kind = {kind!r}: must be 'constant' or 'linear'")
        ys, us, trends = [], [], []
        for y, u in zip(self._y, self._u):
            n = len(y)
            if kind == "constant":
                my, mu = y.mean(), u.mean(axis=0)
                ys.append(y - my)
                us.append(u - mu)
                trends.append({"kind": "constant", "y": float(my), "u": mu.tolist()})
            else:
                t = np.arange(n, dtype=float)
                X = np.column_stack([np.ones(n), t])
                cy, *_ = np.linalg.lstsq(X, y, rcond=None)
                cu, *_ = np.linalg.lstsq(X, u, rcond=None)
                ys.append(y - X @ cy)
                us.append(u - X @ cu)
                trends.append({"kind": "linear", "y": cy.tolist(), "u": cu.T.tolist()})
        return IdData._from_parts(self, ys, us, list(self._t_start), trends)

    # -- for the kernels ------------------------------------------------------------------
    def _channels(self) -> Tuple[List[np.ndarray], List[np.ndarray]]:
        """Outputs and channel-major inputs (nu, N), C-contiguous, as the core expects."""
        return list(self._y), [np.ascontiguousarray(u.T) for u in self._u]

    def plot(self, ax: Any = None) -> Any:
        """Output and inputs over time, experiments and gaps marked (see :func:`quadid.plot.iddata`); returns the axes."""
        from . import plot

        return plot.iddata(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": "quadid/1",
            "kind": "id_data",
            "ts": self.ts,
            "output_names": self.output_names,
            "input_names": self.input_names,
            "units": self.units,
            "experiments": [{"t_start": s, "y": y.tolist(), "u": u.tolist()} for y, u, s in zip(self._y, self._u, self._t_start)],
        }

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "IdData":
        """Rebuilds the data of :meth:`to_dict`, validated like the constructor."""
        if not isinstance(d, dict):
            raise InvalidParameterError(f"d: expected a dict from IdData.to_dict(), got {type(d).__name__}")
        for key in ("ts", "experiments"):
            if key not in d:
                raise InvalidParameterError(f"d: missing key {key!r} (not an IdData.to_dict())")
        exps = d["experiments"]
        if not isinstance(exps, list) or not exps or not all(isinstance(e, dict) and "y" in e and "u" in e for e in exps):
            raise InvalidParameterError("d['experiments']: expected a non-empty list of {'y': ..., 'u': ...}")
        parts = [
            cls(
                e["y"],
                e["u"],
                d["ts"],
                output_names=d.get("output_names"),
                input_names=d.get("input_names"),
                units=d.get("units"),
                t_start=e.get("t_start", 0.0),
            )
            for e in exps
        ]
        return IdData.merge(*parts)
