"""ANFIS: Takagi-Sugeno fuzzy networks trained by Jang's hybrid learning, NARX models of the
rate dynamics and input selection (THESIS.md section 8).

Owns: :func:`fit` (static networks), :func:`narx` (dynamic models from :class:`~quadid.IdData`
with the row conventions of ARX), :func:`select_inputs` (sequential forward or exhaustive
search), the result objects :class:`AnfisModel`, :class:`NarxModel`, :class:`Selection` and
their JSON form (``qi.save`` / ``qi.load``, kind ``"anfis_model"``).
Leaves to others: every numerical step (the Rust core, ``quadcore::anfis``), the fit % and
its labels (:func:`quadid.compare`, :class:`quadid.CompareResult`), ARX models
(:mod:`quadid.ident`).

Conventions (see CONVENTIONS.md):

- Gaussian MFs are ``exp(-(x - c)^2 / sigma^2)`` (thesis eq 4.18), parameters ``[c, sigma]``;
  MATLAB's ``gaussmf`` standard deviation is ``sigma / sqrt(2)``. Bell ``[a, b, c]``:
  ``1 / (1 + |(x - c)/a|^(2b))``; triangular ``[a, b, c]``; trapezoidal ``[a, b, c, d]``.
- Consequents are rows ``[p_1 .. p_n, q]`` (``f = p . x + q``) or ``[q]`` (zero order).
- Each epoch solves the consequents by least squares (minimum-norm in column-scaled
  coordinates, eigenvalues below 1e-13 of the largest dropped, no ridge; rank and condition
  reported), then steps the premises by ``step`` along the normalised negative gradient.
  Jang's rule: the step grows by ``grow`` after four consecutive decreases of the training
  error and shrinks by ``shrink`` after two consecutive oscillations. Widths are kept at or
  above 1e-3 of the training range of their input. The parameters of the epoch with the lowest
  checking RMSE (training RMSE without a checking set) are returned.
- NARX regressors are ``[y(t - l) for l in y_lags] + [u_i(t - l) for l in u_lags[i]]``, rows
  ``t = t0 .. N - 1`` of every experiment with the common ``t0 = max(lags)`` (never crossing an
  experiment boundary), as ARX.
"""

from __future__ import annotations

import itertools
import math
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._arrays import as_float_array, nonneg_int, positive
from .data import IdData, same_ts
from .errors import DataError, InvalidParameterError, ResourceLimitError, ShapeError, TooShortError

__all__ = [
    "AnfisModel",
    "NarxModel",
    "Selection",
    "AnfisStream",
    "fit",
    "narx",
    "select_inputs",
    "from_dict",
    "MF_KINDS",
    "INITS",
    "MAX_ABS",
    "MAX_LAG",
    "MAX_EPOCHS",
    "MAX_HORIZON",
]


def __dir__() -> List[str]:
    return sorted(__all__)


#: Membership-function shapes and their parameter names.
MF_KINDS: Dict[str, Tuple[str, ...]] = {
    "gaussian": ("c", "sigma"),
    "bell": ("a", "b", "c"),
    "triangular": ("a", "b", "c"),
    "trapezoidal": ("a", "b", "c", "d"),
}

#: Rule-base initialisations.
INITS = ("grid", "subtractive", "fcm")

#: Largest magnitude of inputs and targets (the core's bound; sums of squares stay finite).
MAX_ABS = 1e100

#: Largest lag of a NARX regressor.
MAX_LAG = 10_000

#: Largest number of training epochs.
MAX_EPOCHS = 1_000_000

#: Largest k of a k-step prediction (each step is one pass over the data).
MAX_HORIZON = 1000

_SCHEMA = "quadid/1"


def _limit(what: str, value: int, limit: int) -> None:
    if value > limit:
        err = ResourceLimitError(f"{what} = {value}: at most {limit} is supported")
        err.what, err.requested, err.limit = what, value, limit
        raise err


def _real(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"{name} = {value!r}: must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise InvalidParameterError(f"{name} = {value!r}: must be finite")
    return v


def _magnitude(a: np.ndarray, name: str) -> None:
    if a.size:
        peak = float(np.max(np.abs(a)))
        if peak > MAX_ABS:
            err = DataError(f"{name}: values up to {peak:.3g} exceed {MAX_ABS:g} (MAX_ABS); rescale the data (a change of unit)")
            vars(err).update(what=name, requested=peak, limit=MAX_ABS)
            raise err


def _matrix(x: Any, name: str, n_cols: Optional[int] = None) -> np.ndarray:
    a = as_float_array(x, name)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ShapeError(f"{name}: expected shape (N, n_inputs), got {a.shape}")
    if n_cols is not None and a.shape[1] != n_cols:
        raise ShapeError(f"{name}: expected {n_cols} column(s) (one per input), got shape {a.shape}")
    if a.shape[1] == 0:
        raise ShapeError(f"{name}: has no input column")
    _magnitude(a, name)
    return np.ascontiguousarray(a)


def _vector(y: Any, name: str, n: int) -> np.ndarray:
    a = as_float_array(y, name)
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0].copy()
    if a.ndim != 1:
        raise ShapeError(f"{name}: expected shape (N,), got {a.shape}")
    if a.shape[0] != n:
        raise ShapeError(f"{name}: expected {n} samples (one per row of X), got {a.shape[0]}")
    _magnitude(a, name)
    return a


