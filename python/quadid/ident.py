"""Black-box identification: ARX and IV estimation, structure sweeps, validation.

The numbers are computed by the Rust core (``quadid._core``); this module composes them into
result objects in the style of statsmodels / python-control and MATLAB's idpoly conventions
(see DESIGN.md): ``m.a = [1, a1..a_na]``, ``m.b`` with ``nk`` leading zeros, ``m.params``
without the leading 1 and the delay zeros.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._arrays import as_float_array, nonneg_int, positive
from .data import IdData
from .errors import (
    IllConditionedWarning,
    InvalidParameterError,
    ShapeError,
    UnstableModelWarning,
)

IntOrSeq = Union[int, Sequence[int]]

#: Condition number of the column-scaled regressor above which summaries warn.
COND_WARN = 1e5


def _per_input(value: IntOrSeq, nu: int, name: str) -> List[int]:
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        vals = [int(value)] * nu
    elif isinstance(value, (list, tuple, np.ndarray)):
        vals = [nonneg_int(v, name) for v in value]
        if len(vals) != nu:
            raise ShapeError(f"{name}: one value per input expected ({nu}), got {len(vals)}")
    else:
        vals = [nonneg_int(value, name)] * nu
    for v in vals:
        nonneg_int(v, name)
    return vals


def _check_data(data: Any, name: str = "data") -> IdData:
    if not isinstance(data, IdData):
        raise InvalidParameterError(f"{name} must be a quadid.IdData, got {type(data).__name__}")
    return data


class PolyModel:
    """A discrete polynomial model ``A(q) y(t) = sum_i B_i(q) u_i(t) + e(t)``.

    Attributes
    ----------
    a : ndarray, ``[1, a1, ..., a_na]``
    b : ndarray (nu, nk + nb) for MISO or (nk + nb,) for SISO: ``nk`` zeros, then the coefficients
    params, param_names : estimated parameters ``[a1..a_na, b...]`` and their names
    cov, std : parameter covariance ``sigma2 (X'X)^-1`` and standard deviations
    noise_variance : ``V = RSS / N`` (maximum-likelihood innovation variance)
    aic, fpe : ``N ln V + 2 d + N (ln 2 pi + 1)`` and ``V (1 + d/N) / (1 - d/N)``
    n_obs : number of regressor rows N; ts : sample time
    method : "arx" or "iv"; solver : "cholesky", "qr" or "lu"; cond : condition number of the
    column-scaled regressor (or instrument matrix)
    """

    def __init__(
        self,
        a: Union[Sequence[float], np.ndarray],
        b: Union[Sequence[Sequence[float]], np.ndarray],
        ts: float,
        *,
        na: int,
        nb: Sequence[int],
        nk: Sequence[int],
        params: Union[None, Sequence[float], np.ndarray] = None,
        cov: Optional[Any] = None,
        noise_variance: float = float("nan"),
        n_obs: int = 0,
        aic: float = float("nan"),
        fpe: float = float("nan"),
        method: str = "arx",
        solver: str = "",
        cond: float = float("nan"),
        input_names: Optional[Sequence[str]] = None,
        output_name: str = "y",
        info: Optional[Dict[str, Any]] = None,
    ) -> None:
        self.ts = positive(ts, "ts")
        self.a = as_float_array(a, "a", ndim=1)
        if self.a.size == 0 or self.a[0] != 1.0:
            raise InvalidParameterError("a must be monic: [1, a1, ..., a_na]")
        b2 = as_float_array(b, "b")
        if b2.ndim == 1:
            b2 = b2[None, :]
        self._b = b2
        self.na = int(na)
        self._nb = [int(v) for v in nb]
        self._nk = [int(v) for v in nk]
        if len(self._nb) != b2.shape[0] or len(self._nk) != b2.shape[0]:
            raise ShapeError("nb and nk need one entry per row of b")
        if self.na != len(self.a) - 1:
            raise ShapeError(f"na = {na} but a has {len(self.a) - 1} coefficients after the 1")
        self.params = np.asarray(params, dtype=float) if params is not None else self._params_from_polys()
        d = self.params.size
        self.cov = np.asarray(cov, dtype=float) if cov is not None else np.full((d, d), np.nan)
        self.noise_variance = float(noise_variance)
        self.n_obs = int(n_obs)
        self.aic = float(aic)
        self.fpe = float(fpe)
        self.method = method
        self.solver = solver
        self.cond = float(cond)
        self.input_names = list(input_names) if input_names is not None else [f"u{i}" for i in range(b2.shape[0])]
        self.output_name = output_name
        self.info: Dict[str, Any] = dict(info or {})

    # -- structure ------------------------------------------------------------------------
    @property
    def n_inputs(self) -> int:
        return self._b.shape[0]

    @property
    def nb(self) -> Union[int, Tuple[int, ...]]:
        return self._nb[0] if self.n_inputs == 1 else tuple(self._nb)

    @property
    def nk(self) -> Union[int, Tuple[int, ...]]:
        return self._nk[0] if self.n_inputs == 1 else tuple(self._nk)

    @property
    def b(self) -> np.ndarray:
        return self._b[0].copy() if self.n_inputs == 1 else self._b.copy()

    @property
    def t0(self) -> int:
        """First sample with a full set of past values, ``max(na, nk + nb - 1)``."""
        t0 = self.na
        for nb, nk in zip(self._nb, self._nk):
            if nb > 0:
                t0 = max(t0, nk + nb - 1)
        return t0

    @property
    def param_names(self) -> List[str]:
        names = [f"a{i}" for i in range(1, self.na + 1)]
        for i, (nb, nk) in enumerate(zip(self._nb, self._nk)):
            suffix = "" if self.n_inputs == 1 else f"[{self.input_names[i]}]"
            names += [f"b{l}{suffix}" for l in range(nk, nk + nb)]
        return names

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def _params_from_polys(self) -> np.ndarray:
        p = list(self.a[1:])
        for row, nb, nk in zip(self._b, self._nb, self._nk):
            p += list(row[nk : nk + nb])
        return np.asarray(p, dtype=float)

    # -- dynamics -------------------------------------------------------------------------
    def poles(self) -> np.ndarray:
        """Roots of ``z^na A(z^-1)``."""
        return np.roots(self.a) if self.na > 0 else np.array([], dtype=complex)

    def zeros(self, input: int = 0) -> np.ndarray:
        row = np.trim_zeros(self._b[input], "f")
        return np.roots(row) if row.size > 1 else np.array([], dtype=complex)

    @property
    def max_pole_radius(self) -> float:
        p = self.poles()
        return float(np.max(np.abs(p))) if p.size else 0.0

    @property
    def is_stable(self) -> bool:
        return self.max_pole_radius < 1.0

    @property
    def dc_gain(self) -> Union[float, np.ndarray]:
        """Steady-state gain ``B(1) / A(1)`` per input."""
        g = self._b.sum(axis=1) / self.a.sum()
        return float(g[0]) if self.n_inputs == 1 else g

    def _u_channels(self, u: Any) -> np.ndarray:
        u = as_float_array(u, "u")
        if u.ndim == 1:
            u = u[:, None]
        if u.ndim != 2 or u.shape[1] != self.n_inputs:
            raise ShapeError(f"u: expected shape (N, {self.n_inputs}), got {u.shape}")
        return np.ascontiguousarray(u.T)

    def simulate(self, u: Any, y0: Optional[Any] = None) -> np.ndarray:
        """Noise-free response to ``u`` (N,) or (N, nu). ``y0`` gives the first outputs
        (initial conditions); past values before sample 0 are zero. An unstable model that
        diverges raises :class:`~quadid.errors.UnstableSimulationError`."""
        uc = self._u_channels(u)
        init = np.zeros(0) if y0 is None else as_float_array(y0, "y0", ndim=1)
        return _core.simulate(self.a[1:].copy(), [r.copy() for r in self._b], uc, init)

    def predict(self, data: IdData, horizon: Optional[int] = 1) -> Union[np.ndarray, List[np.ndarray]]:
        """``horizon``-step-ahead prediction (``None``: simulation) of every experiment; the first
        ``t0`` samples are the measured outputs. One array per experiment (a single array for
        single-experiment data)."""
        data = _check_data(data)
        self._check_compatible(data)
        h = None if horizon is None else nonneg_int(horizon, "horizon")
        if h == 0:
            raise InvalidParameterError("horizon = 0: must be >= 1 or None (simulation)")
        ys, us = data._channels()
        out = [_core.predict(self.a[1:].copy(), [r.copy() for r in self._b], y, u, h) for y, u in zip(ys, us)]
        return out[0] if len(out) == 1 else out

    def residuals(self, data: IdData) -> Union[np.ndarray, List[np.ndarray]]:
        """One-step prediction errors ``y(t) - yhat(t|t-1)`` for ``t >= t0`` of every experiment."""
        data = _check_data(data)
        preds = self.predict(data, horizon=1)
        preds = preds if isinstance(preds, list) else [preds]
        t0 = self.t0
        out = [y[t0:] - p[t0:] for y, p in zip(data._y, preds)]
        return out[0] if len(out) == 1 else out

    def _check_compatible(self, data: IdData) -> None:
        if data.n_inputs != self.n_inputs:
            raise ShapeError(f"the model has {self.n_inputs} input(s), the data {data.n_inputs}")

    # -- reporting ------------------------------------------------------------------------
    @property
    def warnings(self) -> List[str]:
        w = []
        if math.isfinite(self.cond) and self.cond > COND_WARN:
            w.append(
                f"the scaled regressor is ill-conditioned (condition number {self.cond:.3g}); parameters may be poorly determined"
            )
        if self.solver == "qr" and self.method == "arx":
            w.append("the normal equations were too ill-conditioned; the estimate was computed by Householder QR")
        if not self.is_stable:
            w.append(f"the model is unstable (largest pole radius {self.max_pole_radius:.4f})")
        d = self.params.size
        if self.n_obs and self.n_obs < 10 * d:
            w.append(f"only {self.n_obs} observations for {d} parameters")
        return w

    def summary(self) -> str:
        """statsmodels-like table of the estimate."""
        lines = []
        title = f"{self.method.upper()} model  na={self.na} nb={self.nb} nk={self.nk}"
        lines.append(title)
        lines.append("=" * 72)
        lines.append(f"{'output':<18}{self.output_name:<18}{'ts [s]':<18}{self.ts:<.6g}")
        lines.append(f"{'observations N':<18}{self.n_obs:<18}{'parameters d':<18}{self.params.size}")
        lines.append(f"{'noise var V':<18}{self.noise_variance:<18.6g}{'AIC':<18}{self.aic:<.6g}")
        lines.append(f"{'FPE':<18}{self.fpe:<18.6g}{'solver':<18}{self.solver}")
        lines.append(f"{'condition':<18}{self.cond:<18.4g}{'stable':<18}{self.is_stable}")
        lines.append("-" * 72)
        lines.append(f"{'param':<14}{'estimate':>16}{'std':>16}{'t':>12}{'|t|>2':>10}")
        for name, p, s in zip(self.param_names, self.params, self.std):
            t = p / s if s > 0 else float("inf")
            lines.append(f"{name:<14}{p:>16.6g}{s:>16.4g}{t:>12.3g}{('yes' if abs(t) > 2 else 'no'):>10}")
        lines.append("=" * 72)
        for w in self.warnings:
            lines.append(f"Warning: {w}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"PolyModel(method={self.method!r}, na={self.na}, nb={self.nb}, nk={self.nk}, ts={self.ts})"

    def to_control(self):
        """A python-control discrete TransferFunction ``B(z)/A(z)`` (MISO: one column per input)."""
        import control

        L = max(len(self.a), self._b.shape[1])
        den = list(np.pad(self.a, (0, L - len(self.a))))
        nums = [list(np.pad(r, (0, L - len(r)))) for r in self._b]
        if self.n_inputs == 1:
            return control.tf(nums[0], den, self.ts)
        return control.tf([nums], [[den] * self.n_inputs], self.ts)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": "quadid/1",
            "kind": "poly_model",
            "method": self.method,
            "ts": self.ts,
            "na": self.na,
            "nb": list(self._nb),
            "nk": list(self._nk),
            "a": self.a.tolist(),
            "b": self._b.tolist(),
            "params": self.params.tolist(),
            "param_names": self.param_names,
            "cov": self.cov.tolist(),
            "noise_variance": self.noise_variance,
            "n_obs": self.n_obs,
            "aic": self.aic,
            "fpe": self.fpe,
            "solver": self.solver,
            "cond": self.cond,
            "input_names": self.input_names,
            "output_name": self.output_name,
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "PolyModel":
        def num(key: str) -> float:
            v = d.get(key)
            return float("nan") if v is None else float(v)

        return cls(
            d["a"],
            d["b"],
            d["ts"],
            na=d["na"],
            nb=d["nb"],
            nk=d["nk"],
            params=d.get("params"),
            cov=d.get("cov"),
            noise_variance=num("noise_variance"),
            n_obs=d.get("n_obs", 0),
            aic=num("aic"),
            fpe=num("fpe"),
            method=d.get("method", "arx"),
            solver=d.get("solver", ""),
            cond=num("cond"),
            input_names=d.get("input_names"),
            output_name=d.get("output_name", "y"),
            info=d.get("info"),
        )


def _build_model(fit: Dict[str, Any], data: IdData, na: int, nb: List[int], nk: List[int], method: str) -> PolyModel:
    params = np.asarray(fit["params"], dtype=float)
    a = np.concatenate([[1.0], params[:na]])
    width = max(k + n for k, n in zip(nk, nb)) if nb else 0
    b = np.zeros((len(nb), width))
    off = na
    for i, (n, k) in enumerate(zip(nb, nk)):
        b[i, k : k + n] = params[off : off + n]
        off += n
    m = PolyModel(
        a,
        b,
        data.ts,
        na=na,
        nb=nb,
        nk=nk,
        params=params,
        cov=fit["cov"],
        noise_variance=fit["noise_variance"],
        n_obs=fit["n_obs"],
        aic=fit["aic"],
        fpe=fit["fpe"],
        method=method,
        solver=fit["solver"],
        cond=fit["cond"],
        input_names=data.input_names,
        output_name=data.output_names[0],
        info={
            "excitation_checked": list(fit["excitation"]),
            "rss": fit["rss"],
            "sigma2": fit["sigma2"],
            "n_experiments": data.n_experiments,
        },
    )
    if not m.is_stable:
        warnings.warn(
            f"identified model is unstable (largest pole radius {m.max_pole_radius:.4f})", UnstableModelWarning, stacklevel=3
        )
    if m.cond > COND_WARN:
        warnings.warn(f"ill-conditioned regressor (condition number {m.cond:.3g})", IllConditionedWarning, stacklevel=3)
    return m


def arx(data: IdData, na: int, nb: IntOrSeq, nk: IntOrSeq, *, check_excitation: bool = True, solver: str = "auto") -> PolyModel:
    """Least-squares ARX estimate of ``A(q) y = B(q) u + e``.

    ``nb`` and ``nk`` are per input (an int applies to every input). The normal equations are
    built from the lag-structured Gram matrix and solved by Cholesky with one refinement step;
    when the column-scaled regressor's condition number exceeds 1e5 the fit is redone by
    Householder QR (``m.solver`` says which). A rank-deficient regressor raises
    :class:`~quadid.errors.RankDeficientError` with the rank; an input that does not excite
    ``nb`` coefficients raises :class:`~quadid.errors.ExcitationError`.
    ``solver="qr"`` forces the QR path.
    """
    data = _check_data(data)
    na = nonneg_int(na, "na")
    nbl = _per_input(nb, data.n_inputs, "nb")
    nkl = _per_input(nk, data.n_inputs, "nk")
    if solver not in ("auto", "qr"):
        raise InvalidParameterError(f"solver = {solver!r}: must be 'auto' or 'qr'")
    ys, us = data._channels()
    fit = _core.arx_fit(ys, us, na, nbl, nkl, bool(check_excitation), solver == "qr")
    return _build_model(fit, data, na, nbl, nkl, "arx")


def iv(data: IdData, na: int, nb: IntOrSeq, nk: IntOrSeq, *, iterations: int = 1) -> PolyModel:
    """Instrumental-variable estimate of the ARX structure (classic IV with model instruments).

    A first-stage ARX model of the same orders is simulated from the inputs alone (zero initial
    conditions); its lagged outputs and the lagged inputs are the instruments,
    ``theta = (Z' Phi)^-1 Z' y``. Unlike ARX this is consistent when the noise is not ``1/A``
    filtered white noise (for example white measurement noise). ``iterations > 1`` regenerates
    the instruments from the previous IV estimate. The covariance is
    ``sigma2 M^-1 Z'Z M^-T`` with ``M = Z' Phi``.
    """
    data = _check_data(data)
    na = nonneg_int(na, "na")
    nbl = _per_input(nb, data.n_inputs, "nb")
    nkl = _per_input(nk, data.n_inputs, "nk")
    it = nonneg_int(iterations, "iterations")
    ys, us = data._channels()
    fit = _core.iv_fit(ys, us, na, nbl, nkl, it)
    return _build_model(fit, data, na, nbl, nkl, "iv")


def _grid(v: Any, name: str) -> List[int]:
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        vals = [int(v)]
    else:
        try:
            vals = [nonneg_int(x, name) for x in v]
        except TypeError:
            raise InvalidParameterError(f"{name}: expected an int or an iterable of ints") from None
    for x in vals:
        nonneg_int(x, name)
    if not vals:
        raise InvalidParameterError(f"{name}: the grid is empty")
    return vals


class SweepResult:
    """Every structure of an ARX sweep with its scores.

    ``table`` is a list of dict rows ``na, nb, nk, n_params, loss, aic, fpe, val_fit, status``
    (all scored on the same regressor rows, ``t >= t0`` of the largest structure), ``best`` the
    chosen structure refitted on the estimation data, ``best_row`` its table row.
    """

    def __init__(
        self,
        table: List[Dict[str, Any]],
        best: PolyModel,
        best_index: int,
        criterion: str,
        n_obs: int,
        t0: int,
        require_stable: bool = True,
    ) -> None:
        self.require_stable = require_stable
        self._params: Optional[List[np.ndarray]] = None
        self.table = table
        self.best = best
        self.best_index = best_index
        self.best_row = table[best_index]
        self.criterion = criterion
        self.n_obs = n_obs
        self.t0 = t0

    def model(self, index: int) -> PolyModel:
        """The model of table row ``index`` as estimated in the sweep (on the common rows,
        parameters only: no covariance)."""
        if not 0 <= index < len(self.table):
            raise InvalidParameterError(f"row index {index} out of range ({len(self.table)} rows)")
        p = self._params[index] if self._params is not None else None
        if p is None or len(p) == 0:
            raise InvalidParameterError(f"row {index} was not estimated (status {self.table[index]['status']!r})")
        r = self.table[index]
        nu = self.best.n_inputs
        na, nb, nk = r["na"], [r["nb"]] * nu, [r["nk"]] * nu
        a = np.concatenate([[1.0], p[:na]])
        b = np.zeros((nu, r["nk"] + r["nb"]))
        for i in range(nu):
            b[i, r["nk"] :] = p[na + i * r["nb"] : na + (i + 1) * r["nb"]]
        return PolyModel(
            a,
            b,
            self.best.ts,
            na=na,
            nb=nb,
            nk=nk,
            params=p,
            n_obs=self.n_obs,
            aic=r["aic"] or float("nan"),
            fpe=r["fpe"] or float("nan"),
            noise_variance=r["loss"] or float("nan"),
            method="arx",
            solver="cholesky",
            input_names=self.best.input_names,
            output_name=self.best.output_name,
        )

    def top(self, k: int = 10) -> List[Dict[str, Any]]:
        """The ``k`` best rows by the sweep's criterion."""
        ok = [
            r
            for r in self.table
            if r["status"] == "ok"
            and (self.criterion != "val_fit" or r["val_fit"] is not None)
            and (not self.require_stable or (r["max_pole_radius"] is not None and r["max_pole_radius"] < 1.0))
        ]
        if self.criterion == "val_fit":
            ok.sort(key=lambda r: (-r["val_fit"], r["n_params"]))
        else:
            ok.sort(key=lambda r: (r[self.criterion], r["n_params"]))
        return ok[:k]

    def summary(self, k: int = 10) -> str:
        lines = [
            f"ARX sweep: {len(self.table)} structures, N = {self.n_obs} common rows (t >= {self.t0}), criterion {self.criterion}"
        ]
        lines.append(f"{'na':>4}{'nb':>4}{'nk':>4}{'d':>5}{'loss V':>14}{'AIC':>16}{'FPE':>14}{'val fit %':>11}")
        for r in self.top(k):
            vf = "" if r["val_fit"] is None else f"{r['val_fit']:.2f}"
            lines.append(
                f"{r['na']:>4}{r['nb']:>4}{r['nk']:>4}{r['n_params']:>5}{r['loss']:>14.6g}{r['aic']:>16.6f}{r['fpe']:>14.6g}{vf:>11}"
            )
        skipped = sum(1 for r in self.table if r["status"] != "ok")
        if skipped:
            lines.append(f"{skipped} structure(s) not ranked (rank deficient, not excited or unstable on validation)")
        return "\n".join(lines)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": "quadid/1",
            "kind": "sweep_result",
            "criterion": self.criterion,
            "n_obs": self.n_obs,
            "t0": self.t0,
            "best_index": self.best_index,
            "require_stable": self.require_stable,
            "table": self.table,
            "best": self.best.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "SweepResult":
        return cls(
            d["table"],
            PolyModel.from_dict(d["best"]),
            d["best_index"],
            d["criterion"],
            d["n_obs"],
            d["t0"],
            d.get("require_stable", True),
        )


def arx_sweep(
    est: IdData,
    val: Optional[IdData] = None,
    na: Iterable[int] = range(1, 11),
    nb: Iterable[int] = range(1, 11),
    nk: Iterable[int] = range(1, 10),
    criterion: str = "aic",
    require_stable: bool = True,
) -> SweepResult:
    """Scores every ARX structure of the grid ``na x nb x nk`` (``nb``, ``nk`` shared by all inputs).

    The Gram matrix of the largest regressor is built once; each structure is solved from its
    sub-block, so the sweep costs about one fit and never materialises the regressor. All
    structures use the same rows (``t >= max(na_max, nk_max + nb_max - 1)``) so losses and AIC
    compare. ``val`` adds the simulation fit % on validation data. ``criterion`` is ``"aic"``,
    ``"fpe"`` or ``"val_fit"``; the best structure is refitted with :func:`arx`. With
    ``require_stable`` (default) only structures whose A has every pole inside the unit circle
    can be chosen; every structure is still scored and listed with its ``max_pole_radius``.
    """
    est = _check_data(est, "est")
    if val is not None:
        val = _check_data(val, "val")
        if val.n_inputs != est.n_inputs:
            raise ShapeError(f"est has {est.n_inputs} input(s), val {val.n_inputs}")
    if criterion not in ("aic", "fpe", "val_fit"):
        raise InvalidParameterError(f"criterion = {criterion!r}: must be 'aic', 'fpe' or 'val_fit'")
    if criterion == "val_fit" and val is None:
        raise InvalidParameterError("criterion 'val_fit' needs validation data (val=...)")
    ga, gb, gk = _grid(na, "na"), _grid(nb, "nb"), _grid(nk, "nk")
    ys, us = est._channels()
    if val is not None:
        vys, vus = val._channels()
        out = _core.arx_sweep(ys, us, ga, gb, gk, vys, vus, criterion, bool(require_stable))
    else:
        out = _core.arx_sweep(ys, us, ga, gb, gk, None, None, criterion, bool(require_stable))
    table = []
    for i in range(len(out["na"])):

        def f(x: float) -> Optional[float]:
            return None if x is None or not math.isfinite(x) else float(x)

        table.append(
            {
                "na": out["na"][i],
                "nb": out["nb"][i],
                "nk": out["nk"][i],
                "n_params": out["n_params"][i],
                "loss": f(out["loss"][i]),
                "aic": f(out["aic"][i]),
                "fpe": f(out["fpe"][i]),
                "val_fit": f(out["val_fit"][i]) if out["val_fit"][i] is not None else None,
                "max_pole_radius": f(out["max_pole_radius"][i]),
                "status": out["status"][i],
            }
        )
    b = out["best"]
    row = table[b]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        best = arx(est, row["na"], row["nb"], row["nk"])
    best.info["sweep"] = {"criterion": criterion, "aic_common_rows": row["aic"], "val_fit": row["val_fit"]}
    result = SweepResult(table, best, b, criterion, out["n_obs"], out["t0"], bool(require_stable))
    result._params = [np.asarray(p, dtype=float) for p in out["params"]]
    return result


def compare(model: PolyModel, data: IdData, horizon: Optional[int] = None) -> Union[float, List[float]]:
    """Fit % ``100 (1 - |y - yhat| / |y - mean(y)|)`` over ``t >= t0``, for simulation
    (``horizon=None``) or ``horizon``-step prediction. One float per experiment (a float for
    single-experiment data)."""
    if not isinstance(model, PolyModel):
        raise InvalidParameterError(f"model must be a quadid.PolyModel, got {type(model).__name__}")
    data = _check_data(data)
    preds = model.predict(data, horizon=horizon)
    preds = preds if isinstance(preds, list) else [preds]
    t0 = model.t0
    fits = [float(_core.fit_percent(y, np.ascontiguousarray(p), t0)) for y, p in zip(data._y, preds)]
    return fits[0] if len(fits) == 1 else fits


class ResidResult:
    """Residual analysis (see DESIGN.md): correlations, bound and portmanteau tests.

    ``lags`` 0..max_lag with ``autocorr``; ``cross_lags`` -max_lag..max_lag with ``crosscorr``
    (1-D for one input, one row per input otherwise); ``bound = z / sqrt(N)``; ``white`` is the
    Ljung-Box test over lags 1..max_lag (``q_white``, ``p_white``), ``independent`` the
    portmanteau test on the cross-correlations (``q_indep``, ``p_indep``), both at
    significance ``1 - confidence``; ``n_outside_auto`` / ``n_outside_cross`` count lags
    beyond the bound.
    """

    def __init__(self, d: Dict[str, Any], residuals: Union[np.ndarray, List[np.ndarray]], nu: int) -> None:
        self.max_lag = int(d["max_lag"])
        self.n = int(d["n"])
        self.lags = np.arange(self.max_lag + 1)
        self.cross_lags = np.arange(-self.max_lag, self.max_lag + 1)
        self.autocorr = np.asarray(d["autocorr"])
        cc = np.asarray(d["crosscorr"])
        self.crosscorr = cc[0] if nu == 1 else cc
        self.bound = float(d["bound"])
        self.confidence = float(d["confidence"])
        self.q_white = float(d["q_white"])
        self.p_white = float(d["p_white"])
        self.q_indep = list(d["q_indep"])
        self.p_indep = list(d["p_indep"])
        self.n_outside_auto = int(d["n_outside_auto"])
        self.n_outside_cross = list(d["n_outside_cross"])
        self.white = bool(d["white"])
        self.independent = bool(d["independent"])
        self.residuals = residuals

    @property
    def verdict(self) -> str:
        if self.white and self.independent:
            return "residuals white and independent of the input"
        parts = []
        if not self.white:
            parts.append(f"not white (Ljung-Box p = {self.p_white:.3g})")
        if not self.independent:
            parts.append(f"correlated with the input (p = {min(self.p_indep):.3g})")
        return "residuals " + " and ".join(parts)

    def summary(self) -> str:
        return "\n".join(
            [
                f"Residual analysis: N = {self.n}, lags up to {self.max_lag}, {100 * self.confidence:g}% bound +-{self.bound:.4f}",
                f"  whiteness   Q = {self.q_white:.3f}, p = {self.p_white:.4f}, {self.n_outside_auto}/{self.max_lag} lags outside -> {'pass' if self.white else 'FAIL'}",
                f"  independence S = {', '.join(f'{q:.3f}' for q in self.q_indep)}, p = {', '.join(f'{p:.4f}' for p in self.p_indep)}, "
                f"{', '.join(str(n) for n in self.n_outside_cross)}/{2 * self.max_lag + 1} lags outside -> {'pass' if self.independent else 'FAIL'}",
            ]
        )

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": "quadid/1",
            "kind": "resid_result",
            "n": self.n,
            "max_lag": self.max_lag,
            "bound": self.bound,
            "confidence": self.confidence,
            "autocorr": self.autocorr.tolist(),
            "crosscorr": np.asarray(self.crosscorr).tolist(),
            "q_white": self.q_white,
            "p_white": self.p_white,
            "q_indep": self.q_indep,
            "p_indep": self.p_indep,
            "n_outside_auto": self.n_outside_auto,
            "n_outside_cross": self.n_outside_cross,
            "white": self.white,
            "independent": self.independent,
        }


def resid(model: PolyModel, data: IdData, max_lag: int = 25, confidence: float = 0.99) -> ResidResult:
    """Whiteness and independence tests of the one-step prediction errors on ``data``."""
    if not isinstance(model, PolyModel):
        raise InvalidParameterError(f"model must be a quadid.PolyModel, got {type(model).__name__}")
    data = _check_data(data)
    ml = nonneg_int(max_lag, "max_lag")
    conf = float(confidence)
    res = model.residuals(data)
    res_list = res if isinstance(res, list) else [res]
    t0 = model.t0
    us = [np.ascontiguousarray(u[t0:].T) for u in data._u]
    d = _core.resid([np.ascontiguousarray(e) for e in res_list], us, ml, conf)
    return ResidResult(d, res, data.n_inputs)


def prbs(nbits: int, n_samples: Optional[int] = None, clock: int = 1, amplitude: float = 1.0, state: int = 1) -> np.ndarray:
    """Maximal-length pseudo-random binary sequence of ``+-amplitude``.

    ``nbits`` 2..20 gives period ``2^nbits - 1`` register steps; every step is held for
    ``clock`` samples; ``n_samples`` defaults to one period (``(2^nbits - 1) * clock``);
    ``state`` is the non-zero start value of the register (a seed: different states give
    shifted sequences).
    """
    nb = nonneg_int(nbits, "nbits")
    ck = nonneg_int(clock, "clock")
    st = nonneg_int(state, "state")
    n = (2**nb - 1) * ck if n_samples is None else nonneg_int(n_samples, "n_samples")
    return _core.prbs(nb, ck, float(amplitude), n, st)


class PrbsDesign(dict):
    """PRBS design of THESIS eq 4.14 (a dict with attribute access)."""

    def __getattr__(self, k: str) -> Any:
        try:
            return self[k]
        except KeyError:
            raise AttributeError(k) from None


def prbs_design(tau_min: float, tau_max: float, ts: float, ratio: float = 4.0) -> PrbsDesign:
    """Designs a PRBS from the smallest and largest time constants (s), THESIS eq 4.14.

    ``0.3 / dt = 1 / (2 pi tau_min)`` gives the clock period ``dt = 0.6 pi tau_min`` (rounded to
    a whole number of samples ``clock``); the register length is the smallest ``nbits`` with
    ``(2^nbits - 1) dt >= ratio * tau_max`` (``ratio`` 3 to 5). Returns ``nbits``, ``length``,
    ``clock``, ``dt``, ``dt_exact``, ``period`` and ``period_ratio``.
    """
    return PrbsDesign(_core.prbs_design(float(tau_min), float(tau_max), float(ts), float(ratio)))


def excitation_order(u: Any, max_order: Optional[int] = None) -> int:
    """Persistent-excitation order of a signal: the largest n for which the n x n sample
    covariance of ``[u(t), ..., u(t-n+1)]`` is numerically non-singular (mean not removed),
    searched up to ``max_order`` (default ``min(N/3, 50)``)."""
    x = as_float_array(u, "u", ndim=1, min_len=1)
    mo = None if max_order is None else nonneg_int(max_order, "max_order")
    return int(_core.excitation_order(x, mo))