def _names(value: Any, n: int, name: str, default: List[str]) -> List[str]:
    if value is None:
        return default
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise InvalidParameterError(f"{name} = {value!r}: expected a list of {n} names")
    out = list(value)
    if len(out) != n or not all(isinstance(v, str) and v for v in out):
        raise ShapeError(f"{name}: {n} non-empty strings expected, got {out!r}")
    return out


def _seed(seed: Any) -> int:
    s = nonneg_int(seed, "seed")
    if s >= 2**64:
        raise InvalidParameterError(f"seed = {seed!r}: must be below 2**64")
    return s


def _kind(mf: Any) -> str:
    if not isinstance(mf, str) or mf not in MF_KINDS:
        raise InvalidParameterError(f"mf = {mf!r}: must be one of {sorted(MF_KINDS)}")
    return mf


def _order(order: Any) -> int:
    o = nonneg_int(order, "order")
    if o not in (0, 1):
        raise InvalidParameterError(f"order = {order!r}: must be 0 (constant consequents) or 1 (linear consequents)")
    return o


def _centre(kind: str, p: np.ndarray) -> float:
    if kind == "gaussian":
        return float(p[0])
    if kind == "bell":
        return float(p[2])
    if kind == "triangular":
        return float(p[1])
    return float(0.5 * (p[1] + p[2]))


_WORDS = {2: ("low", "high"), 3: ("low", "medium", "high"), 5: ("very low", "low", "medium", "high", "very high")}


class AnfisStream:
    """Streaming single-sample evaluation (the form flight code runs): ``step(x)`` returns the
    output for one sample ``x`` (one value per input). Owns a copy of the network."""

    def __init__(self, model: "AnfisModel") -> None:
        if not isinstance(model, AnfisModel):
            raise InvalidParameterError(f"model must be a quadid.anfis.AnfisModel, got {type(model).__name__}")
        self._n = model.n_inputs
        self._s = _core._AnfisStream(*model._net())

    def step(self, x: Any) -> float:
        v = as_float_array(x, "x")
        if v.ndim != 1 or v.shape[0] != self._n:
            raise ShapeError(f"x: expected {self._n} values (one per input), got shape {v.shape}")
        _magnitude(v, "x")
        return float(self._s.step(v))


class AnfisModel:
    """A trained Takagi-Sugeno network.

    Attributes
    ----------
    mf : MF shape (``MF_KINDS``); order : 0 or 1 (consequent order)
    mfs : list of arrays, ``mfs[i]`` of shape (n_mfs_i, n_params): MF parameters of input ``i``
    rule_indices : int array (R, n_inputs): the MF of each input each rule uses
    consequents : array (R, n_inputs + 1) rows ``[p_1..p_n, q]`` (first order) or (R, 1)
    input_names, output_name : labels used by :attr:`rules`
    rmse_train, rmse_check : RMSE of the kept epoch (``rmse_check`` None without a checking set)
    best_epoch : index (from 0) of the kept epoch
    history : dict of arrays ``epoch``, ``rmse_train``, ``rmse_check`` (empty without a checking
    set), ``step``
    termination : ``"epochs"``, ``"error_goal"`` or ``"gradient_vanished"``
    rank, n_consequents, cond : numerical rank, size and condition number of the kept epoch's
    consequent least squares
    info : init, seed and other settings of the training
    """

    def __init__(
        self,
        mf: str,
        mfs: Sequence[Any],
        rule_indices: Any,
        consequents: Any,
        *,
        order: int = 1,
        input_names: Optional[Sequence[str]] = None,
        output_name: str = "y",
        rmse_train: Optional[float] = None,
        rmse_check: Optional[float] = None,
        best_epoch: int = 0,
        history: Optional[Dict[str, Any]] = None,
        termination: str = "epochs",
        rank: int = 0,
        n_consequents: int = 0,
        cond: Optional[float] = None,
        info: Optional[Dict[str, Any]] = None,
    ) -> None:
        self.mf = _kind(mf)
        self.order = _order(order)
        if isinstance(mfs, (str, bytes)) or not isinstance(mfs, (list, tuple)) or not mfs:
            raise InvalidParameterError("mfs: expected a non-empty list with one (n_mfs, n_params) array per input")
        np_ = len(MF_KINDS[self.mf])
        self.mfs = []
        for i, m in enumerate(mfs):
            a = as_float_array(m, f"mfs[{i}]")
            if a.ndim != 2 or a.shape[1] != np_ or a.shape[0] == 0:
                raise ShapeError(f"mfs[{i}]: expected shape (n_mfs, {np_}) for {self.mf} MFs, got {a.shape}")
            self.mfs.append(a)
        n = len(self.mfs)
        try:
            ri = np.asarray(rule_indices)
        except ValueError as e:  # ragged nested lists
            raise ShapeError(f"rule_indices: expected an integer array (R, {n}): {e}") from None
        if ri.dtype.kind not in "iu" or ri.ndim != 2 or ri.shape[1] != n or ri.shape[0] == 0:
            raise ShapeError(f"rule_indices: expected a non-empty integer array (R, {n}), got {ri.dtype} {ri.shape}")
        if (ri < 0).any() or any((ri[:, i] >= self.mfs[i].shape[0]).any() for i in range(n)):
            raise InvalidParameterError("rule_indices: every entry must index an MF of its input")
        self.rule_indices = ri.astype(np.int64)
        width = n + 1 if self.order == 1 else 1
        c = as_float_array(consequents, "consequents")
        if c.shape != (ri.shape[0], width):
            raise ShapeError(f"consequents: expected shape ({ri.shape[0]}, {width}), got {c.shape}")
        self.consequents = c
        self.input_names = _names(input_names, n, "input_names", [f"x{i + 1}" for i in range(n)])
        if not isinstance(output_name, str) or not output_name:
            raise InvalidParameterError(f"output_name = {output_name!r}: must be a non-empty string")
        self.output_name = output_name
        self.rmse_train = None if rmse_train is None else _real(rmse_train, "rmse_train")
        self.rmse_check = (
            None
            if rmse_check is None or (isinstance(rmse_check, float) and math.isnan(rmse_check))
            else _real(rmse_check, "rmse_check")
        )
        self.best_epoch = nonneg_int(best_epoch, "best_epoch")
        h = history or {}
        if not isinstance(h, dict):
            raise InvalidParameterError("history: expected a dict of arrays")
        self.history = {
            "rmse_train": as_float_array(h.get("rmse_train", []), "history.rmse_train", ndim=1),
            "rmse_check": as_float_array(
                [np.nan if v is None else v for v in h.get("rmse_check", [])], "history.rmse_check", ndim=1, finite=False
            ),
            "step": as_float_array(h.get("step", []), "history.step", ndim=1),
        }
        # The core reports NaN checking errors when there is no checking set; the history keeps
        # no placeholder for them (an empty array) rather than a column of NaN.
        hc = self.history["rmse_check"]
        if hc.size and not np.isfinite(hc).any():
            self.history["rmse_check"] = hc[:0]
        else:
            as_float_array(hc, "history.rmse_check", ndim=1)  # mixed finite / non-finite: typed error
        if hc.size and np.isfinite(hc).all() and hc.size != self.history["rmse_train"].size:
            raise ShapeError(f"history.rmse_check has {hc.size} epochs, history.rmse_train {self.history['rmse_train'].size}")
        self.history["epoch"] = np.arange(self.history["rmse_train"].size)
        if termination not in ("epochs", "error_goal", "gradient_vanished"):
            raise InvalidParameterError(f"termination = {termination!r}: unknown")
        self.termination = termination
        self.rank = nonneg_int(rank, "rank")
        self.n_consequents = nonneg_int(n_consequents, "n_consequents")
        self.cond = None if cond is None or not math.isfinite(float(cond)) else _real(cond, "cond")
        if info is not None and not isinstance(info, dict):
            raise InvalidParameterError("info: must be a dict")
        self.info: Dict[str, Any] = dict(info or {})
        # A network the core refuses is refused here, not at its first use.
        self._check = _core.anfis_eval(*self._net(), np.ascontiguousarray(np.array([[_centre(self.mf, m[0]) for m in self.mfs]])))

    # -- structure --------------------------------------------------------------------------
    @property
    def n_inputs(self) -> int:
        return len(self.mfs)

    @property
    def n_rules(self) -> int:
        return int(self.rule_indices.shape[0])

    def _net(self) -> Tuple[str, List[np.ndarray], List[List[int]], int, np.ndarray]:
        return (
            self.mf,
            [np.ascontiguousarray(m) for m in self.mfs],
            self.rule_indices.tolist(),
            self.order,
            np.ascontiguousarray(self.consequents),
        )

    def _labels(self, i: int) -> List[str]:
        m = self.mfs[i]
        centres = [_centre(self.mf, p) for p in m]
        words = _WORDS.get(len(centres))
        if words is not None and all(a < b for a, b in zip(centres, centres[1:])):
            return list(words)
        return [f"about {c:.4g}" for c in centres]

    def membership(self, i: int) -> Dict[str, Any]:
        """The MFs of input ``i``: ``kind``, ``names`` of the parameters, ``params`` (n_mfs,
        n_params), ``labels`` used by :attr:`rules` and the width ``convention``."""
        k = nonneg_int(i, "i")
        if k >= self.n_inputs:
            raise InvalidParameterError(f"i = {i!r}: the model has {self.n_inputs} input(s)")
        conv = {
            "gaussian": "exp(-(x - c)^2 / sigma^2) (thesis eq 4.18; gaussmf std = sigma / sqrt(2))",
            "bell": "1 / (1 + |(x - c) / a|^(2 b))",
            "triangular": "rises on (a, b], falls on (b, c)",
            "trapezoidal": "rises on (a, b), 1 on [b, c], falls on (c, d)",
        }[self.mf]
        return {
            "input": self.input_names[k],
            "kind": self.mf,
            "names": list(MF_KINDS[self.mf]),
            "params": self.mfs[k].copy(),
            "labels": self._labels(k),
            "convention": conv,
        }

    @property
    def rules(self) -> List[str]:
        """The rules in words: ``IF y1 is high AND u1 is low THEN y = 0.5 y1 - 0.2 u1 + 0.1``."""
        labels = [self._labels(i) for i in range(self.n_inputs)]
        out = []
        for r in range(self.n_rules):
            cond = " AND ".join(f"{self.input_names[i]} is {labels[i][self.rule_indices[r, i]]}" for i in range(self.n_inputs))
            c = self.consequents[r]
            if self.order == 1:
                terms = " ".join(f"{'+' if v >= 0 else '-'} {abs(v):.4g} {nm}" for v, nm in zip(c[:-1], self.input_names))
                rhs = f"{terms} {'+' if c[-1] >= 0 else '-'} {abs(c[-1]):.4g}".lstrip("+ ")
            else:
                rhs = f"{c[0]:.4g}"
            out.append(f"IF {cond} THEN {self.output_name} = {rhs}")
        return out

    # -- evaluation -------------------------------------------------------------------------
    def predict(self, X: Any) -> np.ndarray:
        """Outputs for the rows of ``X`` (N, n_inputs) (a 1-D ``X`` is one input's samples)."""
        x = _matrix(X, "X", self.n_inputs)
        return np.asarray(_core.anfis_eval(*self._net(), x))

    def stream(self) -> AnfisStream:
        """A streaming evaluator (:class:`AnfisStream`)."""
        return AnfisStream(self)

    def summary(self) -> str:
        chk = "n/a" if self.rmse_check is None else f"{self.rmse_check:.6g}"
        trn = "n/a" if self.rmse_train is None else f"{self.rmse_train:.6g}"
        lines = [
            f"ANFIS ({'first' if self.order == 1 else 'zero'}-order Sugeno): {self.n_inputs} input(s), "
            f"{', '.join(str(m.shape[0]) for m in self.mfs)} {self.mf} MFs, {self.n_rules} rules",
            f"  inputs: {', '.join(self.input_names)} -> {self.output_name}",
            f"  RMSE train {trn}, checking {chk}, kept epoch {self.best_epoch} of {self.history['rmse_train'].size} ({self.termination})",
            f"  consequent least squares: rank {self.rank} of {self.n_consequents}, cond {self.cond if self.cond is not None else float('nan'):.3g}",
        ]
        lines += ["  " + r for r in self.rules]
        return "\n".join(lines)

    def plot(self, ax: Any = None) -> Any:
        """Membership functions of each input after (and before) training (see :func:`quadid.plot.anfis_mfs`; the RMSE history: :func:`quadid.plot.anfis_history`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        return f"AnfisModel({self.n_inputs} inputs, {self.n_rules} rules, {self.mf}, rmse_train={self.rmse_train})"

    # -- persistence ------------------------------------------------------------------------
    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": _SCHEMA,
            "kind": "anfis_model",
            "mf": self.mf,
            "order": self.order,
            "mfs": [m.tolist() for m in self.mfs],
            "rule_indices": self.rule_indices.tolist(),
            "consequents": self.consequents.tolist(),
            "input_names": list(self.input_names),
            "output_name": self.output_name,
            "rmse_train": self.rmse_train,
            "rmse_check": self.rmse_check,
            "best_epoch": self.best_epoch,
            "history": {
                k: [None if not math.isfinite(v) else float(v) for v in self.history[k]]
                for k in ("rmse_train", "rmse_check", "step")
            },
            "termination": self.termination,
            "rank": self.rank,
            "n_consequents": self.n_consequents,
            "cond": self.cond,
            "info": dict(self.info),
        }

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "AnfisModel":
        if not isinstance(d, dict) or d.get("kind") != "anfis_model":
            raise InvalidParameterError("d: expected the dict of an anfis_model (kind 'anfis_model')")
        if d.get("schema") != _SCHEMA:
            raise InvalidParameterError(f"d: schema {d.get('schema')!r} is not {_SCHEMA!r}")
        keys = ("mf", "mfs", "rule_indices", "consequents")
        if any(k not in d for k in keys):
            raise InvalidParameterError(f"d: an anfis_model needs the keys {keys}")
        try:
            ri = np.asarray(d["rule_indices"], dtype=np.int64)
        except (TypeError, ValueError, OverflowError):
            raise ShapeError("rule_indices: expected an integer array (R, n_inputs)") from None
        return cls(
            d["mf"],
            d["mfs"],
            ri,
            d["consequents"],
            order=d.get("order", 1),
            input_names=d.get("input_names"),
            output_name=d.get("output_name", "y"),
            rmse_train=d.get("rmse_train"),
            rmse_check=d.get("rmse_check"),
            best_epoch=d.get("best_epoch", 0),
            history=d.get("history"),
            termination=d.get("termination", "epochs"),
            rank=d.get("rank", 0),
            n_consequents=d.get("n_consequents", 0),
            cond=d.get("cond"),
            info=d.get("info"),
        )


def _mfs_arg(mfs: Any, n: int) -> List[int]:
    if isinstance(mfs, (list, tuple, np.ndarray)):
        vals = [nonneg_int(v, "mfs") for v in mfs]
        if len(vals) != n:
            raise ShapeError(f"mfs: one MF count per input ({n}) expected, got {len(vals)}")
    else:
        vals = [nonneg_int(mfs, "mfs")] * n
    for v in vals:
        if v == 0:
            raise InvalidParameterError("mfs: at least one MF per input")
        _limit("mfs", v, 64)
    return vals


def _check_pair(check: Any, n: int) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    if check is None:
        return None
    if not isinstance(check, (tuple, list)) or len(check) != 2:
        raise InvalidParameterError("check: expected a pair (X_check, y_check)")
    xc = _matrix(check[0], "check X", n)
    yc = _vector(check[1], "check y", xc.shape[0])
    if xc.shape[0] == 0:
        raise TooShortError("check X: the checking set needs at least one sample")
    return xc, yc


def fit(
    X: Any,
    y: Any,
    *,
    mfs: Union[int, Sequence[int]] = 2,
    mf: str = "gaussian",
    init: str = "grid",
    order: int = 1,
    epochs: int = 100,
    check: Optional[Tuple[Any, Any]] = None,
    step: float = 0.01,
    goal: float = 0.0,
    grow: float = 1.1,
    shrink: float = 0.9,
    radius: float = 0.5,
    clusters: int = 4,
    exponent: float = 2.0,
    fcm_iter: int = 100,
    fcm_tol: float = 1e-5,
    seed: int = 0,
    input_names: Optional[Sequence[str]] = None,
    output_name: str = "y",
) -> AnfisModel:
    """Trains a Takagi-Sugeno network on the rows of ``X`` (N, n) and targets ``y`` (N,).

    ``init``: ``"grid"`` (``mfs`` MFs per input, an int or one per input, every combination a
    rule; neighbours cross at 0.5), ``"subtractive"`` (cluster ``radius`` as a fraction of each
    variable's range, as MATLAB's ``genfis2``) or ``"fcm"`` (``clusters`` fuzzy c-means
    clusters with ``exponent``, at most ``fcm_iter`` iterations to relative tolerance
    ``fcm_tol``, random start from ``seed``, as ``genfis3``); the clustering initialisations give
    Gaussian MFs. ``order`` 1 (linear) or 0 (constant) consequents. Hybrid learning for
    ``epochs`` epochs from step size ``step`` (see the module docstring), stopping early at
    training RMSE ``goal``; with ``check = (X_check, y_check)`` the epoch of lowest checking
    RMSE is kept. More than 1024 rules (or 2000 consequent parameters) are refused before
    anything is built. ``seed`` is echoed in ``model.info``.
    """
    x = _matrix(X, "X")
    n = x.shape[1]
    yv = _vector(y, "y", x.shape[0])
    kind = _kind(mf)
    if not isinstance(init, str) or init not in INITS:
        raise InvalidParameterError(f"init = {init!r}: must be one of {INITS}")
    o = _order(order)
    ep = nonneg_int(epochs, "epochs")
    if ep == 0:
        raise InvalidParameterError("epochs = 0: must be >= 1")
    _limit("epochs", ep, MAX_EPOCHS)
    st = positive(step, "step")
    gl = _real(goal, "goal")
    if gl < 0:
        raise InvalidParameterError(f"goal = {goal!r}: must be >= 0")
    gr = _real(grow, "grow")
    sh = _real(shrink, "shrink")
    chk = _check_pair(check, n)
    sd = _seed(seed)
    m_counts = _mfs_arg(mfs, n) if init == "grid" else [1] * n
    rad = _real(radius, "radius")
    ncl = nonneg_int(clusters, "clusters")
    _limit("clusters", ncl, 1024)
    ex = _real(exponent, "exponent")
    fi = nonneg_int(fcm_iter, "fcm_iter")
    ft = _real(fcm_tol, "fcm_tol")
    base = _core.anfis_init(x, yv, init, kind, m_counts, o, rad, ncl, ex, fi, ft, sd)
    d = _core.anfis_train(
        x,
        yv,
        None if chk is None else chk[0],
        None if chk is None else chk[1],
        base["kind"],
        base["mfs"],
        base["rules"],
        o,
        ep,
        gl,
        st,
        gr,
        sh,
    )
    info: Dict[str, Any] = {
        "init": init,
        "seed": sd,
        "epochs": ep,
        "step": st,
        "goal": gl,
        "grow": gr,
        "shrink": sh,
        "n_train": int(x.shape[0]),
    }
    if init == "subtractive":
        info["radius"] = rad
    if init == "fcm":
        info.update(clusters=ncl, exponent=ex, fcm_iterations=int(base["iterations"]), fcm_converged=bool(base["converged"]))
    if chk is not None:
        info["n_check"] = int(chk[0].shape[0])
    model = _from_core(
        d, input_names=_names(input_names, n, "input_names", [f"x{i + 1}" for i in range(n)]), output_name=output_name, info=info
    )
    model.info["first_consequents"] = np.asarray(d["first_consequents"]).tolist()
    # The premises before the first epoch, kept so that the training's effect on the membership
    # functions can be shown (quadid.plot.anfis_mfs draws them dashed beside the trained ones).
    model.info["initial_mfs"] = [np.asarray(m, dtype=float).tolist() for m in base["mfs"]]
    return model


def _from_core(d: Dict[str, Any], input_names: List[str], output_name: str, info: Dict[str, Any]) -> AnfisModel:
    rc = float(d["rmse_check"])
    return AnfisModel(
        d["kind"],
        list(d["mfs"]),
        np.asarray(d["rules"], dtype=np.int64),
        d["consequents"],
        order=int(d["order"]),
        input_names=input_names,
        output_name=output_name,
        rmse_train=float(d["rmse_train"]),
        rmse_check=None if math.isnan(rc) else rc,
        best_epoch=int(d["best_epoch"]),
        history={"rmse_train": d["history_train"], "rmse_check": d["history_check"], "step": d["history_step"]},
        termination=str(d["termination"]),
        rank=int(d["rank"]),
        n_consequents=int(d["n_consequents"]),
        cond=float(d["cond"]),
        info=info,
    )


# -- NARX ---------------------------------------------------------------------------------------


def _lags(value: Any, name: str, allow_zero: bool) -> List[int]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, range, np.ndarray)):
        raise InvalidParameterError(f"{name} = {value!r}: expected a list of lags")
    out = []
    for v in value:
        lag = nonneg_int(v, name)
        if lag == 0 and not allow_zero:
            raise InvalidParameterError(f"{name}: output lags must be >= 1 (got 0)")
        _limit(name, lag, MAX_LAG)
        out.append(lag)
    if len(set(out)) != len(out):
        raise InvalidParameterError(f"{name}: lags must be distinct, got {out}")
    return out


def _u_lags(value: Any, nu: int) -> List[List[int]]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, range, np.ndarray)):
        raise InvalidParameterError(f"u_lags = {value!r}: expected one list of lags per input (or one list for every input)")
    items = list(value)
    if items and all(isinstance(v, (list, tuple, range, np.ndarray)) for v in items):
        if len(items) != nu:
            raise ShapeError(f"u_lags: one list of lags per input ({nu}) expected, got {len(items)}")
        return [_lags(v, f"u_lags[{i}]", True) for i, v in enumerate(items)]
    flat = _lags(items, "u_lags", True)
    return [list(flat) for _ in range(nu)]


def _check_data(data: Any, name: str) -> IdData:
    if not isinstance(data, IdData):
        raise InvalidParameterError(f"{name} must be a quadid.IdData, got {type(data).__name__}")
    for what, arrays in (("y", data._y), ("u", data._u)):
        for a in arrays:
            _magnitude(a, f"{name}.{what}")
    return data


def _regressors(data: IdData, y_lags: List[int], u_lags: List[List[int]], t0: int) -> Tuple[np.ndarray, np.ndarray]:
    xs, ys = [], []
    for y, u in zip(data._y, data._u):
        n = y.shape[0]
        if n <= t0:
            continue
        cols = [y[t0 - lag : n - lag] for lag in y_lags]
        for i, ls in enumerate(u_lags):
            cols += [u[t0 - lag : n - lag, i] for lag in ls]
        xs.append(np.column_stack(cols))
        ys.append(y[t0:])
    if not xs:
        raise TooShortError(f"no experiment is longer than the largest lag t0 = {t0}")
    return np.ascontiguousarray(np.vstack(xs)), np.concatenate(ys)


def _regressor_names(data: IdData, y_lags: List[int], u_lags: List[List[int]]) -> List[str]:
    yn = data.output_names[0]
    names = [f"{yn}(k-{lag})" for lag in y_lags]
    for i, ls in enumerate(u_lags):
        names += [f"{data.input_names[i]}(k-{lag})" if lag else f"{data.input_names[i]}(k)" for lag in ls]
    return names


class NarxModel:
    """A NARX network ``y(t) = F(y(t - l) for l in y_lags, u_i(t - l) for l in u_lags[i])``.

    ``network`` is the :class:`AnfisModel` ``F``; ``y_lags``, ``u_lags``, ``t0`` (the first
    regressor row, ``max(lags)``), ``ts``, ``input_names`` (the data's inputs), ``output_name``.
    :meth:`predict` gives one-step (``horizon=1``), k-step or free-run (``horizon=None``)
    predictions; :func:`quadid.compare` accepts the model and labels the fit like an ARX
    model's.
    """

    def __init__(
        self,
        network: AnfisModel,
        y_lags: Sequence[int],
        u_lags: Sequence[Sequence[int]],
        ts: float,
        *,
        input_names: Optional[Sequence[str]] = None,
        output_name: str = "y",
    ) -> None:
        if not isinstance(network, AnfisModel):
            raise InvalidParameterError(f"network must be an AnfisModel, got {type(network).__name__}")
        self.network = network
        self.y_lags = _lags(y_lags, "y_lags", False)
        if isinstance(u_lags, (str, bytes)) or not isinstance(u_lags, (list, tuple)) or not u_lags:
            raise InvalidParameterError("u_lags: expected one list of lags per input")
        self.u_lags = [_lags(v, f"u_lags[{i}]", True) for i, v in enumerate(u_lags)]
        n = len(self.y_lags) + sum(len(v) for v in self.u_lags)
        if n != network.n_inputs:
            raise ShapeError(f"the lags give {n} regressors, the network has {network.n_inputs} inputs")
        self.ts = positive(ts, "ts")
        nu = len(self.u_lags)
        self.input_names = _names(input_names, nu, "input_names", [f"u{i}" for i in range(nu)])
        if not isinstance(output_name, str) or not output_name:
            raise InvalidParameterError(f"output_name = {output_name!r}: must be a non-empty string")
        self.output_name = output_name
        self.t0 = max(self.y_lags + [lag for v in self.u_lags for lag in v] + [1])

    @property
    def n_inputs(self) -> int:
        return len(self.u_lags)

    @property
    def rmse_train(self) -> Optional[float]:
        return self.network.rmse_train

    @property
    def rmse_check(self) -> Optional[float]:
        return self.network.rmse_check

    def _data(self, data: Any) -> IdData:
        d = _check_data(data, "data")
        if d.n_inputs != self.n_inputs:
            raise ShapeError(f"the model has {self.n_inputs} input(s), the data {d.n_inputs}")
        if not same_ts(d.ts, self.ts):
            raise ShapeError(f"sample times differ: the model has ts = {self.ts:g} s, the data ts = {d.ts:g} s")
        return d

    def simulate(self, data: IdData) -> Union[np.ndarray, List[np.ndarray]]:
        """Free-run simulation per experiment: the first ``t0`` samples are the measured output
        (initial conditions), then each output is fed back."""
        d = self._data(data)
        out = []
        for y, u in zip(d._y, d._u):
            if y.shape[0] <= self.t0:
                raise TooShortError(f"an experiment has {y.shape[0]} samples; the model needs more than t0 = {self.t0}")
            out.append(
                np.asarray(
                    _core.anfis_narx_simulate(
                        *self.network._net(), self.y_lags, self.u_lags, y, np.ascontiguousarray(u.T), self.t0
                    )
                )
            )
        return out[0] if len(out) == 1 else out

    def predict(self, data: IdData, horizon: Optional[int] = 1) -> Union[np.ndarray, List[np.ndarray]]:
        """``horizon``-step predictions per experiment (``None``: free-run simulation). The
        first ``t0`` samples are the measured output."""
        if horizon is None:
            return self.simulate(data)
        h = nonneg_int(horizon, "horizon")
        if h == 0:
            raise InvalidParameterError("horizon = 0: must be >= 1 (None for simulation)")
        _limit("horizon", h, MAX_HORIZON)
        d = self._data(data)
        out = []
        for y, u in zip(d._y, d._u):
            n = y.shape[0]
            if n <= self.t0:
                raise TooShortError(f"an experiment has {n} samples; the model needs more than t0 = {self.t0}")
            # level[j][t]: prediction of y(t) from data up to t - j (level 0 = measured).
            levels = [y]
            for j in range(1, h + 1):
                cols = []
                for lag in self.y_lags:
                    src = levels[max(j - lag, 0)]
                    cols.append(src[self.t0 - lag : n - lag])
                for i, ls in enumerate(self.u_lags):
                    cols += [u[self.t0 - lag : n - lag, i] for lag in ls]
                p = y.copy()
                p[self.t0 :] = self.network.predict(np.column_stack(cols))
                levels.append(p)
            out.append(levels[h])
        return out[0] if len(out) == 1 else out

    def compare_with(self, data: IdData, horizon: Optional[int] = None) -> Any:
        """Fit % as :func:`quadid.compare` gives it (one :class:`~quadid.CompareResult` per
        experiment): simulation for ``horizon=None``, else ``horizon``-step prediction."""
        from .ident import CompareResult, _rms

        d = self._data(data)
        preds = self.predict(d, horizon=horizon)
        preds = preds if isinstance(preds, list) else [preds]
        t0 = self.t0
        fits = []
        for y, p in zip(d._y, preds):
            fit_ = float(_core.fit_percent(y, np.ascontiguousarray(p), t0))
            fits.append(CompareResult(fit_, _rms(y[t0:] - p[t0:]), len(y) - t0, None if horizon is None else int(horizon)))
        return fits[0] if len(fits) == 1 else fits

    def summary(self) -> str:
        return f"NARX ANFIS, t0 = {self.t0}, ts = {self.ts:g} s\n" + self.network.summary()

    def plot(self, ax: Any = None) -> Any:
        """Membership functions of the network's inputs after (and before) training (see :func:`quadid.plot.anfis_mfs`; the RMSE history: :func:`quadid.plot.anfis_history`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        return f"NarxModel(y_lags={self.y_lags}, u_lags={self.u_lags}, rules={self.network.n_rules})"

    def to_dict(self) -> Dict[str, Any]:
        d = self.network.to_dict()
        d["narx"] = {
            "y_lags": self.y_lags,
            "u_lags": self.u_lags,
            "ts": self.ts,
            "input_names": list(self.input_names),
            "output_name": self.output_name,
        }
        return d

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "NarxModel":
        net = AnfisModel.from_dict(d)
        nx = d.get("narx")
        if not isinstance(nx, dict) or any(k not in nx for k in ("y_lags", "u_lags", "ts")):
            raise InvalidParameterError("d['narx']: expected y_lags, u_lags and ts")
        return cls(
            net, nx["y_lags"], nx["u_lags"], nx["ts"], input_names=nx.get("input_names"), output_name=nx.get("output_name", "y")
        )


def from_dict(d: Dict[str, Any]) -> Union[AnfisModel, NarxModel]:
    """Rebuilds an :class:`AnfisModel` or (with a ``narx`` entry) a :class:`NarxModel`."""
    if isinstance(d, dict) and d.get("narx") is not None:
        return NarxModel.from_dict(d)
    return AnfisModel.from_dict(d)


def narx(
    data: IdData,
    y_lags: Sequence[int] = (1, 2),
    u_lags: Any = ((1,),),
    *,
    check: Optional[IdData] = None,
    **kwargs: Any,
) -> NarxModel:
    """A NARX ANFIS model from ``data``: regressors ``y(t - l)`` for ``l`` in ``y_lags`` and
    ``u_i(t - l)`` for ``l`` in ``u_lags[i]`` (one list per input, or one list for every input),
    rows ``t >= t0 = max(lags)`` of every experiment. ``check`` (an :class:`~quadid.IdData`)
    is the checking set. Other keywords go to :func:`fit`."""
    d = _check_data(data, "data")
    yl = _lags(y_lags, "y_lags", False)
    ul = _u_lags(u_lags, d.n_inputs)
    if not yl and not any(ul):
        raise InvalidParameterError("y_lags and u_lags are empty: the model needs at least one regressor")
    t0 = max(yl + [lag for v in ul for lag in v] + [1])
    x, y = _regressors(d, yl, ul, t0)
    chk = None
    if check is not None:
        c = _check_data(check, "check")
        if c.n_inputs != d.n_inputs:
            raise ShapeError(f"check has {c.n_inputs} input(s), data {d.n_inputs}")
        chk = _regressors(c, yl, ul, t0)
    for bad in ("check", "input_names", "output_name"):
        if bad in kwargs:
            raise InvalidParameterError(f"{bad}: set by narx itself")
    net = fit(x, y, check=chk, input_names=_regressor_names(d, yl, ul), output_name=d.output_names[0], **kwargs)
    return NarxModel(net, yl, ul, d.ts, input_names=list(d.input_names), output_name=d.output_names[0])


# -- input selection ----------------------------------------------------------------------------


class Selection:
    """The result of :func:`select_inputs`: ``selected`` (regressor names, in the order they
    were chosen), ``y_lags`` / ``u_lags`` (the selected structure, ready for :func:`narx`),
    ``table`` (one dict per tried set: ``stage``, ``inputs``, ``rmse_train``, ``rmse_check``),
    ``candidates`` (every candidate name), ``method``."""

    def __init__(self, d: Dict[str, Any], names: List[str], cand: List[Tuple[str, int, int]], nu: int, method: str) -> None:
        self.method = method
        self.candidates = list(names)
        sel = [int(i) for i in d["selected"]]
        self.selected = [names[i] for i in sel]
        self.y_lags = sorted(cand[i][2] for i in sel if cand[i][0] == "y")
        self.u_lags = [sorted(cand[i][2] for i in sel if cand[i][0] == "u" and cand[i][1] == j) for j in range(nu)]
        self.table: List[Dict[str, Any]] = [
            {"stage": int(s), "inputs": [names[i] for i in ins], "rmse_train": float(a), "rmse_check": float(b)}
            for s, ins, a, b in zip(d["stage"], d["inputs"], d["rmse_train"], d["rmse_check"])
        ]

    def summary(self) -> str:
        lines = [f"Input selection ({self.method}): {len(self.table)} sets tried, selected {', '.join(self.selected)}"]
        for row in sorted(self.table, key=lambda r: (r["stage"], r["rmse_check"])):
            lines.append(
                f"  stage {row['stage']}: {', '.join(row['inputs']):<40s} train {row['rmse_train']:.6g}  check {row['rmse_check']:.6g}"
            )
        return "\n".join(lines)

    def plot(self, ax: Any = None) -> Any:
        """Checking RMSE of every tried input set by stage, the selected set marked (see :func:`quadid.plot.selection`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        """Plain JSON: the search, its choice and every tried set."""
        return {
            "schema": _SCHEMA,
            "kind": "anfis_selection",
            "method": self.method,
            "selected": list(self.selected),
            "y_lags": list(self.y_lags),
            "u_lags": [list(v) for v in self.u_lags],
            "candidates": list(self.candidates),
            "sets_tried": len(self.table),
            "table": [dict(r) for r in self.table],
        }

    def __repr__(self) -> str:
        return f"Selection({self.method}: {self.selected})"


def select_inputs(
    data: IdData,
    y_lags: Iterable[int] = range(1, 5),
    u_lags: Any = range(1, 7),
    *,
    method: str = "sfs",
    max_inputs: int = 3,
    check: Optional[IdData] = None,
    mfs: int = 2,
    mf: str = "gaussian",
    order: int = 1,
    epochs: int = 2,
    step: float = 0.01,
    fraction: float = 0.7,
) -> Selection:
    """Chooses NARX regressors among the candidates ``y(k - l)``, ``l`` in ``y_lags``, and
    ``u_i(k - l)``, ``l`` in ``u_lags`` (Jang 1996, the thesis' search): every candidate set is
    trained for ``epochs`` epochs (grid of ``mfs`` MFs per input) and ranked by its checking RMSE.
    ``method="sfs"`` adds the best candidate stage by stage up to ``max_inputs``;
    ``"exhaustive"`` tries every set of ``max_inputs`` candidates. The checking set is
    ``check``, or without it the last ``1 - fraction`` of ``data`` (:meth:`IdData.split`). All
    candidate sets use the same rows (``t0`` = the largest candidate lag). Trainings run in
    parallel in the core."""
    d = _check_data(data, "data")
    yl = _lags(list(y_lags) if isinstance(y_lags, range) else y_lags, "y_lags", False)
    ul = _u_lags(list(u_lags) if isinstance(u_lags, range) else u_lags, d.n_inputs)
    if not isinstance(method, str) or method not in ("sfs", "exhaustive"):
        raise InvalidParameterError(f"method = {method!r}: must be 'sfs' or 'exhaustive'")
    mi = nonneg_int(max_inputs, "max_inputs")
    m = nonneg_int(mfs, "mfs")
    if m == 0:
        raise InvalidParameterError("mfs = 0: at least one MF per input")
    _limit("mfs", m, 64)
    kind = _kind(mf)
    o = _order(order)
    ep = nonneg_int(epochs, "epochs")
    if ep == 0:
        raise InvalidParameterError("epochs = 0: must be >= 1")
    _limit("epochs", ep, 10_000)
    st = positive(step, "step")
    if check is None:
        fr = positive(fraction, "fraction")
        if not fr < 1.0:
            raise InvalidParameterError(f"fraction = {fraction!r}: must be in (0, 1)")
        est, chk = d.split(fr)
    else:
        est, chk = d, _check_data(check, "check")
        if chk.n_inputs != d.n_inputs:
            raise ShapeError(f"check has {chk.n_inputs} input(s), data {d.n_inputs}")
    cand: List[Tuple[str, int, int]] = [("y", 0, lag) for lag in yl] + [("u", i, lag) for i, ls in enumerate(ul) for lag in ls]
    if not cand:
        raise InvalidParameterError("y_lags and u_lags are empty: there is no candidate")
    if mi == 0 or mi > len(cand):
        raise InvalidParameterError(f"max_inputs = {max_inputs!r}: must be in 1..{len(cand)} (the number of candidates)")
    t0 = max([c[2] for c in cand] + [1])
    x, y = _regressors(est, yl, ul, t0)
    xc, yc = _regressors(chk, yl, ul, t0)
    names = _regressor_names(d, yl, ul)
    res = _core.anfis_select(x, y, xc, yc, method, mi, m, kind, o, ep, st)
    return Selection(res, names, cand, d.n_inputs, method)


def _combinations(n: int, k: int) -> List[Tuple[int, ...]]:
    """Sets an exhaustive search tries (documentation helper for tests and callers)."""
    return list(itertools.combinations(range(n), k))
