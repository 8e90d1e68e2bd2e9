"""Black-box identification: ARX and IV estimation, structure sweeps, validation.

The numbers are computed by the Rust core (``quadid._core``); this module composes them into
result objects in the style of statsmodels / python-control and MATLAB's idpoly conventions
(see CONVENTIONS.md): ``m.a = [1, a1..a_na]``, ``m.b`` with ``nk`` leading zeros, ``m.params``
without the leading 1 and the delay zeros.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._arrays import as_float_array, nonneg_int, positive
from .data import TS_RTOL, IdData, same_ts
from .errors import (
    ConvergenceError,
    DataError,
    IllConditionedWarning,
    InvalidParameterError,
    QuadidWarning,
    ResourceLimitError,
    ShapeError,
    UnstableModelWarning,
    UnstableSimulationError,
)

__all__ = [
    "PolyModel",
    "SweepResult",
    "ResidResult",
    "CompareResult",
    "PrbsDesign",
    "arx",
    "iv",
    "iv4",
    "armax",
    "oe",
    "bj",
    "pem",
    "pem_sweep",
    "PemSweepResult",
    "compare_models",
    "ModelComparison",
    "MAX_COMPARE",
    "METHODS",
    "MAX_ITER",
    "MAX_PEM_SWEEP",
    "PEM_SWEEP_STATUSES",
    "arx_sweep",
    "compare",
    "resid",
    "prbs",
    "prbs_design",
    "excitation_order",
    "check_compatible",
    "COND_WARN",
    "MAX_ORDER",
    "MAX_PARAMS",
    "MAX_HORIZON",
    "MAX_SAMPLES",
    "MAX_GRID",
    "MAX_ABS",
    "TS_RTOL",
    "SWEEP_STATUSES",
]


def __dir__() -> List[str]:
    return sorted(__all__)


IntOrSeq = Union[int, Sequence[int]]

#: Condition number of the column-scaled regressor above which summaries warn.
COND_WARN = 1e5

#: Largest order or delay (``na``, each ``nb``, each ``nk``) any call accepts.
MAX_ORDER = 2000

#: Largest number of estimated parameters ``na + sum(nb)`` (the core's limit).
MAX_PARAMS = 2000

#: Largest prediction horizon and residual ``max_lag``.
MAX_HORIZON = 1_000_000

#: Largest generated signal (``prbs``) in samples.
MAX_SAMPLES = 100_000_000

#: Largest number of values in one axis of a sweep grid (the core bounds the product by 1e6).
MAX_GRID = 1_000_000

#: Estimation methods a :class:`PolyModel` records.
METHODS = ("arx", "iv", "armax", "oe", "bj", "iv4", "pem")

#: Status values of a sweep row (``SweepResult.table[i]["status"]``).
SWEEP_STATUSES = ("ok", "empty", "rank_deficient", "not_excited", "ill_conditioned", "unstable", "unstable_on_validation")


def _order(value: Any, name: str, limit: int = MAX_ORDER) -> int:
    """A non-negative integer order, delay or count, at most ``limit``."""
    v = nonneg_int(value, name)
    if v > limit:
        err = ResourceLimitError(f"{name} = {v}: at most {limit} is supported")
        err.what, err.requested, err.limit = name, v, limit
        raise err
    return v


def _per_input(value: Any, nu: int, name: str) -> List[int]:
    if isinstance(value, (list, tuple, np.ndarray)):
        if isinstance(value, np.ndarray) and value.ndim != 1:
            raise ShapeError(f"{name}: expected an int or one value per input, got an array of shape {value.shape}")
        vals = [_order(v, name) for v in value]
        if len(vals) != nu:
            raise ShapeError(f"{name}: one value per input expected ({nu}), got {len(vals)}")
        return vals
    return [_order(value, name)] * nu


#: Largest magnitude of data the identification functions accept. Sums of squares of N
#: samples reach N * MAX_ABS^2 = N * 1e300, finite for N up to about 1e8; larger data would
#: overflow to inf, so it is refused (rescale it, for example by a change of unit).
MAX_ABS = 1e150


def _check_magnitude(data: IdData, name: str = "data") -> None:
    for what, arrays in (("y", data._y), ("u", data._u)):
        peak = max(float(np.max(np.abs(a))) for a in arrays)
        if peak > MAX_ABS:
            err = DataError(
                f"{name}.{what}: values up to {peak:.3g} exceed {MAX_ABS:g} (MAX_ABS); sums of squares would overflow, rescale the data"
            )
            # The same structured fields as a ResourceLimitError, on the data error it is.
            vars(err).update(what=f"{name}.{what}", requested=peak, limit=MAX_ABS)
            raise err


def _is_default_inputs(names: Sequence[str]) -> bool:
    return list(names) == [f"u{i}" for i in range(len(names))]


def check_compatible(model: "PolyModel", data: IdData) -> None:
    """Refuses data that does not belong to ``model``: a different sample time (beyond the
    relative tolerance ``TS_RTOL``), input count, or channel names where both carry them (names
    other than the defaults ``y``, ``u0``, ``u1``, ...). Raises :class:`~quadid.errors.ShapeError`
    (a :class:`~quadid.errors.DataError`) naming both values; ``err.what``, ``err.model`` and
    ``err.data`` hold them."""

    model = _check_model(model)
    data = _check_data(data)
    _check_magnitude(data)

    def fail(cls: type, what: str, mv: Any, dv: Any, text: str) -> None:
        err = cls(text)
        err.what, err.model, err.data = what, mv, dv
        raise err

    if data.n_inputs != model.n_inputs:
        fail(
            ShapeError,
            "n_inputs",
            model.n_inputs,
            data.n_inputs,
            f"the model has {model.n_inputs} input(s), the data {data.n_inputs}",
        )
    if not same_ts(model.ts, data.ts):
        fail(
            ShapeError,
            "ts",
            model.ts,
            data.ts,
            f"sample times differ: the model has ts = {model.ts:g} s, the data ts = {data.ts:g} s "
            f"(relative tolerance {TS_RTOL:g}); resample the data or identify a model at this rate",
        )
    mo, do = model.output_name, data.output_names[0]
    if mo != "y" and do != "y" and mo != do:
        fail(ShapeError, "output_name", mo, do, f"output names differ: the model's is {mo!r}, the data's {do!r}")
    mi, di = list(model.input_names), list(data.input_names)
    if not _is_default_inputs(mi) and not _is_default_inputs(di) and mi != di:
        fail(ShapeError, "input_names", mi, di, f"input names differ: the model's are {mi}, the data's {di}")


def _check_model(model: Any) -> "PolyModel":
    if not isinstance(model, PolyModel):
        raise InvalidParameterError(f"model must be a quadid.PolyModel, got {type(model).__name__}")
    return model


def _stat(value: Any, name: str, nonneg: bool = False) -> float:
    """A statistic of a model: finite, or NaN for not known (never +-inf)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        if value is None:
            return float("nan")
        raise InvalidParameterError(f"{name} = {value!r}: must be a number (NaN or None when not known)")
    v = float(value)
    if math.isinf(v):
        raise InvalidParameterError(f"{name} = {value!r}: must be finite (NaN when not known)")
    if nonneg and v < 0:
        raise InvalidParameterError(f"{name} = {value!r}: must be >= 0")
    return v


def _check_data(data: Any, name: str = "data") -> IdData:
    if not isinstance(data, IdData):
        raise InvalidParameterError(f"{name} must be a quadid.IdData, got {type(data).__name__}")
    return data


class PolyModel:
    """A discrete polynomial model of the general form (MATLAB's idpoly)

    ``A(q) y(t) = sum_i B_i(q) / F_i(q) u_i(t) + C(q) / D(q) e(t)``;

    ARX (``C = D = F = 1``), IV and IV4 models are the special case ``A y = B u + e``. The
    deterministic transfer function of input ``i`` is ``B_i(q) / (A(q) F_i(q))``, the noise model
    ``C(q) / (A(q) D(q))``.

    Attributes
    ----------
    a : ndarray, ``[1, a1, ..., a_na]``
    b : ndarray (nu, nk + nb) for MISO or (nk + nb,) for SISO: ``nk`` zeros, then the coefficients
    c, d : ndarray, monic ``[1, c1, ..., c_nc]``, ``[1, d1, ..., d_nd]`` (``[1.0]`` when absent)
    f : ndarray (n_inputs, max(nf) + 1), each row monic ``[1, f1, ..., f_nf_i, 0, ...]``
        (rows ``[1, 0, ...]`` when absent); ``nc``, ``nd`` ints, ``nf`` a list per input
    params, param_names : estimated parameters in MATLAB's order a, b, c, d, f
        (``[a1..a_na, b (per input, lags nk..nk+nb-1), c1..c_nc, d1..d_nd, f (per input)]``) and
        their names (``a1``, ``b2`` or ``b2[input]``, ``c1``, ``d1``, ``f1`` or ``f1[input]``)
    cov, std : parameter covariance (same order) and standard deviations; ``sigma2 (X'X)^-1``
        for ARX, ``sigma2 (J'J)^-1`` at the minimum for prediction-error fits (``J`` the
        Jacobian of the prediction errors, ``sigma2 = RSS / (N - d)``)
    noise_variance : ``V = RSS / N`` (maximum-likelihood innovation variance)
    aic, fpe : ``N ln V + 2 d + N (ln 2 pi + 1)`` and ``V (1 + d/N) / (1 - d/N)``
    n_obs : number of regressor rows N; ts : sample time
    method : "arx", "iv", "armax", "oe", "bj", "iv4" or "pem"; solver : "cholesky", "qr", "lu"
    or "lm" (Levenberg-Marquardt); cond : condition number of the column-scaled regressor
    (instrument matrix, or Jacobian of the prediction errors)

    The constructor (and :meth:`from_dict`) validates everything, so no model exists in a state
    its methods cannot handle: orders and delays are integers in 0..``MAX_ORDER`` (2000) with
    ``na + sum(nb)`` in 1..``MAX_PARAMS`` (2000); ``a`` is monic and finite; ``b`` is 1-D or
    (n_inputs, width) with ``width >= nk + nb`` and zeros outside each row's lags
    ``nk..nk+nb-1``; ``params``, when given, equals the coefficients of ``a`` and ``b``; ``cov``
    is (d, d), symmetric, finite or all NaN (not known); the statistics are finite or NaN (not
    known), never infinite; ``n_obs >= 0``; ``ts`` finite and > 0. ``aic`` and ``n_obs`` are the
    model's own (its regressor rows); a model chosen by :func:`arx_sweep` also carries the
    sweep's ``aic_sweep`` and ``n_sweep`` in ``info["sweep"]`` (see CONVENTIONS.md).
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
        noise_variance: Optional[float] = float("nan"),
        n_obs: int = 0,
        aic: Optional[float] = float("nan"),
        fpe: Optional[float] = float("nan"),
        method: str = "arx",
        solver: str = "",
        cond: Optional[float] = float("nan"),
        input_names: Optional[Sequence[str]] = None,
        output_name: str = "y",
        info: Optional[Dict[str, Any]] = None,
        c: Union[None, Sequence[float], np.ndarray] = None,
        d: Union[None, Sequence[float], np.ndarray] = None,
        f: Union[None, Sequence[Sequence[float]], np.ndarray] = None,
        nf: Optional[Sequence[int]] = None,
    ) -> None:
        self.ts = positive(ts, "ts")
        self.na = _order(na, "na")
        self.a = as_float_array(a, "a", ndim=1)
        if self.a.size == 0 or self.a[0] != 1.0:
            raise InvalidParameterError("a must be monic: [1, a1, ..., a_na]")
        if self.na != len(self.a) - 1:
            raise ShapeError(f"na = {na} but a has {len(self.a) - 1} coefficients after the 1")
        for key, seq in (("nb", nb), ("nk", nk)):
            if isinstance(seq, str) or not isinstance(seq, (list, tuple, np.ndarray)):
                raise InvalidParameterError(f"{key} = {seq!r}: expected one integer per input (a list)")
        self._nb = [_order(v, "nb") for v in nb]
        self._nk = [_order(v, "nk") for v in nk]
        b2 = as_float_array(b, "b")
        if b2.ndim == 1:
            b2 = b2[None, :]
        if b2.ndim != 2 or b2.shape[0] == 0:
            raise ShapeError(f"b: expected shape (nk + nb,) or (n_inputs, nk + nb), got {as_float_array(b, 'b').shape}")
        if len(self._nb) != b2.shape[0] or len(self._nk) != b2.shape[0]:
            raise ShapeError(f"nb and nk need one entry per row of b ({b2.shape[0]}), got {len(self._nb)} and {len(self._nk)}")
        width = max(k + n for k, n in zip(self._nk, self._nb))
        if b2.shape[1] < width:
            raise ShapeError(f"b: rows need nk + nb = {width} entries, got {b2.shape[1]}")
        for i, (n, k) in enumerate(zip(self._nb, self._nk)):
            outside = np.concatenate([b2[i, :k], b2[i, k + n :]])
            if np.any(outside != 0.0):
                raise InvalidParameterError(f"b[{i}]: entries outside lags nk..nk+nb-1 = {k}..{k + n - 1} must be zero")
        self._b = b2
        self.c = self._monic(c, "c")
        self.d = self._monic(d, "d")
        self._f, self._nf = self._f_rows(f, nf, b2.shape[0])
        for i, (nbi, nfi) in enumerate(zip(self._nb, self._nf)):
            if nfi > 0 and nbi == 0:
                raise InvalidParameterError(f"nf[{i}] = {nfi}: an input with nb = 0 cannot have an F polynomial")
        npar = self.na + sum(self._nb) + self.nc + self.nd + sum(self._nf)
        if npar == 0:
            raise InvalidParameterError("na + sum(nb) + nc + nd + sum(nf) = 0: the model needs at least one parameter")
        if npar > MAX_PARAMS:
            err = ResourceLimitError(f"na + sum(nb) + nc + nd + sum(nf) = {npar}: at most {MAX_PARAMS} parameters are supported")
            err.what, err.requested, err.limit = "parameters", npar, MAX_PARAMS
            raise err
        own = self._params_from_polys()
        if params is not None:
            pv = as_float_array(params, "params", ndim=1)
            if pv.shape != own.shape or not np.array_equal(pv, own):
                raise InvalidParameterError(
                    f"params must equal the coefficients of a, b, c, d, f in that order ({own.size} values)"
                )
        self.params = own
        if cov is None:
            self.cov = np.full((npar, npar), np.nan)
        else:
            cm = as_float_array(cov, "cov", ndim=2, finite=False)
            if cm.shape != (npar, npar):
                raise ShapeError(f"cov: expected shape ({npar}, {npar}), got {cm.shape}")
            if np.isinf(cm).any() or (np.isnan(cm).any() and not np.isnan(cm).all()):
                raise InvalidParameterError("cov must be finite (or all NaN when not known)")
            if not np.allclose(cm, cm.T, rtol=1e-9, atol=0.0, equal_nan=True):
                raise InvalidParameterError("cov must be symmetric")
            self.cov = cm
        self.noise_variance = _stat(noise_variance, "noise_variance", nonneg=True)
        if isinstance(n_obs, (float, np.floating)) and math.isnan(n_obs):
            raise InvalidParameterError("n_obs = nan: must be an integer >= 0")
        self.n_obs = nonneg_int(n_obs, "n_obs")
        self.aic = _stat(aic, "aic")
        self.fpe = _stat(fpe, "fpe", nonneg=True)
        if method not in METHODS:
            raise InvalidParameterError(f"method = {method!r}: must be one of {METHODS}")
        if solver not in ("", "cholesky", "qr", "lu", "lm"):
            raise InvalidParameterError(f"solver = {solver!r}: must be '', 'cholesky', 'qr', 'lu' or 'lm'")
        self.method = method
        self.solver = solver
        self.cond = _stat(cond, "cond", nonneg=True)
        nu = b2.shape[0]
        if input_names is None:
            self.input_names = [f"u{i}" for i in range(nu)]
        else:
            if isinstance(input_names, str) or not isinstance(input_names, (list, tuple)):
                raise InvalidParameterError(f"input_names = {input_names!r}: expected a list of {nu} names")
            names = list(input_names)
            if len(names) != nu or not all(isinstance(x, str) and x for x in names):
                raise ShapeError(f"input_names: {nu} non-empty strings expected, got {names!r}")
            self.input_names = names
        if not isinstance(output_name, str) or not output_name:
            raise InvalidParameterError(f"output_name = {output_name!r}: must be a non-empty string")
        self.output_name = output_name
        if info is not None and not isinstance(info, dict):
            raise InvalidParameterError(f"info = {info!r}: must be a dict")
        self.info: Dict[str, Any] = dict(info or {})

    @staticmethod
    def _monic(v: Any, name: str) -> np.ndarray:
        if v is None:
            return np.ones(1)
        arr = as_float_array(v, name, ndim=1)
        if arr.size == 0 or arr[0] != 1.0:
            raise InvalidParameterError(f"{name} must be monic: [1, {name}1, ..., {name}_n{name}]")
        _order(arr.size - 1, f"n{name}")
        return arr

    @staticmethod
    def _f_rows(f: Any, nf: Any, nu: int) -> Tuple[np.ndarray, List[int]]:
        if nf is not None:
            if isinstance(nf, str) or not isinstance(nf, (list, tuple, np.ndarray)):
                raise InvalidParameterError(f"nf = {nf!r}: expected one integer per input (a list)")
            nfl = [_order(v, "nf") for v in nf]
            if len(nfl) != nu:
                raise ShapeError(f"nf: one entry per input ({nu}) expected, got {len(nfl)}")
        if f is None:
            if nf is not None and any(nfl):
                raise InvalidParameterError("nf > 0 needs the F polynomials (f=...)")
            return np.ones((nu, 1)), [0] * nu
        f2 = as_float_array(f, "f")
        if f2.ndim == 1:
            f2 = f2[None, :]
        if f2.ndim != 2 or f2.shape[0] != nu or f2.shape[1] == 0:
            raise ShapeError(f"f: expected shape (nf + 1,) or ({nu}, max(nf) + 1), got {as_float_array(f, 'f').shape}")
        _order(f2.shape[1] - 1, "nf")
        if np.any(f2[:, 0] != 1.0):
            raise InvalidParameterError("f: every row must be monic, [1, f1, ..., f_nf, 0, ...]")
        if nf is None:
            nz = [np.flatnonzero(row[1:]) for row in f2]
            nfl = [int(z[-1]) + 1 if z.size else 0 for z in nz]
        for i, n in enumerate(nfl):
            if n + 1 > f2.shape[1]:
                raise ShapeError(f"f[{i}]: nf = {n} needs {n + 1} entries, got {f2.shape[1]}")
            if np.any(f2[i, n + 1 :] != 0.0):
                raise InvalidParameterError(f"f[{i}]: entries beyond f_nf (nf = {n}) must be zero")
        width = max(nfl) + 1
        return np.ascontiguousarray(f2[:, :width]), nfl

    # -- structure ------------------------------------------------------------------------
    @property
    def n_inputs(self) -> int:
        return self._b.shape[0]

    @property
    def nc(self) -> int:
        return int(self.c.size - 1)

    @property
    def nd(self) -> int:
        return int(self.d.size - 1)

    @property
    def nf(self) -> List[int]:
        """Order of each input's F polynomial (a list per input)."""
        return list(self._nf)

    @property
    def f(self) -> np.ndarray:
        """F polynomials, (n_inputs, max(nf) + 1), each row ``[1, f1, ..., f_nf_i, 0, ...]``."""
        return self._f.copy()

    @property
    def is_arx_form(self) -> bool:
        """Whether ``C = D = F = 1`` (ARX, IV and IV4 models): ``A y = B u + e``."""
        return self.nc == 0 and self.nd == 0 and not any(self._nf)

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
        """First sample with a full set of past values, ``max(na, nc, nd, nf_i, nk_i + nb_i - 1)``
        (``max(na, nk + nb - 1)`` for ARX)."""
        t0 = max(self.na, self.nc, self.nd, *self._nf)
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
        names += [f"c{i}" for i in range(1, self.nc + 1)]
        names += [f"d{i}" for i in range(1, self.nd + 1)]
        for i, nf in enumerate(self._nf):
            suffix = "" if self.n_inputs == 1 else f"[{self.input_names[i]}]"
            names += [f"f{l}{suffix}" for l in range(1, nf + 1)]
        return names

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def _params_from_polys(self) -> np.ndarray:
        p = list(self.a[1:])
        for row, nb, nk in zip(self._b, self._nb, self._nk):
            p += list(row[nk : nk + nb])
        p += list(self.c[1:]) + list(self.d[1:])
        for row, nf in zip(self._f, self._nf):
            p += list(row[1 : nf + 1])
        return np.asarray(p, dtype=float)

    def _f_tails(self) -> List[np.ndarray]:
        return [np.ascontiguousarray(row[1 : nf + 1]) for row, nf in zip(self._f, self._nf)]

    # -- dynamics -------------------------------------------------------------------------
    def poles(self) -> np.ndarray:
        """Poles of the deterministic part: the roots of ``z^na A(z^-1)`` and of every
        ``F_i`` (for ARX models the roots of A alone)."""
        parts = [np.roots(self.a)] if self.na > 0 else []
        parts += [np.roots(row[: nf + 1]) for row, nf in zip(self._f, self._nf) if nf > 0]
        return np.concatenate(parts) if parts else np.array([], dtype=complex)

    def zeros(self, input: int = 0) -> np.ndarray:
        """Roots of input ``input``'s B polynomial (delay zeros removed)."""
        i = nonneg_int(input, "input")
        if i >= self.n_inputs:
            raise InvalidParameterError(f"input = {input}: the model has {self.n_inputs} input(s)")
        row = np.trim_zeros(self._b[i], "f")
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
        """Steady-state gain ``B_i(1) / (A(1) F_i(1))`` per input."""
        g = self._b.sum(axis=1) / (self.a.sum() * self._f.sum(axis=1))
        return float(g[0]) if self.n_inputs == 1 else g

    def _u_channels(self, u: Any) -> np.ndarray:
        u = as_float_array(u, "u")
        if u.ndim == 1:
            u = u[:, None]
        if u.ndim != 2 or u.shape[1] != self.n_inputs:
            raise ShapeError(f"u: expected shape (N, {self.n_inputs}), got {u.shape}")
        return np.ascontiguousarray(u.T)

    def simulate(self, u: Any, y0: Optional[Any] = None) -> np.ndarray:
        """Noise-free response to ``u`` (N,) or (N, nu), or to the inputs of a single-experiment
        :class:`IdData` (checked with :func:`check_compatible`: sample time, channel counts and
        names). ``y0`` gives the first outputs (initial conditions); past values before sample 0
        are zero. An unstable model that diverges raises
        :class:`~quadid.errors.UnstableSimulationError`."""
        if isinstance(u, IdData):
            check_compatible(self, u)
            u = u.u
        uc = self._u_channels(u)
        init = np.zeros(0) if y0 is None else as_float_array(y0, "y0", ndim=1)
        for what, arr in (("u", uc), ("y0", init)):
            if arr.size and float(np.max(np.abs(arr))) > MAX_ABS:
                raise DataError(f"{what}: values beyond {MAX_ABS:g} (MAX_ABS) are refused; rescale the data")
        if init.size > uc.shape[1]:
            raise ShapeError(f"y0 has {init.size} values for {uc.shape[1]} samples")
        if not any(self._nf):
            return _core.simulate(self.a[1:].copy(), [r.copy() for r in self._b], uc, init)
        # w_i = B_i/F_i u_i (F_i w_i = B_i u_i, from rest), then A y = sum_i w_i.
        w = np.zeros(uc.shape[1])
        for i, ft in enumerate(self._f_tails()):
            w += _core.simulate(ft, [self._b[i].copy()], np.ascontiguousarray(uc[i : i + 1]), np.zeros(0))
        return _core.simulate(self.a[1:].copy(), [np.ones(1)], w[None, :], init)

    def predict(self, data: IdData, horizon: Optional[int] = 1) -> Union[np.ndarray, List[np.ndarray]]:
        """``horizon``-step-ahead prediction (``None``: simulation) of every experiment; the first
        ``t0`` samples are the measured outputs. One array per experiment (a single array for
        single-experiment data)."""
        data = _check_data(data)
        check_compatible(self, data)
        h = None if horizon is None else _order(horizon, "horizon", MAX_HORIZON)
        if h == 0:
            raise InvalidParameterError("horizon = 0: must be >= 1 or None (simulation)")
        ys, us = data._channels()
        if self.is_arx_form:
            out = [_core.predict(self.a[1:].copy(), [r.copy() for r in self._b], y, u, h) for y, u in zip(ys, us)]
        else:
            a, b, c, dd, f = self.a[1:].copy(), [r.copy() for r in self._b], self.c[1:].copy(), self.d[1:].copy(), self._f_tails()
            out = [_core.poly_predict(a, b, c, dd, f, y, u, h) for y, u in zip(ys, us)]
        return out[0] if len(out) == 1 else out

    def residuals(self, data: IdData) -> Union[np.ndarray, List[np.ndarray]]:
        """One-step prediction errors ``y(t) - yhat(t|t-1)`` for ``t >= t0`` of every experiment."""
        data = _check_data(data)
        check_compatible(self, data)
        preds = self.predict(data, horizon=1)
        preds = preds if isinstance(preds, list) else [preds]
        t0 = self.t0
        out = [y[t0:] - p[t0:] for y, p in zip(data._y, preds)]
        return out[0] if len(out) == 1 else out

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
        title = f"{self.method.upper()} model  {self._orders()}"
        lines.append(title)
        lines.append("=" * 72)
        lines.append(f"{'output':<18}{self.output_name:<18}{'ts [s]':<18}{self.ts:<.6g}")
        lines.append(f"{'observations N':<18}{self.n_obs:<18}{'parameters d':<18}{self.params.size}")
        lines.append(f"{'noise var V':<18}{self.noise_variance:<18.6g}{f'AIC (N={self.n_obs})':<18}{self.aic:<.6g}")
        sw = self.info.get("sweep")
        if isinstance(sw, dict) and sw.get("aic_sweep") is not None:
            lines.append(
                f"{'sweep AIC':<18}{sw['aic_sweep']:<18.6g}{'sweep N':<18}{sw.get('n_sweep')}  (common rows of the sweep)"
            )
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
        stats = f", n_obs={self.n_obs}, aic={self.aic:.6g}" if self.n_obs else ""
        return (
            f"PolyModel({self.method.upper()} {self._orders()}, ts={self.ts:g} s, "
            f"{self.output_name!r} <- {self.input_names!r}{stats})"
        )

    def _orders(self) -> str:
        txt = f"na={self.na} nb={self.nb}"
        if self.nc:
            txt += f" nc={self.nc}"
        if self.nd:
            txt += f" nd={self.nd}"
        if any(self._nf):
            txt += f" nf={self._nf[0] if self.n_inputs == 1 else tuple(self._nf)}"
        return txt + f" nk={self.nk}"

    def plot(self, ax: Any = None) -> Any:
        """Poles and zeros in the z-plane with the unit circle (see :func:`quadid.plot.poles`);
        returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def plot_compare(self, data: IdData, horizon: Optional[int] = None, ax: Any = None) -> Any:
        """Measured output of ``data`` against the simulation (``horizon=None``) or the
        ``horizon``-step prediction, fit % in the legend (see :func:`quadid.plot.compare`)."""
        from . import plot

        return plot.compare(self, data, horizon=horizon, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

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
            "c": self.c.tolist(),
            "d": self.d.tolist(),
            "f": self._f.tolist(),
            "nf": list(self._nf),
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
        """Rebuilds a model from :meth:`to_dict`, validated exactly like the constructor."""
        if not isinstance(d, dict):
            raise InvalidParameterError(f"d: expected a dict from PolyModel.to_dict(), got {type(d).__name__}")
        for key in ("a", "b", "ts", "na", "nb", "nk"):
            if key not in d:
                raise InvalidParameterError(f"d: missing key {key!r} (not a PolyModel.to_dict())")

        def num(key: str) -> Any:
            v = d.get(key)
            return float("nan") if v is None else v

        cov = d.get("cov")
        if isinstance(cov, list):
            # JSON stores unknown (NaN) entries as null.
            cov = [[float("nan") if x is None else x for x in row] if isinstance(row, list) else row for row in cov]

        return cls(
            d["a"],
            d["b"],
            d["ts"],
            na=d["na"],
            nb=d["nb"],
            nk=d["nk"],
            params=d.get("params"),
            cov=cov,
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
            # Files written before the general form hold ARX models only.
            c=d.get("c"),
            d=d.get("d"),
            f=d.get("f"),
            nf=d.get("nf"),
        )

    # -- frequency domain -----------------------------------------------------------------
    def freqresp(self, w: Any = None, *, mc: Optional[int] = None, seed: int = 0) -> "FrequencyResponse":
        """Response per input on ``w`` (rad/s) with first-order bands; see :func:`freqresp`."""
        return freqresp(self, w, mc=mc, seed=seed)

    def bode(self, w: Any = None, k: float = 3.0) -> Dict[str, Any]:
        """Bode data with ``+-k`` sd bands; see :meth:`FrequencyResponse.bode`."""
        return freqresp(self, w).bode(k)

    def margins(self, controller: Any = 1.0, input: int = 0) -> Dict[str, Any]:
        """Gain and phase margins of the negative-feedback loop ``L = C G_i`` with ``controller``
        a gain or a discrete control.TransferFunction at ``ts``: ``w_gain_crossover`` (rad/s,
        the first ``|L| = 1``), ``phase_margin_deg``, ``w_phase_crossover`` (the first
        ``arg L = -180 deg``), ``gain_margin`` and ``gain_margin_db``; ``None`` where the crossing
        does not exist. ``all_gain_crossovers`` / ``all_phase_crossovers`` list every crossing
        found on a 4000-point log grid over five decades below the Nyquist frequency."""
        return _margins(self, controller, input)

    def crossover(self, input: int = 0) -> Optional[float]:
        """First frequency (rad/s) where ``|G_i| = 1`` (0 dB), ``None`` if there is none."""
        return _margins(self, 1.0, input)["w_gain_crossover"]

    def to_control(self) -> Any:
        """A python-control discrete TransferFunction ``B(z)/(A(z) F(z))`` (``dt = ts``; MISO: one
        column per input)."""
        return _to_control(self)

    def d2c(self, method: str = "zoh", input: int = 0) -> Any:
        """Continuous python-control TransferFunction of input ``input`` (the inverse of
        :func:`c2d`). ``"zoh"``: matrix logarithm of the hold's augmented state matrix; a delay
        beyond one sample (a pole at z = 0) or a pole on the negative real axis is refused.
        ``"tustin"``: ``z = (1 + s ts/2) / (1 - s ts/2)`` substituted exactly (delays included);
        a pole at z = -1 is refused."""
        return _d2c(self, method, input)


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


def _arx_model_trusted(
    fit: Dict[str, Any],
    ts: float,
    na: int,
    nb: List[int],
    nk: List[int],
    input_names: List[str],
    output_name: str,
    n_experiments: int,
) -> PolyModel:
    """The ARX model of a core fit, built without re-validating what the core produced.

    Batch fits build hundreds of models; ``PolyModel.__init__`` re-checks every array (shape,
    finiteness, monic polynomials, symmetric covariance) and the stability warning finds the
    roots of A, which together cost more than the fit itself. Here the core's output is trusted
    (its parameters and covariance are finite by construction, ``ts`` and the orders were
    validated by the caller) and the attributes are set exactly as ``__init__`` would set them
    (tests compare the two models attribute by attribute). No warning is issued: the caller
    reads ``is_stable`` / ``cond`` when it needs them.
    """
    # The core hands over fresh float64 arrays (params, cov): they are used as they are.
    params = fit["params"]
    width = max(k + n for k, n in zip(nk, nb))
    b = np.zeros((len(nb), width))
    off = na
    for i, (n, k) in enumerate(zip(nb, nk)):
        b[i, k : k + n] = params[off : off + n]
        off += n
    m = PolyModel.__new__(PolyModel)
    m.ts = float(ts)
    m.na = na
    a = np.empty(na + 1)
    a[0] = 1.0
    a[1:] = params[:na]
    m.a = a
    m._nb = list(nb)
    m._nk = list(nk)
    m._b = b
    m.c = np.ones(1)
    m.d = np.ones(1)
    m._f, m._nf = np.ones((len(nb), 1)), [0] * len(nb)
    m.params = params
    m.cov = fit["cov"]
    m.noise_variance = float(fit["noise_variance"])
    m.n_obs = int(fit["n_obs"])
    m.aic = float(fit["aic"])
    m.fpe = float(fit["fpe"])
    m.method = "arx"
    m.solver = str(fit["solver"])
    m.cond = float(fit["cond"])
    m.input_names = list(input_names)
    m.output_name = output_name
    m.info = {
        "excitation_checked": list(fit["excitation"]),
        "rss": fit["rss"],
        "sigma2": fit["sigma2"],
        "n_experiments": n_experiments,
    }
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
    _check_magnitude(data)
    na = _order(na, "na")
    nbl = _per_input(nb, data.n_inputs, "nb")
    nkl = _per_input(nk, data.n_inputs, "nk")
    if not isinstance(check_excitation, (bool, np.bool_)):
        raise InvalidParameterError(f"check_excitation = {check_excitation!r}: must be True or False")
    if not isinstance(solver, str) or solver not in ("auto", "qr"):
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
    _check_magnitude(data)
    na = _order(na, "na")
    nbl = _per_input(nb, data.n_inputs, "nb")
    nkl = _per_input(nk, data.n_inputs, "nk")
    it = _order(iterations, "iterations", 100)
    if it == 0:
        raise InvalidParameterError("iterations = 0: must be >= 1")
    ys, us = data._channels()
    fit = _core.iv_fit(ys, us, na, nbl, nkl, it)
    return _build_model(fit, data, na, nbl, nkl, "iv")


#: Largest number of Gauss-Newton / Levenberg-Marquardt iterations a fit accepts.
MAX_ITER = 10_000

#: Largest number of structures in one :func:`pem_sweep`.
MAX_PEM_SWEEP = 10_000


def iv4(data: IdData, na: int, nb: IntOrSeq, nk: IntOrSeq) -> PolyModel:
    """Four-stage optimal instrumental-variable estimate of the ARX structure ``A y = B u + v``.

    Stage 1: ARX least squares; stage 2: IV with instruments simulated from the stage-1 model
    (``x = B/A u``, zero initial conditions); stage 3: an AR model ``L(q)`` of order
    ``na + sum(nb)`` fitted to the stage-2 equation error; stage 4: IV on ``L``-prefiltered
    ``y``, ``u`` and instruments regenerated from the stage-2 model. Consistent for coloured
    ``v`` and suited to closed-loop data when the instruments come from the reference (here the
    inputs). The covariance is ``sigma2 M^-1 Z'Z M^-T`` on the prefiltered signals, ``sigma2``
    the variance of the prefiltered equation error; ``aic``, ``fpe`` and ``noise_variance`` come
    from the unfiltered one-step errors, like ARX.
    """
    data = _check_data(data)
    _check_magnitude(data)
    na = _order(na, "na")
    nbl = _per_input(nb, data.n_inputs, "nb")
    nkl = _per_input(nk, data.n_inputs, "nk")
    ys, us = data._channels()
    fit = _core.iv4_fit(ys, us, na, nbl, nkl)
    # M^-1 Z'Z M^-T is symmetric in exact arithmetic; its rounding is removed here.
    cov = np.asarray(fit["cov"], dtype=float)
    fit["cov"] = 0.5 * (cov + cov.T)
    return _build_model(fit, data, na, nbl, nkl, "iv4")


def _iter_opts(max_iter: Any, tol: Any) -> Tuple[int, float]:
    it = _order(max_iter, "max_iter", MAX_ITER)
    if it == 0:
        raise InvalidParameterError("max_iter = 0: must be >= 1")
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.integer, np.floating)) or not math.isfinite(tol) or tol < 0:
        raise InvalidParameterError(f"tol = {tol!r}: must be a finite number >= 0")
    return it, float(tol)


def _poly_from_params(
    params: np.ndarray, na: int, nb: List[int], nc: int, nd: int, nf: List[int], nk: List[int]
) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    o = 0

    def take(n: int) -> np.ndarray:
        nonlocal o
        v = params[o : o + n]
        o += n
        return v

    a = np.concatenate([[1.0], take(na)])
    width = max(k + n for k, n in zip(nk, nb))
    b = np.zeros((len(nb), width))
    for i, (n, k) in enumerate(zip(nb, nk)):
        b[i, k : k + n] = take(n)
    c = np.concatenate([[1.0], take(nc)])
    d = np.concatenate([[1.0], take(nd)])
    f = np.zeros((len(nf), max(nf) + 1))
    f[:, 0] = 1.0
    for i, n in enumerate(nf):
        f[i, 1 : n + 1] = take(n)
    return a, b, c, d, f


def _pem_model(
    fit: Dict[str, Any],
    data: IdData,
    structure: Tuple[int, List[int], int, int, List[int], List[int]],
    method: str,
    with_cov: bool = True,
) -> PolyModel:
    na, nb, nc, nd, nf, nk = structure
    params = np.asarray(fit["params"], dtype=float)
    a, b, c, d, f = _poly_from_params(params, na, nb, nc, nd, nf, nk)
    cov = np.asarray(fit["cov"], dtype=float) if with_cov else None
    if cov is not None and not np.isfinite(cov).all():
        cov = None
    elif cov is not None:
        cov = 0.5 * (cov + cov.T)
    hist = fit["history"]
    return PolyModel(
        a,
        b,
        data.ts,
        na=na,
        nb=nb,
        nk=nk,
        c=c,
        d=d,
        f=f,
        nf=nf,
        params=params,
        cov=cov,
        noise_variance=fit["noise_variance"],
        n_obs=fit["n_obs"],
        aic=fit["aic"],
        fpe=fit["fpe"],
        method=method,
        solver="lm",
        cond=fit["cond"],
        input_names=data.input_names,
        output_name=data.output_names[0],
        info={
            "rss": fit["rss"],
            "sigma2": fit["sigma2"],
            "n_experiments": data.n_experiments,
            "termination": fit["termination"],
            "iterations": int(fit["iterations"]),
            "init_params": np.asarray(fit["init"]).tolist(),
            "init_reflected": bool(fit["init_reflected"]),
            "history": {k: list(map(float, v)) if k != "reflected" else list(map(bool, v)) for k, v in hist.items()},
        },
    )


def _run_pem(
    data: IdData,
    structure: Tuple[int, List[int], int, int, List[int], List[int]],
    method: str,
    init: Optional[np.ndarray],
    max_iter: int,
    tol: float,
) -> PolyModel:
    na, nb, nc, nd, nf, nk = structure
    ys, us = data._channels()
    fit = _core.pem_fit(ys, us, na, nb, nc, nd, nf, nk, init, max_iter, tol)
    m = _pem_model(fit, data, structure, method)
    if not fit["converged"]:
        err = ConvergenceError(
            f"{method} did not converge: {fit['iterations']} iterations (max_iter) without meeting tol = {tol:g}; "
            f"the last iterate is err.model (loss {m.noise_variance:.6g}), the iterations err.history"
        )
        err.what, err.reason = method, "iteration limit"
        # The last iterate and the history as structured fields of the error.
        vars(err).update(model=m, params=m.params.copy(), history=m.info["history"])
        raise err
    if not m.is_stable:
        warnings.warn(
            f"identified model is unstable (largest pole radius {m.max_pole_radius:.4f})", UnstableModelWarning, stacklevel=3
        )
    return m


def armax(data: IdData, na: int, nb: IntOrSeq, nc: int, nk: IntOrSeq, *, max_iter: int = 300, tol: float = 1e-18) -> PolyModel:
    """Prediction-error estimate of the ARMAX model ``A(q) y = B(q) u + C(q) e``.

    Minimises ``V = (1/N) sum e(t)^2`` of the one-step errors ``e = (A y - B u) / C`` over
    ``t >= t0 = max(na, nc, nk + nb - 1)`` by damped Gauss-Newton (Levenberg-Marquardt) with the
    gradient obtained by filtering (exact derivatives, no finite differences). Initial
    conditions are zero (every signal and filter at rest before sample 0). The initial
    estimate is Hannan-Rissanen: a high-order ARX model's residuals stand in for ``e`` in a
    linear regression for A, B, C. Roots of C outside the unit circle are reflected at every
    step. The fit stops when the expected relative improvement of a Gauss-Newton step is below
    ``tol`` (``info["termination"] == "gradient"``), the step is negligible (``"step"``), no
    damped step decreases V, or ten accepted steps together lower V by less than 1e-9 of itself
    (a crawl along a flat valley floor; ``"no_progress"``); ``max_iter`` iterations without that raise
    :class:`~quadid.errors.ConvergenceError` with the last iterate in ``err.model`` and the
    history in ``err.history``. ``cov = sigma2 (J'J)^-1`` at the minimum, ``sigma2 = RSS/(N-d)``.
    """
    data = _check_data(data)
    _check_magnitude(data)
    s = (
        _order(na, "na"),
        _per_input(nb, data.n_inputs, "nb"),
        _order(nc, "nc"),
        0,
        [0] * data.n_inputs,
        _per_input(nk, data.n_inputs, "nk"),
    )
    it, tl = _iter_opts(max_iter, tol)
    return _run_pem(data, s, "armax", None, it, tl)


def oe(data: IdData, nb: IntOrSeq, nf: IntOrSeq, nk: IntOrSeq, *, max_iter: int = 300, tol: float = 1e-18) -> PolyModel:
    """Prediction-error estimate of the output-error model ``y = sum_i B_i(q)/F_i(q) u_i + e``.

    As :func:`armax` (same criterion, iteration, termination and covariance). Initial estimate:
    for each input, instrumental variables (instruments simulated from an ARX model) for
    ``B_i/F_i`` on the output less the other inputs' contributions, two passes over the inputs.
    Roots of every ``F_i`` outside the unit circle are reflected at every step.
    """
    data = _check_data(data)
    _check_magnitude(data)
    nu = data.n_inputs
    s = (0, _per_input(nb, nu, "nb"), 0, 0, _per_input(nf, nu, "nf"), _per_input(nk, nu, "nk"))
    it, tl = _iter_opts(max_iter, tol)
    return _run_pem(data, s, "oe", None, it, tl)


def bj(
    data: IdData, nb: IntOrSeq, nc: int, nd: int, nf: IntOrSeq, nk: IntOrSeq, *, max_iter: int = 300, tol: float = 1e-18
) -> PolyModel:
    """Prediction-error estimate of the Box-Jenkins model ``y = sum_i B_i/F_i u_i + C/D e``.

    As :func:`armax`. Initial estimate: ``B_i/F_i`` as for :func:`oe`, then ``C`` and ``D`` by
    Hannan-Rissanen on the output-error residual (a long AR model's residuals as innovations,
    then linear regression for the ARMA model). Roots of C and of every F_i outside the unit
    circle are reflected at every step.
    """
    data = _check_data(data)
    _check_magnitude(data)
    nu = data.n_inputs
    s = (0, _per_input(nb, nu, "nb"), _order(nc, "nc"), _order(nd, "nd"), _per_input(nf, nu, "nf"), _per_input(nk, nu, "nk"))
    it, tl = _iter_opts(max_iter, tol)
    return _run_pem(data, s, "bj", None, it, tl)


def pem(data: IdData, init_model: PolyModel, *, max_iter: int = 300, tol: float = 1e-18) -> PolyModel:
    """Refines any :class:`PolyModel` (its structure and parameters as the starting point) by
    minimising the prediction-error criterion, as :func:`armax` does. The data must belong to
    the model (:func:`check_compatible`). An initial model whose C or F has a root on or
    outside the unit circle is refused (:class:`~quadid.errors.InvalidParameterError`: its
    predictor is unstable). The result's ``method`` is the initial model's for ARMAX, OE and
    BJ models and ``"pem"`` otherwise."""
    data = _check_data(data)
    model = _check_model(init_model)
    check_compatible(model, data)
    s = (model.na, list(model._nb), model.nc, model.nd, list(model._nf), list(model._nk))
    it, tl = _iter_opts(max_iter, tol)
    method = model.method if model.method in ("armax", "oe", "bj") else "pem"
    return _run_pem(data, s, method, np.ascontiguousarray(model.params, dtype=float), it, tl)


#: Orders each family of :func:`pem_sweep` takes.
_FAMILY_ORDERS = {"armax": ("na", "nb", "nc", "nk"), "oe": ("nb", "nf", "nk"), "bj": ("nb", "nc", "nd", "nf", "nk")}

#: Status values of a :func:`pem_sweep` row.
PEM_SWEEP_STATUSES = ("ok", "unstable", "not_converged", "unstable_on_validation", "failed")


class PemSweepResult:
    """Every structure of a prediction-error sweep with its scores, ranked like
    :class:`SweepResult`. ``table`` rows: ``na, nb, nc, nd, nf, nk, n_params, loss, aic, fpe,
    n_obs, val_fit, status, termination, reason, gap``; each structure is scored on its own
    criterion rows (``n_obs``, ``t >= t0`` of that structure). ``status`` is one of
    :data:`PEM_SWEEP_STATUSES` (``failed`` with the error in ``reason``). ``best`` is the chosen
    structure refitted by its family's function (with its covariance)."""

    def __init__(
        self, table: List[Dict[str, Any]], best: PolyModel, best_index: int, family: str, criterion: str, require_stable: bool
    ) -> None:
        self.table = table
        self.best = best
        self.best_index = best_index
        self.best_row = table[best_index]
        self.family = family
        self.criterion = criterion
        self.require_stable = require_stable

    def _rankable(self, r: Dict[str, Any]) -> bool:
        ok = r["status"] == "ok" or (not self.require_stable and r["status"] == "unstable")
        return ok and r.get(_CRITERION_COLUMN_PEM[self.criterion]) is not None

    def top(self, k: int = 10) -> List[Dict[str, Any]]:
        """The ``k`` best rows by the sweep's criterion (rankable rows only)."""
        k = nonneg_int(k, "k")
        return _rank(self.table, self.criterion, self._rankable)[:k]

    def status_counts(self) -> Dict[str, int]:
        out: Dict[str, int] = {}
        for r in self.table:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out

    def plot(self, ax: Any = None) -> Any:
        """Criterion of every ranked structure, the chosen one marked (see :func:`quadid.plot.pem_sweep`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        st = ", ".join(f"{n} {k}" for k, n in self.status_counts().items())
        return f"PemSweepResult({self.family}, {len(self.table)} structures ({st}), criterion={self.criterion!r}, best {self.best._orders()})"

    def summary(self, k: int = 10) -> str:
        orders = _FAMILY_ORDERS[self.family]
        lines = [f"{self.family.upper()} sweep: {len(self.table)} structures, criterion {self.criterion}"]
        lines.append("".join(f"{o:>4}" for o in orders) + f"{'d':>5}{'loss':>14}{'aic':>16}{'fpe':>14}{'val fit %':>11}{'N':>8}")
        for r in self.top(k):
            vf = "" if r.get("val_fit") is None else f"{r['val_fit']:.2f}"
            lines.append(
                "".join(f"{r[o]:>4}" for o in orders)
                + f"{r['n_params']:>5}{r['loss']:>14.6g}{r['aic']:>16.6f}{r['fpe']:>14.6g}{vf:>11}{r['n_obs']:>8}"
            )
        lines.append("status: " + ", ".join(f"{n} {s}" for s, n in self.status_counts().items()))
        lines.append(f"chosen: {self.best._orders()}")
        return "\n".join(lines)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": "quadid/1",
            "kind": "pem_sweep_result",
            "family": self.family,
            "criterion": self.criterion,
            "require_stable": self.require_stable,
            "best_index": self.best_index,
            "table": self.table,
            "best": self.best.to_dict(),
        }


_CRITERION_COLUMN_PEM = {"aic": "aic", "fpe": "fpe", "val_fit": "val_fit"}


def _rank(table: List[Dict[str, Any]], criterion: str, rankable: Any) -> List[Dict[str, Any]]:
    col = _CRITERION_COLUMN_PEM[criterion]
    ok = [r for r in table if rankable(r)]
    if criterion == "val_fit":
        ok.sort(key=lambda r: (-r[col], r["n_params"]))
    else:
        ok.sort(key=lambda r: (r[col], r["n_params"]))
    return ok


def pem_sweep(
    est: IdData,
    val: Optional[IdData] = None,
    family: str = "armax",
    *,
    na: Iterable[int] = range(1, 5),
    nb: Iterable[int] = range(1, 5),
    nc: Iterable[int] = range(1, 5),
    nd: Iterable[int] = range(1, 3),
    nf: Iterable[int] = range(1, 5),
    nk: Iterable[int] = (1,),
    criterion: str = "aic",
    require_stable: bool = True,
    max_iter: int = 100,
) -> PemSweepResult:
    """Fits every structure of a grid of one family (``"armax"``: na x nb x nc x nk, ``"oe"``:
    nb x nf x nk, ``"bj"``: nb x nc x nd x nf x nk; ``nb``, ``nf``, ``nk`` shared by the inputs)
    by the prediction-error method, in parallel in the core, and ranks them by ``criterion``
    (``"aic"``, ``"fpe"`` or ``"val_fit"``, the simulation fit % on ``val``) as
    :func:`arx_sweep` does: ties go to fewer parameters, and with ``require_stable`` only
    structures whose A and F are stable can be chosen. A structure that does not converge within
    ``max_iter`` is listed as ``not_converged`` and not ranked. At most ``MAX_PEM_SWEEP``
    structures.

    Rows that cannot be chosen are fitted only until their AIC is known to within 1 (termination
    ``"screened"``; ``gap`` bounds their loss above the structure's minimum); the best rows by
    AIC, FPE and validation fit, and every row that could still reach them, are full fits, so the
    choice and its order are those of individual fits."""
    est = _check_data(est, "est")
    _check_magnitude(est, "est")
    if val is not None:
        val = _check_data(val, "val")
        _check_magnitude(val, "val")
        if val.n_inputs != est.n_inputs or not same_ts(val.ts, est.ts):
            raise ShapeError(f"val does not match est: {val.n_inputs} vs {est.n_inputs} input(s), ts {val.ts:g} vs {est.ts:g} s")
    if not isinstance(family, str) or family not in _FAMILY_ORDERS:
        raise InvalidParameterError(f"family = {family!r}: must be one of {tuple(_FAMILY_ORDERS)}")
    if not isinstance(criterion, str) or criterion not in _CRITERION_COLUMN_PEM:
        raise InvalidParameterError(f"criterion = {criterion!r}: must be 'aic', 'fpe' or 'val_fit'")
    if criterion == "val_fit" and val is None:
        raise InvalidParameterError("criterion 'val_fit' needs validation data (val=...)")
    if not isinstance(require_stable, (bool, np.bool_)):
        raise InvalidParameterError(f"require_stable = {require_stable!r}: must be True or False")
    it, _ = _iter_opts(max_iter, 0.0)
    given = {"na": na, "nb": nb, "nc": nc, "nd": nd, "nf": nf, "nk": nk}
    grids = {k: (_grid(given[k], k) if k in _FAMILY_ORDERS[family] else [0]) for k in given}
    count = 1
    for k in _FAMILY_ORDERS[family]:
        count *= len(grids[k])
    if count > MAX_PEM_SWEEP:
        err = ResourceLimitError(f"{count} structures: at most {MAX_PEM_SWEEP} per prediction-error sweep")
        err.what, err.requested, err.limit = "structures", count, MAX_PEM_SWEEP
        raise err
    structs = []
    for a_ in grids["na"]:
        for b_ in grids["nb"]:
            for c_ in grids["nc"]:
                for d_ in grids["nd"]:
                    for f_ in grids["nf"]:
                        for k_ in grids["nk"]:
                            structs.append((a_, b_, c_, d_, f_, k_))
    ys, us = est._channels()
    if val is not None:
        vys, vus = val._channels()
        out = _core.pem_sweep(ys, us, structs, vys, vus, it)
    else:
        out = _core.pem_sweep(ys, us, structs, None, None, it)
    nu = est.n_inputs

    def fin(x: Optional[float]) -> Optional[float]:
        return None if x is None or not math.isfinite(x) else float(x)

    table = []
    for i, (a_, b_, c_, d_, f_, k_) in enumerate(structs):
        st = out["status"][i]
        table.append(
            {
                "na": a_,
                "nb": b_,
                "nc": c_,
                "nd": d_,
                "nf": f_,
                "nk": k_,
                "n_params": a_ + nu * b_ + c_ + d_ + nu * f_,
                "loss": fin(out["loss"][i]),
                "aic": fin(out["aic"][i]),
                "fpe": fin(out["fpe"][i]),
                "n_obs": int(out["n_obs"][i]),
                "val_fit": fin(out["val_fit"][i]),
                "status": "failed" if st.startswith("failed") else st,
                "reason": st[len("failed: ") :] if st.startswith("failed") else "",
                "termination": out["termination"][i],
                "gap": float(out["gap"][i]),
            }
        )
    probe = PemSweepResult.__new__(PemSweepResult)
    probe.require_stable, probe.criterion = bool(require_stable), criterion
    ranked = _rank(table, criterion, probe._rankable)
    if not ranked:
        counts: Dict[str, int] = {}
        for r in table:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        raise ConvergenceError(
            "no structure of the grid can be chosen (" + ", ".join(f"{n} {k}" for k, n in counts.items()) + ")"
        )
    row = ranked[0]
    bi = table.index(row)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableModelWarning)
        if family == "armax":
            best = armax(est, row["na"], row["nb"], row["nc"], row["nk"], max_iter=it)
        elif family == "oe":
            best = oe(est, row["nb"], row["nf"], row["nk"], max_iter=it)
        else:
            best = bj(est, row["nb"], row["nc"], row["nd"], row["nf"], row["nk"], max_iter=it)
    best.info["sweep"] = {"family": family, "criterion": criterion, "val_fit": row["val_fit"]}
    result = PemSweepResult(table, best, bi, family, criterion, bool(require_stable))
    result._params = [np.asarray(p, dtype=float) for p in out["params"]]  # type: ignore[attr-defined]
    return result


def _grid(v: Any, name: str) -> List[int]:
    if isinstance(v, bool):
        raise InvalidParameterError(f"{name} = {v!r}: expected an int or an iterable of ints")
    if isinstance(v, (int, np.integer, float, np.floating)):
        vals = [_order(v, name)]
    else:
        if isinstance(v, (str, bytes, dict)) or not hasattr(v, "__iter__"):
            raise InvalidParameterError(f"{name} = {v!r}: expected an int or an iterable of ints")
        if hasattr(v, "__len__") and len(v) > MAX_GRID:
            raise ResourceLimitError(f"{name}: the grid has {len(v)} values, at most {MAX_GRID} are supported")
        if isinstance(v, np.ndarray) and v.ndim != 1:
            raise ShapeError(f"{name}: expected a 1-D grid of ints, got an array of shape {v.shape}")
        vals = []
        for x in v:
            vals.append(_order(x, name))
            if len(vals) > MAX_GRID:
                raise ResourceLimitError(f"{name}: the grid has more than {MAX_GRID} values")
    if not vals:
        raise InvalidParameterError(f"{name}: the grid is empty")
    return sorted(set(vals))


#: Column of the table holding each criterion's score.
_CRITERION_COLUMN = {"aic": "aic_sweep", "fpe": "fpe_sweep", "val_fit": "val_fit"}


class SweepResult:
    """Every structure of an ARX sweep with its scores.

    ``table`` is a list of dict rows ``na, nb, nk, n_params, loss_sweep, aic_sweep, fpe_sweep,
    n_sweep, val_fit, max_pole_radius, status, solver, cond``. The ``*_sweep`` scores are taken
    on the sweep's common regressor rows (``t >= t0`` of the largest structure, ``n_sweep`` of
    them) so that they compare across structures; the chosen model ``best`` is refitted with
    :func:`arx` on its own rows, so its ``aic`` and ``n_obs`` differ (see CONVENTIONS.md).
    ``status`` is one of :data:`SWEEP_STATUSES`: ``ok`` (ranked; ``solver`` ``"qr"`` and
    ``cond`` note an ill-conditioned structure solved as :func:`arx` solves it), ``empty`` (no
    parameter), ``rank_deficient`` (numerically rank deficient even for QR, or no more rows
    than parameters), ``not_excited`` (an input excites fewer than ``nb`` coefficients),
    ``ill_conditioned`` (beyond the Gram path and too large for the QR fallback), ``unstable``
    (a pole of A on or outside the unit circle; ranked only with ``require_stable=False``) and
    ``unstable_on_validation`` (stable, but the validation simulation did not stay finite).
    ``edges`` lists the grid bounds the chosen structure sits on (``order``, ``value``,
    ``bound``, ``widen``); ``best_row`` is the chosen row.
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
        edges: Optional[List[Dict[str, Any]]] = None,
    ) -> None:
        if not isinstance(table, list) or not table or not all(isinstance(r, dict) for r in table):
            raise InvalidParameterError("table: expected a non-empty list of row dicts")
        if not isinstance(best, PolyModel):
            raise InvalidParameterError(f"best must be a PolyModel, got {type(best).__name__}")
        bi = nonneg_int(best_index, "best_index")
        if bi >= len(table):
            raise InvalidParameterError(f"best_index = {bi}: the table has {len(table)} rows")
        if criterion not in _CRITERION_COLUMN:
            raise InvalidParameterError(f"criterion = {criterion!r}: must be 'aic', 'fpe' or 'val_fit'")
        need = ("na", "nb", "nk", "n_params", "status", _CRITERION_COLUMN[criterion])
        for i, r in enumerate(table):
            missing = [k for k in need if k not in r]
            if missing:
                raise InvalidParameterError(f"table[{i}]: missing column(s) {missing}")
            if r["status"] not in SWEEP_STATUSES:
                raise InvalidParameterError(f"table[{i}]: status {r['status']!r} is not one of {SWEEP_STATUSES}")
        self.require_stable = bool(require_stable)
        self._params: Optional[List[np.ndarray]] = None
        self.table = table
        self.best = best
        self.best_index = bi
        self.best_row = table[bi]
        self.criterion = criterion
        self.n_obs = nonneg_int(n_obs, "n_obs")
        self.t0 = nonneg_int(t0, "t0")
        self.edges: List[Dict[str, Any]] = list(edges or [])

    @property
    def n_sweep(self) -> int:
        """Number of common regressor rows every structure was scored on."""
        return self.n_obs

    def __repr__(self) -> str:
        r = self.best_row
        counts: Dict[str, int] = {}
        for row in self.table:
            counts[row["status"]] = counts.get(row["status"], 0) + 1
        st = ", ".join(f"{n} {k}" for k, n in counts.items())
        return (
            f"SweepResult({len(self.table)} structures ({st}), criterion={self.criterion!r}, "
            f"best na={r['na']} nb={r['nb']} nk={r['nk']}, n_sweep={self.n_obs})"
        )

    def _rankable(self, r: Dict[str, Any]) -> bool:
        ok = r["status"] == "ok" or (not self.require_stable and r["status"] == "unstable")
        return ok and r.get(_CRITERION_COLUMN[self.criterion]) is not None

    def model(self, index: int) -> PolyModel:
        """The model of table row ``index`` as estimated in the sweep (on the common rows,
        parameters only: no covariance)."""
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise InvalidParameterError(f"index = {index!r}: must be an integer row index")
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
            aic=r.get("aic_sweep"),
            fpe=r.get("fpe_sweep"),
            noise_variance=r.get("loss_sweep"),
            method="arx",
            solver=r.get("solver") or "",
            cond=r.get("cond"),
            input_names=self.best.input_names,
            output_name=self.best.output_name,
        )

    def top(self, k: int = 10) -> List[Dict[str, Any]]:
        """The ``k`` best rows by the sweep's criterion (rankable rows only)."""
        k = nonneg_int(k, "k")
        ok = [r for r in self.table if self._rankable(r)]
        col = _CRITERION_COLUMN[self.criterion]
        if self.criterion == "val_fit":
            ok.sort(key=lambda r: (-r[col], r["n_params"]))
        else:
            ok.sort(key=lambda r: (r[col], r["n_params"]))
        return ok[:k]

    def status_counts(self) -> Dict[str, int]:
        """Number of rows of each status."""
        out = {s: 0 for s in SWEEP_STATUSES}
        for r in self.table:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return {s: n for s, n in out.items() if n}

    def summary(self, k: int = 10) -> str:
        k = nonneg_int(k, "k")
        lines = [
            f"ARX sweep: {len(self.table)} structures, criterion {self.criterion}; sweep scores on "
            f"n_sweep = {self.n_obs} common rows (t >= {self.t0})"
        ]
        lines.append(
            f"{'na':>4}{'nb':>4}{'nk':>4}{'d':>5}{'loss_sweep':>14}{'aic_sweep':>16}{'fpe_sweep':>14}{'val fit %':>11}{'solver':>10}{'cond':>11}"
        )
        for r in self.top(k):
            vf = "" if r.get("val_fit") is None else f"{r['val_fit']:.2f}"
            cond = "" if r.get("cond") is None else f"{r['cond']:.3g}"
            lines.append(
                f"{r['na']:>4}{r['nb']:>4}{r['nk']:>4}{r['n_params']:>5}{r['loss_sweep']:>14.6g}{r['aic_sweep']:>16.6f}"
                f"{r['fpe_sweep']:>14.6g}{vf:>11}{(r.get('solver') or ''):>10}{cond:>11}"
            )
        counts = self.status_counts()
        lines.append("status: " + ", ".join(f"{n} {s}" for s, n in counts.items()))
        qr = sum(1 for r in self.table if r.get("solver") == "qr")
        if qr:
            lines.append(f"{qr} structure(s) ill-conditioned for the normal equations, solved by QR (see cond)")
        b = self.best
        lines.append(
            f"chosen: na={b.na} nb={b.nb} nk={b.nk}: aic_sweep = {self.best_row.get('aic_sweep', float('nan')):.6g} on n_sweep = {self.n_obs}; "
            f"refitted model aic = {b.aic:.6g} on its n_obs = {b.n_obs}"
        )
        for e in self.edges:
            lines.append(f"Warning: {_edge_text(e)}")
        return "\n".join(lines)

    def plot(self, ax: Any = None) -> Any:
        """The criterion of every ranked structure against its number of parameters, the
        chosen one marked (see :func:`quadid.plot.sweep`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": "quadid/1",
            "kind": "sweep_result",
            "criterion": self.criterion,
            "n_obs": self.n_obs,
            "n_sweep": self.n_obs,
            "t0": self.t0,
            "best_index": self.best_index,
            "require_stable": self.require_stable,
            "edges": self.edges,
            "table": self.table,
            "best": self.best.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "SweepResult":
        """Rebuilds a sweep from :meth:`to_dict` (the per-row parameters are not stored, so
        :meth:`model` is not available on the result)."""
        if not isinstance(d, dict):
            raise InvalidParameterError(f"d: expected a dict from SweepResult.to_dict(), got {type(d).__name__}")
        for key in ("table", "best", "best_index", "criterion", "n_obs", "t0"):
            if key not in d:
                raise InvalidParameterError(f"d: missing key {key!r} (not a SweepResult.to_dict())")
        table = d["table"]
        if isinstance(table, list):
            # Files written before the sweep scores were labelled with their N.
            renamed = {"loss": "loss_sweep", "aic": "aic_sweep", "fpe": "fpe_sweep"}
            table = [
                {renamed.get(k, k): v for k, v in r.items()} if isinstance(r, dict) and "aic_sweep" not in r else r for r in table
            ]
            for r in table:
                if isinstance(r, dict):
                    r.setdefault("n_sweep", d["n_obs"])
        return cls(
            table,
            PolyModel.from_dict(d["best"]),
            d["best_index"],
            d["criterion"],
            d["n_obs"],
            d["t0"],
            d.get("require_stable", True),
            d.get("edges"),
        )


def _edge_text(e: Dict[str, Any]) -> str:
    return (
        f"the chosen {e['order']} = {e['value']} lies on the {e['bound']} bound of the grid; "
        f"widen the {e['order']} grid {e['widen']} ({e['suggest']})"
    )


def _edges(row: Dict[str, Any], grids: Dict[str, List[int]]) -> List[Dict[str, Any]]:
    """Grid bounds the chosen structure sits on. An axis with one value was fixed by the caller
    and is never reported; a lower bound is reported only above 1 (orders and delays below 1
    are rarely meant)."""
    out = []
    for key in ("na", "nb", "nk"):
        g = grids[key]
        v = row[key]
        if len(g) < 2:
            continue
        if v == g[-1]:
            out.append({"order": key, "value": v, "bound": "upper", "widen": "upward", "suggest": f"{key} > {v}"})
        elif v == g[0] and v > 1:
            out.append({"order": key, "value": v, "bound": "lower", "widen": "downward", "suggest": f"{key} < {v}"})
    return out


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
    sub-block, so the sweep costs about one fit and never materialises the regressor. A
    structure whose sub-block is ill-conditioned is solved exactly as :func:`arx` solves it
    (singular-value condition number, refinement, Householder QR beyond 1e5), so a structure
    :func:`arx` can fit is ranked, with its ``solver`` and ``cond`` in the table. All
    structures use the same rows (``t >= max(na_max, nk_max + nb_max - 1)``, ``n_sweep`` of
    them) so losses and AIC compare (``aic_sweep``); the chosen structure is refitted with
    :func:`arx` on its own rows (``best.aic`` on ``best.n_obs``). ``val`` adds the simulation
    fit % on validation data (checked against ``est`` like :func:`check_compatible`).
    ``criterion`` is ``"aic"``, ``"fpe"`` or ``"val_fit"``. With ``require_stable`` (default)
    only structures whose A has every pole inside the unit circle can be chosen; every
    structure is still scored and listed with its ``status`` (see :class:`SweepResult`). A
    chosen structure on the edge of the grid warns (:class:`~quadid.errors.QuadidWarning`)
    with the bound and the direction to widen.
    """
    est = _check_data(est, "est")
    _check_magnitude(est, "est")
    if val is not None:
        val = _check_data(val, "val")
        _check_magnitude(val, "val")
        if val.n_inputs != est.n_inputs:
            raise ShapeError(f"est has {est.n_inputs} input(s), val {val.n_inputs}")
        if not same_ts(val.ts, est.ts):
            raise ShapeError(
                f"sample times differ: est has ts = {est.ts:g} s, val ts = {val.ts:g} s (relative tolerance {TS_RTOL:g})"
            )
        if val.input_names != est.input_names or val.output_names != est.output_names:
            raise ShapeError(
                f"channels differ: est has {est.output_names + est.input_names}, val {val.output_names + val.input_names}"
            )
    if not isinstance(criterion, str) or criterion not in _CRITERION_COLUMN:
        raise InvalidParameterError(f"criterion = {criterion!r}: must be 'aic', 'fpe' or 'val_fit'")
    if criterion == "val_fit" and val is None:
        raise InvalidParameterError("criterion 'val_fit' needs validation data (val=...)")
    if not isinstance(require_stable, (bool, np.bool_)):
        raise InvalidParameterError(f"require_stable = {require_stable!r}: must be True or False")
    ga, gb, gk = _grid(na, "na"), _grid(nb, "nb"), _grid(nk, "nk")
    count = len(ga) * len(gb) * len(gk)
    if count > MAX_GRID:
        err = ResourceLimitError(f"na x nb x nk = {count} structures: at most {MAX_GRID} per sweep")
        err.what, err.requested, err.limit = "structures", count, MAX_GRID
        raise err
    ys, us = est._channels()
    if val is not None:
        vys, vus = val._channels()
        out = _core.arx_sweep(ys, us, ga, gb, gk, vys, vus, criterion, bool(require_stable))
    else:
        out = _core.arx_sweep(ys, us, ga, gb, gk, None, None, criterion, bool(require_stable))

    def f(x: Optional[float]) -> Optional[float]:
        return None if x is None or not math.isfinite(x) else float(x)

    n_sweep = int(out["n_obs"])
    table = []
    for i in range(len(out["na"])):
        table.append(
            {
                "na": out["na"][i],
                "nb": out["nb"][i],
                "nk": out["nk"][i],
                "n_params": out["n_params"][i],
                "loss_sweep": f(out["loss"][i]),
                "aic_sweep": f(out["aic"][i]),
                "fpe_sweep": f(out["fpe"][i]),
                "n_sweep": n_sweep,
                "val_fit": f(out["val_fit"][i]),
                "max_pole_radius": f(out["max_pole_radius"][i]),
                "status": out["status"][i],
                "solver": out["solver"][i],
                "cond": f(out["cond"][i]),
            }
        )
    b = out["best"]
    row = table[b]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        if not require_stable:
            warnings.simplefilter("ignore", UnstableModelWarning)
        best = arx(est, row["na"], row["nb"], row["nk"])
    best.info["sweep"] = {
        "criterion": criterion,
        "aic_sweep": row["aic_sweep"],
        "n_sweep": n_sweep,
        "val_fit": row["val_fit"],
    }
    edges = _edges(row, {"na": ga, "nb": gb, "nk": gk})
    for e in edges:
        warnings.warn(_edge_text(e), QuadidWarning, stacklevel=2)
    result = SweepResult(table, best, b, criterion, n_sweep, out["t0"], bool(require_stable), edges)
    result._params = [np.asarray(p, dtype=float) for p in out["params"]]
    return result


class CompareResult(float):
    """The fit % of :func:`compare`: a ``float`` (so arithmetic and comparisons work unchanged)
    that prints as ``89.33 %`` and carries ``fit`` (%), ``rms`` (root-mean-square error over
    the compared samples, in the output's unit), ``n`` (samples compared), ``mode``
    (``"simulation"`` or ``"prediction"``) and ``horizon`` (``None`` for simulation, else the
    prediction horizon in samples)."""

    fit: float
    rms: float
    n: int
    mode: str
    horizon: Optional[int]
    _trace: Optional[Dict[str, Any]]

    def __new__(cls, fit: float, rms: float, n: int, horizon: Optional[int]) -> "CompareResult":
        for name, v in (("fit", fit), ("rms", rms)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise InvalidParameterError(f"{name} = {v!r}: must be a finite number")
        if rms < 0:
            raise InvalidParameterError(f"rms = {rms!r}: must be >= 0")
        n = nonneg_int(n, "n")
        if horizon is not None:
            horizon = _order(horizon, "horizon", MAX_HORIZON)
        obj = super().__new__(cls, fit)
        obj.fit = float(fit)
        obj.rms = float(rms)
        obj.n = int(n)
        obj.horizon = horizon
        obj.mode = "simulation" if horizon is None else "prediction"
        obj._trace = None  # set by compare(): the series behind the fit, for plot()
        return obj

    def __repr__(self) -> str:
        return f"{float(self):.2f} %"

    __str__ = __repr__

    def describe(self) -> str:
        """``fit 89.33 % (simulation), RMS error 0.012 over 500 samples``."""
        how = "simulation" if self.horizon is None else f"{self.horizon}-step prediction"
        return f"fit {float(self):.2f} % ({how}), RMS error {self.rms:.4g} over {self.n} samples"

    def plot(self, ax: Any = None) -> Any:
        """Measured output and the simulated or predicted one this fit was computed from, the
        fit % in the legend (see :func:`quadid.plot.compare_result`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def to_dict(self) -> Dict[str, Any]:
        return {"fit": self.fit, "rms": self.rms, "n": self.n, "mode": self.mode, "horizon": self.horizon}

    def __reduce__(self) -> Any:
        return (CompareResult, (self.fit, self.rms, self.n, self.horizon))


def _rms(d: np.ndarray) -> float:
    # Scaled so that finite errors up to f64::MAX give a finite RMS.
    if d.size == 0:
        return float("nan")
    peak = float(np.max(np.abs(d)))
    if peak == 0.0:
        return 0.0
    return peak * float(np.sqrt(np.mean((d / peak) ** 2)))


def compare(model: PolyModel, data: IdData, horizon: Optional[int] = None) -> Union[CompareResult, List[CompareResult]]:
    """Fit % ``100 (1 - |y - yhat| / |y - mean(y)|)`` over ``t >= t0``, for simulation
    (``horizon=None``) or ``horizon``-step prediction, as a :class:`CompareResult` (a float that
    prints as ``89.33 %`` and carries the RMS error, the mode and the horizon). One per
    experiment (a single one for single-experiment data). The data must belong to the model
    (:func:`check_compatible`: sample time within ``TS_RTOL``, channel counts and names). The fit
    convention is MATLAB's ``compare`` (see CONVENTIONS.md)."""
    if not isinstance(model, PolyModel) and callable(getattr(model, "compare_with", None)):
        return model.compare_with(data, horizon)  # other model families (quadid.anfis.NarxModel)
    model = _check_model(model)
    data = _check_data(data)
    check_compatible(model, data)
    preds = model.predict(data, horizon=horizon)
    preds = preds if isinstance(preds, list) else [preds]
    t0 = model.t0
    h = None if horizon is None else int(horizon)
    fits = []
    yname = data.output_names[0]
    unit = (data.units or {}).get(yname) or "-"
    title = f"{model.method.upper()} na={model.na} nb={model.nb} nk={model.nk}"
    for y, p, t_start in zip(data._y, preds, data._t_start):
        fit = float(_core.fit_percent(y, np.ascontiguousarray(p), t0))
        r = CompareResult(fit, _rms(y[t0:] - p[t0:]), len(y) - t0, h)
        # The series the fit was computed from, for r.plot(); views of the data, not copies.
        r._trace = {
            "t": t_start + data.ts * np.arange(len(y)),
            "y": y,
            "yhat": np.asarray(p),
            "horizon": h,
            "name": yname,
            "unit": unit,
            "title": title,
        }
        fits.append(r)
    return fits[0] if len(fits) == 1 else fits


class ResidResult:
    """Residual analysis (see CONVENTIONS.md): correlations, bound and portmanteau tests.

    ``lags`` 0..max_lag with ``autocorr``; ``cross_lags`` -max_lag..max_lag with ``crosscorr``
    (1-D for one input, one row per input otherwise); ``bound = z / sqrt(N)``; ``white`` is the
    Ljung-Box test over lags 1..max_lag (``q_white``, ``p_white``), ``independent`` the
    portmanteau test on the cross-correlations (``q_indep``, ``p_indep``), both at
    significance ``1 - confidence``; ``n_outside_auto`` / ``n_outside_cross`` count lags
    beyond the bound.
    """

    def __init__(self, d: Dict[str, Any], residuals: Union[np.ndarray, List[np.ndarray]], nu: int) -> None:
        keys = ("max_lag", "n", "autocorr", "crosscorr", "bound", "confidence", "q_white", "p_white", "q_indep", "p_indep")
        if not isinstance(d, dict) or any(k not in d for k in keys):
            raise InvalidParameterError(f"d: expected the dict of the core's residual analysis with keys {keys}")
        nu = nonneg_int(nu, "nu")
        res_list = residuals if isinstance(residuals, list) else [residuals]
        for r in res_list:
            as_float_array(r, "residuals", ndim=1)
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

    def __repr__(self) -> str:
        return (
            f"ResidResult(N={self.n}, max_lag={self.max_lag}, white={self.white} (p={self.p_white:.3g}), "
            f"independent={self.independent} (p={', '.join(f'{p:.3g}' for p in self.p_indep)}))"
        )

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

    def plot(self, ax: Any = None) -> Any:
        """Auto-correlation and input cross-correlation with the confidence band (see
        :func:`quadid.plot.resid`); two panels, returns their axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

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
    model = _check_model(model)
    data = _check_data(data)
    check_compatible(model, data)
    ml = _order(max_lag, "max_lag", MAX_HORIZON)
    if ml == 0:
        raise InvalidParameterError("max_lag = 0: must be >= 1")
    conf = positive(confidence, "confidence")
    if not conf < 1.0:
        raise InvalidParameterError(f"confidence = {confidence!r}: must be in (0, 1)")
    res = model.residuals(data)
    res_list = res if isinstance(res, list) else [res]
    t0 = model.t0
    us = [np.ascontiguousarray(u[t0:].T) for u in data._u]
    d = _core.resid([np.ascontiguousarray(e) for e in res_list], us, ml, conf)
    return ResidResult(d, res, data.n_inputs)


def _structure_name(m: PolyModel) -> str:
    """MATLAB's naming of a structure by its orders, as the thesis' Table 5.15 writes them:
    ``ARX10105`` (na nb nk), ``ARMAX4342`` (na nb nc nk), ``OE331`` (nb nf nk), ``BJ23221``
    (nb nc nd nf nk), ``IV554``; a general ``PEM`` model lists na nb nc nd nf nk. Multi-input
    orders are joined by commas inside brackets."""

    def o(v: Sequence[int]) -> str:
        return str(v[0]) if len(v) == 1 else "[" + ",".join(str(x) for x in v) + "]"

    nb, nk, nf = list(m._nb), list(m._nk), list(m._nf)
    if m.method == "armax":
        parts = [str(m.na), o(nb), str(m.nc), o(nk)]
    elif m.method == "oe":
        parts = [o(nb), o(nf), o(nk)]
    elif m.method == "bj":
        parts = [o(nb), str(m.nc), str(m.nd), o(nf), o(nk)]
    elif m.method in ("arx", "iv", "iv4") and m.is_arx_form:
        parts = [str(m.na), o(nb), o(nk)]
    else:
        parts = [str(m.na), o(nb), str(m.nc), str(m.nd), o(nf), o(nk)]
    return m.method.upper() + "".join(parts)


class ModelComparison:
    """Several models scored on several data sets, the thesis' Table 5.15 as an object.

    ``names`` (rows) and ``datasets`` (columns) keep the order given. ``rows`` holds one dict
    per model: ``name``, ``method``, ``structure`` (the orders as :class:`PolyModel` prints them), ``n_params``,
    ``aic`` and ``fpe`` (the model's own, from its estimation data; ``None`` when unknown),
    ``fit`` (data set -> fit %, ``None`` where the model's simulation diverged on that set),
    ``white`` and ``independent`` (data set -> the verdicts of :func:`resid` on that set's
    one-step errors), ``p_white`` and ``p_indep`` (their p-values, the smallest over inputs for
    independence) and ``note`` (data set -> why a cell is empty). ``mode`` is ``"simulation"``
    or ``"prediction"`` with ``horizon``. Multi-experiment data sets are scored by the mean of
    their experiments' fits.

    ``str()`` prints the table; :meth:`to_dict` is plain JSON (no NaN: unknown values are
    ``None``) and :meth:`from_dict` reads it back."""

    def __init__(
        self,
        rows: List[Dict[str, Any]],
        datasets: List[str],
        horizon: Optional[int],
        max_lag: int,
        confidence: float,
    ) -> None:
        self.rows = rows
        self.names = [r["name"] for r in rows]
        self.datasets = list(datasets)
        self.horizon = horizon
        self.mode = "simulation" if horizon is None else "prediction"
        self.max_lag = max_lag
        self.confidence = confidence

    def _row(self, name: str) -> Dict[str, Any]:
        for r in self.rows:
            if r["name"] == name:
                return r
        raise InvalidParameterError(f"model {name!r}: not in the comparison ({self.names})")

    def _col(self, dataset: str) -> str:
        if not isinstance(dataset, str) or dataset not in self.datasets:
            raise InvalidParameterError(f"dataset = {dataset!r}: not in the comparison ({self.datasets})")
        return dataset

    def fit(self, name: str, dataset: str) -> Optional[float]:
        """Fit % of model ``name`` on ``dataset`` (``None`` where its simulation diverged)."""
        return self._row(name)["fit"][self._col(dataset)]

    def best(self, dataset: Optional[str] = None) -> str:
        """Name of the model with the highest fit on ``dataset`` (default the first data set);
        ties go to fewer parameters."""
        col = self._col(self.datasets[0] if dataset is None else dataset)
        scored = [r for r in self.rows if r["fit"][col] is not None]
        if not scored:
            raise InvalidParameterError(f"no model has a fit on {col!r}")
        return min(scored, key=lambda r: (-r["fit"][col], r["n_params"]))["name"]

    def plot(self, ax: Any = None) -> Any:
        """Fit % per model and data set as grouped bars (see :func:`quadid.plot.model_comparison`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        return f"ModelComparison({len(self.rows)} models x {len(self.datasets)} data sets, {self.mode}; best on {self.datasets[0]!r}: {self.best_or_none()})"

    def best_or_none(self) -> Optional[str]:
        try:
            return self.best()
        except InvalidParameterError:
            return None

    def summary(self) -> str:
        how = "simulation" if self.horizon is None else f"{self.horizon}-step prediction"
        wn = max([5] + [len(n) for n in self.names]) + 2
        wc = [max(9, len(c) + 2) for c in self.datasets]
        lines = [f"Model comparison: fit % ({how}); residual tests at {100 * self.confidence:g} %, lags 1..{self.max_lag}"]
        head = f"{'model':<{wn}}" + "".join(f"{c:>{w}}" for c, w in zip(self.datasets, wc)) + f"{'d':>5}{'AIC':>14}"
        lines.append(head)
        lines.append("-" * len(head))
        for r in self.rows:
            cells = "".join(
                f"{'-' if r['fit'][c] is None else format(r['fit'][c], '.2f'):>{w}}" for c, w in zip(self.datasets, wc)
            )
            aic = "-" if r["aic"] is None else f"{r['aic']:.6g}"
            lines.append(f"{r['name']:<{wn}}" + cells + f"{r['n_params']:>5}{aic:>14}")
        lines.append("")
        lines.append("residuals white / independent of the input:")
        lines.append(f"{'model':<{wn}}" + "".join(f"{c:>{w}}" for c, w in zip(self.datasets, wc)))
        for r in self.rows:
            cells = "".join(
                f"{('yes' if r['white'][c] else 'no') + '/' + ('yes' if r['independent'][c] else 'no'):>{w}}"
                for c, w in zip(self.datasets, wc)
            )
            lines.append(f"{r['name']:<{wn}}" + cells)
        notes = [f"  {r['name']} on {c}: {t}" for r in self.rows for c, t in r["note"].items()]
        if notes:
            lines.append("notes:")
            lines += notes
        best = self.best_or_none()
        if best is not None:
            lines.append(f"best on {self.datasets[0]}: {best}")
        return "\n".join(lines)

    __str__ = summary

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": "quadid/1",
            "kind": "model_comparison",
            "mode": self.mode,
            "horizon": self.horizon,
            "max_lag": self.max_lag,
            "confidence": self.confidence,
            "datasets": list(self.datasets),
            "rows": [{k: (dict(v) if isinstance(v, dict) else v) for k, v in r.items()} for r in self.rows],
        }

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "ModelComparison":
        """Reads :meth:`to_dict` back (validated: every row scores every data set)."""
        if not isinstance(d, dict) or d.get("kind") != "model_comparison":
            raise InvalidParameterError("d: expected the dict of ModelComparison.to_dict()")
        try:
            datasets = [str(c) for c in d["datasets"]]
            rows = []
            for r in d["rows"]:
                row = {
                    "name": str(r["name"]),
                    "method": str(r["method"]),
                    "structure": str(r["structure"]),
                    "n_params": nonneg_int(r["n_params"], "n_params"),
                    "aic": _opt_finite(r["aic"], "aic"),
                    "fpe": _opt_finite(r["fpe"], "fpe"),
                    "note": {str(k): str(v) for k, v in dict(r.get("note", {})).items()},
                }
                for key in ("fit", "p_white", "p_indep"):
                    row[key] = {c: _opt_finite(dict(r[key])[c], key) for c in datasets}
                for key in ("white", "independent"):
                    vals = dict(r[key])
                    if any(not isinstance(vals[c], bool) for c in datasets):
                        raise InvalidParameterError(f"{key}: expected true/false per data set")
                    row[key] = {c: vals[c] for c in datasets}
                rows.append(row)
            horizon = None if d["horizon"] is None else _order(d["horizon"], "horizon", MAX_HORIZON)
            max_lag = _order(d["max_lag"], "max_lag", MAX_HORIZON)
            conf = positive(d["confidence"], "confidence")
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, InvalidParameterError):
                raise
            raise InvalidParameterError(f"d: not a ModelComparison.to_dict() ({type(exc).__name__}: {exc})") from None
        if not rows or not datasets:
            raise InvalidParameterError("d: a comparison has at least one model and one data set")
        return cls(rows, datasets, horizon, max_lag, conf)


def _opt_finite(v: Any, name: str) -> Optional[float]:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
        raise InvalidParameterError(f"{name} = {v!r}: expected a finite number or null")
    return float(v)


#: Largest number of models or data sets in one :func:`compare_models`.
MAX_COMPARE = 1000


def compare_models(
    models: Union[Sequence[PolyModel], Dict[str, PolyModel]],
    datasets: Dict[str, IdData],
    *,
    horizon: Optional[int] = None,
    max_lag: int = 25,
    confidence: float = 0.99,
) -> ModelComparison:
    """Scores every model on every data set, the thesis' Table 5.15: the fit % of
    :func:`compare` (simulation by default, ``horizon``-step prediction otherwise) per data
    set, each model's AIC and FPE, and the residual verdicts of :func:`resid` (whiteness and
    independence of the one-step errors, ``max_lag`` and ``confidence`` as there) per data set.

    ``models`` is a list (rows named after their structure in MATLAB's style, ``ARMAX4342``,
    ``BJ23221``; repeated names get ``#2``, ``#3``) or a dict of name -> model; ``datasets``
    a dict of name -> :class:`IdData` (columns in the order given), for example
    ``{"PRBS": val, "square": val_sq, "estimation": est}``. Every model must be compatible with
    every data set (:func:`check_compatible`). A model whose simulation diverges on a data set
    gets no fit there (``None``, with the reason in ``note``) instead of failing the table."""
    items: List[Tuple[Optional[str], Any]]
    if isinstance(models, dict):
        items = list(models.items())
        for k, _ in items:
            if not isinstance(k, str) or not k:
                raise InvalidParameterError(f"model name {k!r}: must be a non-empty string")
    elif isinstance(models, (list, tuple)):
        items = [(None, m) for m in models]
    else:
        raise InvalidParameterError(
            f"models: expected a list of PolyModel or a dict name -> PolyModel, got {type(models).__name__}"
        )
    if not items:
        raise InvalidParameterError("models: at least one model is needed")
    if not isinstance(datasets, dict) or not datasets:
        raise InvalidParameterError("datasets: expected a non-empty dict name -> IdData")
    for size, what in ((len(items), "models"), (len(datasets), "data sets")):
        if size > MAX_COMPARE:
            err = ResourceLimitError(f"{size} {what}: at most {MAX_COMPARE} per comparison")
            err.what, err.requested, err.limit = what, size, MAX_COMPARE
            raise err
    cols: List[Tuple[str, IdData]] = []
    for k, v in datasets.items():
        if not isinstance(k, str) or not k:
            raise InvalidParameterError(f"data set name {k!r}: must be a non-empty string")
        cols.append((k, _check_data(v, f"datasets[{k!r}]")))
    h = None if horizon is None else _order(horizon, "horizon", MAX_HORIZON)
    if h == 0:
        raise InvalidParameterError("horizon = 0: must be >= 1 or None (simulation)")
    ml = _order(max_lag, "max_lag", MAX_HORIZON)
    if ml == 0:
        raise InvalidParameterError("max_lag = 0: must be >= 1")
    conf = positive(confidence, "confidence")
    if not conf < 1.0:
        raise InvalidParameterError(f"confidence = {confidence!r}: must be in (0, 1)")
    checked = [(k, _check_model(m)) for k, m in items]
    for _, m in checked:
        for _, data in cols:
            check_compatible(m, data)
    seen: Dict[str, int] = {}
    rows = []
    for given, m in checked:
        base = given if given is not None else _structure_name(m)
        seen[base] = seen.get(base, 0) + 1
        name = base if seen[base] == 1 else f"{base}#{seen[base]}"
        row: Dict[str, Any] = {
            "name": name,
            "method": m.method,
            "structure": m._orders(),
            "n_params": int(m.params.size),
            "aic": m.aic if math.isfinite(m.aic) else None,
            "fpe": m.fpe if math.isfinite(m.fpe) else None,
            "fit": {},
            "white": {},
            "independent": {},
            "p_white": {},
            "p_indep": {},
            "note": {},
        }
        for c, data in cols:
            try:
                fits = compare(m, data, horizon=h)
                fl = fits if isinstance(fits, list) else [fits]
                row["fit"][c] = float(np.mean([float(x) for x in fl]))
            except UnstableSimulationError as exc:
                row["fit"][c] = None
                row["note"][c] = f"no fit: {exc}"
            try:
                r = resid(m, data, max_lag=ml, confidence=conf)
                row["white"][c], row["independent"][c] = r.white, r.independent
                row["p_white"][c] = r.p_white if math.isfinite(r.p_white) else None
                pi = [p for p in r.p_indep if math.isfinite(p)]
                row["p_indep"][c] = min(pi) if pi else None
            except UnstableSimulationError as exc:
                row["white"][c], row["independent"][c] = False, False
                row["p_white"][c], row["p_indep"][c] = None, None
                row["note"][c] = (row["note"].get(c, "") + "; " if c in row["note"] else "") + f"no residual test: {exc}"
        rows.append(row)
    return ModelComparison(rows, [c for c, _ in cols], h, ml, conf)


def prbs(nbits: int, n_samples: Optional[int] = None, clock: int = 1, amplitude: float = 1.0, state: int = 1) -> np.ndarray:
    """Maximal-length pseudo-random binary sequence of ``+-amplitude``.

    ``nbits`` 2..20 gives period ``2^nbits - 1`` register steps; every step is held for
    ``clock`` samples; ``n_samples`` defaults to one period (``(2^nbits - 1) * clock``);
    ``state`` is the non-zero start value of the register (a seed: different states give
    shifted sequences).
    """
    nb = nonneg_int(nbits, "nbits")
    if not 2 <= nb <= 20:
        raise InvalidParameterError(f"nbits = {nbits!r}: must be in 2..20")
    ck = _order(clock, "clock", MAX_SAMPLES)
    if ck == 0:
        raise InvalidParameterError("clock = 0: must be >= 1")
    st = nonneg_int(state, "state")
    if not 1 <= st < 2**nb:
        raise InvalidParameterError(f"state = {state!r}: must be in 1..{2**nb - 1} (a non-zero {nb}-bit register)")
    amp = positive(amplitude, "amplitude")
    n = (2**nb - 1) * ck if n_samples is None else nonneg_int(n_samples, "n_samples")
    if n > MAX_SAMPLES:
        err = ResourceLimitError(f"n_samples = {n}: at most {MAX_SAMPLES} samples are generated")
        err.what, err.requested, err.limit = "n_samples", n, MAX_SAMPLES
        raise err
    return _core.prbs(nb, ck, amp, n, st)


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
    return PrbsDesign(
        _core.prbs_design(
            positive(tau_min, "tau_min"), positive(tau_max, "tau_max"), positive(ts, "ts"), positive(ratio, "ratio")
        )
    )


def excitation_order(u: Any, max_order: Optional[int] = None) -> int:
    """Persistent-excitation order of a signal: the largest n for which the n x n sample
    covariance of ``[u(t), ..., u(t-n+1)]`` is numerically non-singular (mean not removed),
    searched up to ``max_order`` (default ``min(N/3, 50)``)."""
    x = as_float_array(u, "u", ndim=1, min_len=1)
    mo = None if max_order is None else _order(max_order, "max_order", MAX_ORDER)
    return int(_core.excitation_order(x, mo))


# -- frequency domain -------------------------------------------------------------------------
# Responses of identified models with their uncertainty, non-parametric estimates from data,
# continuous/discrete conversion, loop margins and the model-comparison table. Frequencies are
# in rad/s throughout (``w``); the core works in rad/sample (``w * ts``).

#: Largest number of frequencies of one evaluation (the core's limit).
MAX_FREQS = 1_000_000

#: Largest number of Monte Carlo draws of :meth:`PolyModel.freqresp`.
MAX_DRAWS = 100_000

#: Coefficients below this fraction of a polynomial's largest one are dropped at its leading end
#: by :func:`c2d` and :meth:`PolyModel.d2c` (rounding left by a zero at z = -1 or a delay).
POLY_RTOL = 1e-12


def _freq_grid(w: Any, ts: float) -> np.ndarray:
    """The grid in rad/s: ``None`` gives 200 log-spaced points from 1e-3 of the Nyquist
    frequency ``pi / ts`` to it; otherwise 0 <= w <= pi / ts (1-D, finite)."""
    nyq = math.pi / ts
    if w is None:
        return np.logspace(math.log10(nyq) - 3.0, math.log10(nyq), 200)
    arr = as_float_array(w, "w", ndim=1, min_len=1)
    if arr.size > MAX_FREQS:
        err = ResourceLimitError(f"w: {arr.size} frequencies, at most {MAX_FREQS} are supported")
        err.what, err.requested, err.limit = "w", arr.size, MAX_FREQS
        raise err
    if float(arr.min()) < 0.0 or float(arr.max()) > nyq * (1.0 + 1e-12):
        raise InvalidParameterError(
            f"w: frequencies must lie in [0, pi/ts] = [0, {nyq:.6g}] rad/s, got {arr.min():.6g}..{arr.max():.6g}"
        )
    return arr


def _norm_w(w: np.ndarray, ts: float) -> np.ndarray:
    return np.ascontiguousarray(np.minimum(w * ts, math.pi))


def _model_parts(model: "PolyModel") -> Dict[str, Any]:
    """The polynomials of ``G_i = B_i / (A F_i)`` and where their coefficients sit in
    ``model.params`` (order a, b, c, d, f); a model without ``f`` has ``F_i = 1``."""
    na = model.na
    nbl, nkl = list(model._nb), list(model._nk)
    b_off, off = [], na
    for n in nbl:
        b_off.append(off)
        off += n
    for name in ("c", "d"):
        poly = getattr(model, name, None)
        if poly is not None:
            off += max(len(np.atleast_1d(poly)) - 1, 0)
    f = getattr(model, "f", None)
    if f is None:
        f_rows = [np.ones(1) for _ in nbl]
        f_off = [off] * len(nbl)
    else:
        f2 = np.atleast_2d(np.asarray(f, dtype=float))
        nf = getattr(model, "nf", None)
        if nf is None:
            nfl = [f2.shape[1] - 1] * f2.shape[0]
        else:
            nfl = [int(v) for v in (nf if isinstance(nf, (list, tuple, np.ndarray)) else [nf] * f2.shape[0])]
        f_rows, f_off = [], []
        for i, n in enumerate(nfl):
            f_rows.append(np.ascontiguousarray(f2[i, : n + 1]))
            f_off.append(off)
            off += n
    return {
        "a": np.ascontiguousarray(model.a, dtype=float),
        "b": [np.ascontiguousarray(r, dtype=float) for r in model._b],
        "nb": nbl,
        "nk": nkl,
        "f": f_rows,
        "b_offset": b_off,
        "f_offset": f_off,
        "n_params": off,
    }


def _complex_rows(d: Dict[str, Any], key: str) -> np.ndarray:
    return np.asarray(d[f"{key}_re"]) + 1j * np.asarray(d[f"{key}_im"])


def _check_complex(x: Any, name: str, shape: Optional[Tuple[int, ...]] = None) -> np.ndarray:
    try:
        arr = np.array(x)
    except Exception:
        raise InvalidParameterError(f"{name}: expected a numeric array") from None
    if arr.dtype.kind not in "fciu" or arr.dtype == bool:
        raise InvalidParameterError(f"{name}: expected a numeric array, got dtype {arr.dtype}")
    arr = arr.astype(complex)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.size == 0:
        raise ShapeError(f"{name}: expected shape (n_w,) or (n_inputs, n_w), got {np.shape(x)}")
    if shape is not None and arr.shape != shape:
        raise ShapeError(f"{name}: expected shape {shape}, got {arr.shape}")
    if np.isinf(arr.real).any() or np.isinf(arr.imag).any():
        raise InvalidParameterError(f"{name} must be finite (NaN where not known)")
    if np.nanmax(np.abs(arr), initial=0.0) > MAX_ABS:
        raise InvalidParameterError(f"{name}: magnitudes beyond {MAX_ABS:g} (MAX_ABS) are refused")
    return arr


def _check_real_rows(x: Any, name: str, shape: Tuple[int, ...]) -> np.ndarray:
    arr = as_float_array(x, name, finite=False)
    if arr.ndim == 1 and len(shape) == 2 and shape[0] == 1:
        arr = arr[None, :]
    if arr.shape != shape:
        raise ShapeError(f"{name}: expected shape {shape}, got {arr.shape}")
    if np.isinf(arr).any():
        raise InvalidParameterError(f"{name} must be finite (NaN where not known)")
    if (arr < 0).any():
        raise InvalidParameterError(f"{name}: standard deviations must be >= 0")
    return arr


def _unwrap(ph: np.ndarray) -> np.ndarray:
    """Phase unwrapped along the grid, NaN entries skipped."""
    out = np.full(ph.shape, np.nan)
    for i in range(ph.shape[0]):
        ok = np.isfinite(ph[i])
        if ok.any():
            out[i, ok] = np.unwrap(ph[i, ok])
    return out


def _nan_list(a: np.ndarray) -> Any:
    return [None if not math.isfinite(v) else float(v) for v in a.reshape(-1)] if a.ndim == 1 else [_nan_list(r) for r in a]


def _from_nan_list(v: Any, name: str) -> Any:
    if v is None:
        return None
    if not isinstance(v, list):
        raise InvalidParameterError(f"{name}: expected a list of numbers (null for not known)")
    return np.array(
        [[np.nan if x is None else x for x in r] if isinstance(r, list) else (np.nan if r is None else r) for r in v], dtype=float
    )


class FrequencyResponse:
    """A frequency response with its uncertainty, from a model or estimated from data.

    ``w`` (n_w,) in rad/s; ``response`` complex, one row per input (1-D for one input);
    ``sd`` the standard deviation of the complex estimate ``sqrt(E|G - G0|^2)``; ``sd_mag``
    (units of G) and ``sd_phase`` (rad) those of ``|G|`` and ``arg G``. For a model they come
    from the parameter covariance by first-order propagation (NaN when the covariance is not
    known); for the non-parametric estimates the error is taken as circular complex Gaussian,
    ``sd_mag = sd / sqrt 2`` and ``sd_phase = sd / (sqrt 2 |G|)``. ``coherence`` (0..1) and
    ``noise_spectrum`` (units of y^2 per rad/sample) come with the estimates from data.
    Frequencies where the input carried no power hold NaN (``valid`` is False there).
    ``method`` says where it came from (``model``, ``spa``, ``etfe``, ``h1``, ``indirect``);
    ``mc_sd_mag`` / ``mc_sd_phase`` hold a Monte Carlo check when one was asked for.
    """

    def __init__(
        self,
        w: Any,
        response: Any,
        ts: float,
        *,
        method: str = "model",
        sd: Any = None,
        sd_mag: Any = None,
        sd_phase: Any = None,
        coherence: Any = None,
        noise_spectrum: Any = None,
        mc_sd_mag: Any = None,
        mc_sd_phase: Any = None,
        input_names: Optional[Sequence[str]] = None,
        output_name: str = "y",
        info: Optional[Dict[str, Any]] = None,
    ) -> None:
        self.ts = positive(ts, "ts")
        self.w = as_float_array(w, "w", ndim=1, min_len=1)
        if (self.w < 0).any():
            raise InvalidParameterError("w: frequencies must be >= 0 rad/s")
        nw = self.w.size
        g = _check_complex(response, "response")
        if g.shape[1] != nw:
            raise ShapeError(f"response: {g.shape[1]} frequencies for {nw} values of w")
        self._g = g
        shape = g.shape
        if not isinstance(method, str) or method not in ("model", "spa", "etfe", "h1", "indirect"):
            raise InvalidParameterError(f"method = {method!r}: must be one of 'model', 'spa', 'etfe', 'h1', 'indirect'")
        self.method = method
        nan = np.full(shape, np.nan)
        self._sd = nan.copy() if sd is None else _check_real_rows(sd, "sd", shape)
        mag = np.abs(g)
        with np.errstate(divide="ignore", invalid="ignore"):
            self._sd_mag = self._sd / math.sqrt(2.0) if sd_mag is None else _check_real_rows(sd_mag, "sd_mag", shape)
            if sd_phase is None:
                self._sd_phase = np.where(mag > 0, self._sd / (math.sqrt(2.0) * np.where(mag > 0, mag, 1.0)), np.nan)
            else:
                self._sd_phase = _check_real_rows(sd_phase, "sd_phase", shape)
        if sd is None and sd_mag is not None:
            with np.errstate(invalid="ignore"):
                self._sd = math.sqrt(2.0) * self._sd_mag
        self.coherence = (
            None if coherence is None else _check_real_rows(as_float_array(coherence, "coherence"), "coherence", (1, nw))[0]
        )
        if self.coherence is not None and (self.coherence > 1.0 + 1e-12).any():
            raise InvalidParameterError("coherence must lie in [0, 1]")
        self.noise_spectrum = None if noise_spectrum is None else _check_real_rows(noise_spectrum, "noise_spectrum", (1, nw))[0]
        self._mc_sd_mag = None if mc_sd_mag is None else _check_real_rows(mc_sd_mag, "mc_sd_mag", shape)
        self._mc_sd_phase = None if mc_sd_phase is None else _check_real_rows(mc_sd_phase, "mc_sd_phase", shape)
        nu = shape[0]
        if input_names is None:
            self.input_names = [f"u{i}" for i in range(nu)]
        else:
            if isinstance(input_names, str) or not isinstance(input_names, (list, tuple)):
                raise InvalidParameterError(f"input_names = {input_names!r}: expected a list of {nu} names")
            names = list(input_names)
            if len(names) != nu or not all(isinstance(x, str) and x for x in names):
                raise ShapeError(f"input_names: {nu} non-empty strings expected, got {names!r}")
            self.input_names = names
        if not isinstance(output_name, str) or not output_name:
            raise InvalidParameterError(f"output_name = {output_name!r}: must be a non-empty string")
        self.output_name = output_name
        if info is not None and not isinstance(info, dict):
            raise InvalidParameterError(f"info = {info!r}: must be a dict")
        self.info: Dict[str, Any] = dict(info or {})

    def _out(self, a: Optional[np.ndarray]) -> Any:
        if a is None:
            return None
        return a[0].copy() if a.shape[0] == 1 else a.copy()

    @property
    def n_inputs(self) -> int:
        return int(self._g.shape[0])

    @property
    def response(self) -> np.ndarray:
        return self._out(self._g)

    @property
    def sd(self) -> np.ndarray:
        return self._out(self._sd)

    @property
    def sd_mag(self) -> np.ndarray:
        return self._out(self._sd_mag)

    @property
    def sd_phase(self) -> np.ndarray:
        return self._out(self._sd_phase)

    @property
    def mc_sd_mag(self) -> Optional[np.ndarray]:
        return self._out(self._mc_sd_mag)

    @property
    def mc_sd_phase(self) -> Optional[np.ndarray]:
        return self._out(self._mc_sd_phase)

    @property
    def valid(self) -> np.ndarray:
        """True where the estimate exists (the input carried power there)."""
        return self._out(np.isfinite(self._g.real) & np.isfinite(self._g.imag))

    @property
    def mag(self) -> np.ndarray:
        return self._out(np.abs(self._g))

    @property
    def mag_db(self) -> np.ndarray:
        """``20 log10 |G|``; |G| = 0 reads as the float64 floor (about -6400 dB), never -inf."""
        return self._out(20.0 * np.log10(np.maximum(np.abs(self._g), 5e-324)))

    @property
    def phase_deg(self) -> np.ndarray:
        """Phase in degrees, unwrapped along the grid."""
        return self._out(np.degrees(_unwrap(np.angle(self._g))))

    def _sd_mag_db(self) -> np.ndarray:
        mag = np.abs(self._g)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(mag > 0, (20.0 / math.log(10.0)) * self._sd_mag / np.where(mag > 0, mag, 1.0), np.nan)

    @property
    def sd_mag_db(self) -> np.ndarray:
        """Linearised standard deviation of the magnitude in dB, ``(20 / ln 10) sd_mag / |G|``."""
        return self._out(self._sd_mag_db())

    def bode(self, k: float = 3.0) -> Dict[str, Any]:
        """Bode data with ``+-k`` standard-deviation bands: ``w`` (rad/s), ``mag_db``,
        ``phase_deg`` and ``mag_db_lo/hi`` (``mag_db -+ k sd_mag_db``, the linearised band in dB),
        ``phase_deg_lo/hi`` (``phase_deg -+ k sd_phase`` in degrees)."""
        kk = float(k) if isinstance(k, (int, float, np.integer, np.floating)) and not isinstance(k, bool) else -1.0
        if not (math.isfinite(kk) and kk >= 0.0):
            raise InvalidParameterError(f"k = {k!r}: must be a finite number >= 0")
        mdb = 20.0 * np.log10(np.maximum(np.abs(self._g), 5e-324))
        ph = np.degrees(_unwrap(np.angle(self._g)))
        smdb = self._sd_mag_db()
        sph = np.degrees(self._sd_phase)
        return {
            "w": self.w.copy(),
            "mag_db": self._out(mdb),
            "phase_deg": self._out(ph),
            "mag_db_lo": self._out(mdb - kk * smdb),
            "mag_db_hi": self._out(mdb + kk * smdb),
            "phase_deg_lo": self._out(ph - kk * sph),
            "phase_deg_hi": self._out(ph + kk * sph),
            "k": kk,
        }

    def plot(self, ax: Any = None) -> Any:
        """Bode magnitude and phase with the +-3 sd band, and the coherence of an estimate from data (see :func:`quadid.plot.bode`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        return (
            f"FrequencyResponse({self.method}, {self.w.size} frequencies {self.w.min():.4g}..{self.w.max():.4g} rad/s, "
            f"{self.output_name!r} <- {self.input_names!r})"
        )

    def to_dict(self) -> Dict[str, Any]:
        def opt(a: Optional[np.ndarray]) -> Any:
            return None if a is None else _nan_list(a)

        return {
            "schema": "quadid/1",
            "kind": "frequency_response",
            "method": self.method,
            "ts": self.ts,
            "w": self.w.tolist(),
            "response_re": _nan_list(self._g.real),
            "response_im": _nan_list(self._g.imag),
            "sd": _nan_list(self._sd),
            "sd_mag": _nan_list(self._sd_mag),
            "sd_phase": _nan_list(self._sd_phase),
            "coherence": opt(self.coherence),
            "noise_spectrum": opt(self.noise_spectrum),
            "mc_sd_mag": opt(self._mc_sd_mag),
            "mc_sd_phase": opt(self._mc_sd_phase),
            "input_names": self.input_names,
            "output_name": self.output_name,
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "FrequencyResponse":
        """Rebuilds a response from :meth:`to_dict`, validated like the constructor."""
        if not isinstance(d, dict):
            raise InvalidParameterError(f"d: expected a dict from FrequencyResponse.to_dict(), got {type(d).__name__}")
        for key in ("w", "ts", "response_re", "response_im"):
            if key not in d:
                raise InvalidParameterError(f"d: missing key {key!r} (not a FrequencyResponse.to_dict())")
        re, im = _from_nan_list(d["response_re"], "response_re"), _from_nan_list(d["response_im"], "response_im")
        if re is None or im is None or re.shape != im.shape:
            raise ShapeError("response_re and response_im must have the same shape")
        return cls(
            d["w"],
            re + 1j * im,
            d["ts"],
            method=d.get("method", "model"),
            sd=_from_nan_list(d.get("sd"), "sd"),
            sd_mag=_from_nan_list(d.get("sd_mag"), "sd_mag"),
            sd_phase=_from_nan_list(d.get("sd_phase"), "sd_phase"),
            coherence=_from_nan_list(d.get("coherence"), "coherence"),
            noise_spectrum=_from_nan_list(d.get("noise_spectrum"), "noise_spectrum"),
            mc_sd_mag=_from_nan_list(d.get("mc_sd_mag"), "mc_sd_mag"),
            mc_sd_phase=_from_nan_list(d.get("mc_sd_phase"), "mc_sd_phase"),
            input_names=d.get("input_names"),
            output_name=d.get("output_name", "y"),
            info=d.get("info"),
        )


def _cov_known(model: "PolyModel") -> bool:
    return bool(np.isfinite(model.cov).all())


def _model_response(model: "PolyModel", wn: np.ndarray, with_cov: bool) -> Dict[str, Any]:
    p = _model_parts(model)
    cov = np.ascontiguousarray(model.cov) if with_cov else None
    return _core.freq_poly_response(
        p["a"], p["b"], p["nb"], p["nk"], p["f"], p["b_offset"], p["f_offset"], int(p["n_params"]), wn, cov
    )


def freqresp(model: "PolyModel", w: Any = None, *, mc: Optional[int] = None, seed: int = 0) -> FrequencyResponse:
    """Response ``G_i(e^{i w ts}) = B_i / (A F_i)`` of every input on ``w`` (rad/s, default 200
    log-spaced points up to the Nyquist frequency ``pi / ts``) with first-order standard
    deviations from the parameter covariance (NaN when the model has none). ``mc = n`` also
    draws ``n`` parameter vectors from ``N(params, cov)`` with a generator seeded by ``seed``
    (echoed in ``info["mc_seed"]``) and reports their spread as ``mc_sd_mag`` / ``mc_sd_phase``.
    A pole on the unit circle at a grid frequency is refused (the response is infinite there)."""
    model = _check_model(model)
    wg = _freq_grid(w, model.ts)
    wn = _norm_w(wg, model.ts)
    known = _cov_known(model)
    d = _model_response(model, wn, known)
    g = _complex_rows(d, "g")
    info: Dict[str, Any] = {"cov_known": known}
    kw: Dict[str, Any] = {}
    if known:
        kw = {"sd": np.sqrt(np.asarray(d["var_re"]) + np.asarray(d["var_im"])), "sd_mag": d["sd_mag"], "sd_phase": d["sd_phase"]}
    if mc is not None:
        n = _order(mc, "mc", MAX_DRAWS)
        s = nonneg_int(seed, "seed")
        if s >= 2**64:
            raise InvalidParameterError(f"seed = {seed!r}: must be < 2**64")
        if not known:
            raise InvalidParameterError("mc: the model has no parameter covariance to draw from")
        p = _model_parts(model)
        r = _core.freq_poly_response_mc(
            p["a"],
            p["b"],
            p["nb"],
            p["nk"],
            p["f"],
            p["b_offset"],
            p["f_offset"],
            model.params.copy(),
            wn,
            np.ascontiguousarray(model.cov),
            n,
            s,
        )
        kw.update(mc_sd_mag=r["sd_mag"], mc_sd_phase=r["sd_phase"])
        info.update(mc_draws=int(r["n_draws"]), mc_seed=int(r["seed"]))
    return FrequencyResponse(
        wg, g, model.ts, method="model", input_names=model.input_names, output_name=model.output_name, info=info, **kw
    )


def _single_record(data: IdData, what: str) -> Tuple[np.ndarray, np.ndarray]:
    data = _check_data(data)
    _check_magnitude(data)
    if data.n_experiments != 1:
        raise ShapeError(f"{what} works on one experiment; this data has {data.n_experiments} (use data.experiment(i))")
    return data._y[0], data._u[0]


def spa(data: IdData, gamma: Optional[int] = None, window: str = "hann", w: Any = None) -> FrequencyResponse:
    """Blackman-Tukey spectral analysis of one experiment (SISO or MISO): covariances of the
    mean-removed signals, a lag window of width ``gamma`` (default ``min(N // 10, 30)``, at
    least 2; ``window`` ``"hann"``, ``"bartlett"`` or ``"parzen"``), ``G = Phi_yu Phi_uu^-1``
    on ``w`` (rad/s, default 128 points linearly up to ``pi / ts``), the noise spectrum and the
    multiple coherence, and the asymptotic band ``E|G_i - G_i0|^2 = (C_W / N) Phi_v
    [Phi_uu^-1]_ii`` with ``C_W = sum W(tau)^2`` (valid for ``gamma << N``; the lag window also
    biases the estimate by smoothing over about ``2 pi / gamma`` rad/sample)."""
    y, u = _single_record(data, "spa")
    n = y.size
    if gamma is None:
        g = max(2, min(n // 10, 30))
    else:
        g = _order(gamma, "gamma", 100_000)
    if not isinstance(window, str):
        raise InvalidParameterError(f"window = {window!r}: must be 'hann', 'bartlett' or 'parzen'")
    wg = np.linspace(math.pi / data.ts / 128, math.pi / data.ts, 128) if w is None else _freq_grid(w, data.ts)
    d = _core.freq_spa(y, np.ascontiguousarray(u.T), _norm_w(wg, data.ts), g, window)
    return FrequencyResponse(
        wg,
        _complex_rows(d, "g"),
        data.ts,
        method="spa",
        sd=d["sd"],
        coherence=d["coherence"],
        noise_spectrum=d["phi_v"],
        input_names=data.input_names,
        output_name=data.output_names[0],
        info={"gamma": int(d["gamma"]), "window": window, "c_w": float(d["c_w"]), "n": int(n)},
    )


def etfe(data: IdData, smoothing: Optional[int] = None) -> FrequencyResponse:
    """Empirical transfer-function estimate ``Y_k / U_k`` of one single-input experiment on the
    DFT frequencies ``2 pi k / (N ts)``, k = 1..N/2 (means removed), smoothed over ``2M + 1``
    neighbouring bins with Hann weights (``smoothing = M``, default ``min(16, N // 8)``) as a
    weighted least-squares fit; its band comes from the weighted residual with its exact degrees
    of freedom (NaN where there are none, e.g. a single-tone input)."""
    y, u = _single_record(data, "etfe")
    if u.shape[1] != 1:
        raise ShapeError(f"etfe: one input expected, the data has {u.shape[1]} (use spa for several inputs)")
    m = max(1, min(16, y.size // 8)) if smoothing is None else _order(smoothing, "smoothing", MAX_HORIZON)
    d = _core.freq_etfe(y, np.ascontiguousarray(u[:, 0]), m)
    return FrequencyResponse(
        np.asarray(d["w"]) / data.ts,
        _complex_rows(d, "g"),
        data.ts,
        method="etfe",
        sd=d["sd"],
        noise_spectrum=d["phi_v"],
        input_names=data.input_names,
        output_name=data.output_names[0],
        info={"smoothing": m, "n": int(y.size)},
    )


def _welch_frf(
    r: np.ndarray,
    u: np.ndarray,
    y: np.ndarray,
    ts: float,
    nperseg: Optional[int],
    window: str,
    noverlap: Optional[int],
    detrend: str,
) -> Dict[str, Any]:
    n = y.size
    ps = max(8, min(256, n // 8)) if nperseg is None else _order(nperseg, "nperseg", 1 << 26)
    no = None if noverlap is None else _order(noverlap, "noverlap", 1 << 26)
    if not isinstance(window, str):
        raise InvalidParameterError(f"window = {window!r}: must be a window name such as 'hann'")
    if not isinstance(detrend, str):
        raise InvalidParameterError(f"detrend = {detrend!r}: must be 'constant', 'linear' or 'none'")
    return _core.freq_reference(r, u, y, 1.0 / ts, window, ps, no, None, detrend)


def h1(
    data: IdData, nperseg: Optional[int] = None, window: str = "hann", noverlap: Optional[int] = None, detrend: str = "constant"
) -> FrequencyResponse:
    """H1 estimate ``G = P_uy / P_uu`` of one single-input open-loop experiment from Welch cross
    spectra (segments of ``nperseg`` samples, default ``min(256, N // 8)``, half overlap, window
    and detrending as :func:`quadid.vibration.welch`), with the coherence
    ``|P_uy|^2 / (P_uu P_yy)`` and the band ``E|G - G0|^2 = P_vv / (n_eff P_uu)``
    (``n_eff`` the equivalent number of averages). Biased in closed loop, where the input is
    correlated with the noise: use :func:`closed_loop_frf` there."""
    y, u = _single_record(data, "h1")
    if u.shape[1] != 1:
        raise ShapeError(f"h1: one input expected, the data has {u.shape[1]}")
    uc = np.ascontiguousarray(u[:, 0])
    d = _welch_frf(uc, uc, y, data.ts, nperseg, window, noverlap, detrend)
    return FrequencyResponse(
        2.0 * math.pi * np.asarray(d["freqs"]),
        _complex_rows(d, "g"),
        data.ts,
        method="h1",
        sd=d["sd"],
        coherence=d["coh_ry"],
        input_names=data.input_names,
        output_name=data.output_names[0],
        info={"n_segments": int(d["n_segments"]), "n_eff": float(d["n_eff"]), "nperseg": int(d["nperseg"]), "window": window},
    )


def closed_loop_frf(
    data: IdData,
    reference: Any,
    nperseg: Optional[int] = None,
    window: str = "hann",
    noverlap: Optional[int] = None,
    detrend: str = "constant",
) -> FrequencyResponse:
    """Indirect estimate of the plant ``G = P_ry / P_ru`` of a closed-loop experiment with a
    known reference or excitation ``reference`` (N,) uncorrelated with the noise, ``data`` the
    plant input ``u`` and output ``y``. The band ``E|G - G0|^2 = P_rr P_vv / (n_eff |P_ru|^2)``
    with ``P_vv`` the spectrum of ``y - G u``; ``coherence`` is ``|P_ry|^2 / (P_rr P_yy)`` and
    ``info["coherence_ru"]`` the reference-to-input one. Welch options as :func:`h1`."""
    y, u = _single_record(data, "closed_loop_frf")
    if u.shape[1] != 1:
        raise ShapeError(f"closed_loop_frf: one input expected, the data has {u.shape[1]}")
    r = as_float_array(reference, "reference", ndim=1)
    if r.size != y.size:
        raise ShapeError(f"reference: {y.size} samples expected (as the data), got {r.size}")
    d = _welch_frf(r, np.ascontiguousarray(u[:, 0]), y, data.ts, nperseg, window, noverlap, detrend)
    return FrequencyResponse(
        2.0 * math.pi * np.asarray(d["freqs"]),
        _complex_rows(d, "g"),
        data.ts,
        method="indirect",
        sd=d["sd"],
        coherence=d["coh_ry"],
        input_names=data.input_names,
        output_name=data.output_names[0],
        info={
            "n_segments": int(d["n_segments"]),
            "n_eff": float(d["n_eff"]),
            "nperseg": int(d["nperseg"]),
            "window": window,
            "coherence_ru": [float(v) for v in d["coh_ru"]],
        },
    )


def _input_index(model: "PolyModel", input: Any) -> int:
    i = nonneg_int(input, "input")
    if i >= model.n_inputs:
        raise InvalidParameterError(f"input = {input!r}: the model has {model.n_inputs} input(s)")
    return i


def _tf_z(model: "PolyModel", i: int) -> Tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of input i in positive powers of z, of equal length:
    ``B_i(z^-1) / (A(z^-1) F_i(z^-1))`` multiplied through by ``z^(L-1)``."""
    p = _model_parts(model)
    den = np.convolve(p["a"], p["f"][i])
    num = np.asarray(p["b"][i], dtype=float)
    L = max(len(den), len(num))
    return np.pad(num, (0, L - len(num))), np.pad(den, (0, L - len(den)))


def _to_control(model: "PolyModel") -> Any:
    """A python-control discrete TransferFunction (``dt = ts``) of ``B_i / (A F_i)``, one column
    per input for MISO."""
    import control

    model = _check_model(model)
    cols = [_tf_z(model, i) for i in range(model.n_inputs)]
    if model.n_inputs == 1:
        return control.tf(list(cols[0][0]), list(cols[0][1]), model.ts)
    return control.tf([[list(c[0]) for c in cols]], [[list(c[1]) for c in cols]], model.ts)


def _trim_leading(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, dtype=float)
    peak = float(np.max(np.abs(c))) if c.size else 0.0
    k = 0
    while k < c.size - 1 and abs(c[k]) <= POLY_RTOL * peak:
        k += 1
    return c[k:]


def _check_method(method: Any) -> str:
    if not isinstance(method, str) or method not in ("zoh", "tustin"):
        raise InvalidParameterError(f"method = {method!r}: must be 'zoh' or 'tustin'")
    return method


def _d2c(model: "PolyModel", method: str = "zoh", input: int = 0) -> Any:
    """Continuous transfer function of input ``input`` (a python-control TransferFunction).

    ``zoh``: the inverse of a zero-order-hold discretisation through the matrix logarithm of the
    augmented state-space matrix ``[[A_d, B_d], [0, I]] = expm([[A_c, B_c], [0, 0]] ts)``; poles on
    the negative real axis or at z = 0 (a delay beyond the hold's one sample) have no real
    logarithm and are refused. ``tustin``: ``z = (1 + s ts/2) / (1 - s ts/2)`` substituted
    exactly (delays included); a pole at z = -1 is refused. Leading coefficients below
    ``POLY_RTOL`` of the largest are dropped (a zero at z = -1 maps to infinity)."""
    import control
    from scipy import linalg, signal

    model = _check_model(model)
    method = _check_method(method)
    i = _input_index(model, input)
    num, den = _tf_z(model, i)
    ts = model.ts
    if not np.any(num):
        return control.tf([0.0], [1.0])
    if method == "zoh":
        # strip common factors z (trailing zeros of both in positive powers)
        while len(den) > 1 and den[-1] == 0.0 and num[-1] == 0.0:
            num, den = num[:-1], den[:-1]
        poles = np.roots(den) if len(den) > 1 else np.array([])
        bad = [p for p in poles if abs(p.imag) <= 1e-12 * max(1.0, abs(p)) and p.real <= 0.0]
        if bad:
            raise InvalidParameterError(
                f"d2c(method='zoh'): pole {complex(bad[0]).real:.6g} of the discrete model lies on the non-positive real axis "
                "(a delay of more than one sample, or a pole with no real logarithm); use method='tustin' or remove the delay"
            )
        # a delay of one sample is a zero leading numerator coefficient, which scipy's
        # normalisation warns about; it is exact here (and the result is trimmed by POLY_RTOL)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", signal.BadCoefficients)
            a_d, b_d, c_d, d_d = signal.tf2ss(num, den)
        n = a_d.shape[0]
        if n == 0:
            return control.tf([float(d_d[0, 0])], [1.0])
        m = np.zeros((n + 1, n + 1))
        m[:n, :n], m[:n, n:] = a_d, b_d
        m[n, n] = 1.0
        lg = linalg.logm(m)
        if np.iscomplexobj(lg):
            if np.max(np.abs(lg.imag)) > 1e-9 * max(1.0, float(np.max(np.abs(lg.real)))):
                raise InvalidParameterError("d2c(method='zoh'): the model has no real continuous-time equivalent")
            lg = lg.real
        lg = lg / ts
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", signal.BadCoefficients)
            nc, dc = signal.ss2tf(lg[:n, :n], lg[:n, n:], c_d, d_d)
        nc, dc = _trim_leading(np.atleast_2d(nc)[0]), np.asarray(dc, dtype=float)
    else:
        # z = (1 + h s) / (1 - h s): multiply through by (1 - h s)^(L-1)
        h = ts / 2.0
        L = len(den) - 1
        P = np.poly1d([h, 1.0])
        M = np.poly1d([-h, 1.0])

        def sub(c: np.ndarray) -> np.ndarray:
            acc = np.poly1d([0.0])
            for k, ck in enumerate(c):
                acc = acc + P ** (L - k) * M**k * float(ck)
            return np.atleast_1d(acc.coeffs).astype(float)

        nc, dc = sub(num), sub(den)
        L2 = max(len(nc), len(dc))
        nc, dc = np.pad(nc, (L2 - len(nc), 0)), np.pad(dc, (L2 - len(dc), 0))
        dc = _trim_leading(dc)
        if len(dc) < L2 and np.polyval(den, -1.0) == 0.0:
            raise InvalidParameterError("d2c(method='tustin'): a pole at z = -1 maps to infinity")
        nc = _trim_leading(nc)
    lead = dc[0]
    if not (math.isfinite(lead) and lead != 0.0):
        raise InvalidParameterError("d2c: the continuous denominator is degenerate")
    nc, dc = nc / lead, dc / lead
    if not (np.isfinite(nc).all() and np.isfinite(dc).all()):
        raise InvalidParameterError("d2c: the continuous coefficients exceed the float64 range")
    return control.tf(list(nc), list(dc))


def c2d(sys: Any, ts: float, method: str = "zoh", *, input_name: str = "u0", output_name: str = "y") -> "PolyModel":
    """Discretises a continuous SISO transfer function (a python-control TransferFunction with
    ``dt = 0``, or a ``(num, den)`` pair of coefficient lists in descending powers of s) at
    sample time ``ts`` by ``method`` ``"zoh"`` or ``"tustin"`` (scipy's ``cont2discrete``, the
    bilinear transform for tustin) into a :class:`PolyModel` ``A(q) y = B(q) u`` (no noise
    statistics; ``info["c2d"]`` records the method). Leading numerator coefficients below
    ``POLY_RTOL`` of the largest become delay zeros ``nk``."""
    from scipy import signal

    ts = positive(ts, "ts")
    method = _check_method(method)
    if isinstance(sys, tuple) and len(sys) == 2:
        num = as_float_array(sys[0], "num", ndim=1, min_len=1)
        den = as_float_array(sys[1], "den", ndim=1, min_len=1)
    elif hasattr(sys, "num") and hasattr(sys, "den") and hasattr(sys, "dt"):
        if getattr(sys, "ninputs", 1) != 1 or getattr(sys, "noutputs", 1) != 1:
            raise ShapeError("sys: a SISO transfer function is expected")
        if sys.dt not in (0, None):
            raise InvalidParameterError(f"sys: a continuous system (dt = 0) is expected, got dt = {sys.dt!r}")
        num = as_float_array(np.asarray(sys.num[0][0], dtype=float), "num", ndim=1, min_len=1)
        den = as_float_array(np.asarray(sys.den[0][0], dtype=float), "den", ndim=1, min_len=1)
    else:
        raise InvalidParameterError(
            f"sys: expected a continuous control.TransferFunction or a (num, den) pair, got {type(sys).__name__}"
        )
    den = np.trim_zeros(den, "f")
    num = np.trim_zeros(num, "f")
    if den.size == 0:
        raise InvalidParameterError("den: the denominator is zero")
    if num.size > den.size:
        raise InvalidParameterError(f"sys: improper (numerator degree {num.size - 1} > denominator degree {den.size - 1})")
    if num.size == 0:
        num = np.zeros(1)
    try:
        # scipy's normalisation warns about the ZOH numerator's rounding-level leading term
        # (exactly zero in theory); it is dropped below by POLY_RTOL, so the warning says nothing
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", signal.BadCoefficients)
            nd, dd, _ = signal.cont2discrete((num, den), ts, method="bilinear" if method == "tustin" else "zoh")
    except (ValueError, np.linalg.LinAlgError, OverflowError):
        raise InvalidParameterError(
            f"ts = {ts!r}: the system cannot be discretised at this sample time (its exponential is not finite)"
        ) from None
    nd = np.atleast_2d(np.asarray(nd, dtype=float))[0]
    dd = np.asarray(dd, dtype=float)
    if not (np.isfinite(nd).all() and np.isfinite(dd).all()) or dd[0] == 0.0:
        raise InvalidParameterError("sys: the discretised coefficients are not finite (rescale the system or ts)")
    L = max(nd.size, dd.size)
    nd = np.pad(nd, (L - nd.size, 0)) / dd[0]
    dd = np.pad(dd, (L - dd.size, 0)) / dd[0]
    a = dd.copy()
    a[0] = 1.0
    peak = float(np.max(np.abs(nd)))
    nk = 0
    while nk < nd.size - 1 and abs(nd[nk]) <= POLY_RTOL * peak:
        nk += 1
    b = nd.copy()
    b[:nk] = 0.0
    nb = nd.size - nk if peak > 0 else 0
    if nb == 0:
        b[:] = 0.0
    return PolyModel(
        a,
        b,
        ts,
        na=a.size - 1,
        nb=[nb],
        nk=[nk if nb else 0],
        method="arx",
        input_names=[input_name],
        output_name=output_name,
        info={"c2d": method, "continuous_num": num.tolist(), "continuous_den": den.tolist()},
    )


def _controller_at(controller: Any, z: np.ndarray, ts: float) -> np.ndarray:
    if isinstance(controller, (int, float, np.integer, np.floating)) and not isinstance(controller, bool):
        c = float(controller)
        if not math.isfinite(c) or c == 0.0 or abs(c) > MAX_ABS:
            raise InvalidParameterError(f"controller = {controller!r}: a gain must be finite, non-zero and at most {MAX_ABS:g}")
        return np.full(z.shape, c, dtype=complex)
    if hasattr(controller, "num") and hasattr(controller, "den") and hasattr(controller, "dt"):
        if getattr(controller, "ninputs", 1) != 1 or getattr(controller, "noutputs", 1) != 1:
            raise ShapeError("controller: a SISO transfer function is expected")
        dt = controller.dt
        if dt in (0, None) or dt is True or not same_ts(float(dt), ts):
            raise InvalidParameterError(
                f"controller: a discrete transfer function with dt = ts = {ts:g} s is expected (discretise it with control.c2d), got dt = {dt!r}"
            )
        num = np.asarray(controller.num[0][0], dtype=float)
        den = np.asarray(controller.den[0][0], dtype=float)
        with np.errstate(all="ignore"):
            v = np.polyval(num, z) / np.polyval(den, z)
        if not np.isfinite(v).all():
            raise InvalidParameterError("controller: its response is not finite on the grid (a pole on the unit circle)")
        return v
    raise InvalidParameterError(f"controller = {controller!r}: expected a gain or a discrete control.TransferFunction")


def _margins(model: "PolyModel", controller: Any = 1.0, input: int = 0, n_grid: int = 4000) -> Dict[str, Any]:
    """Crossovers and margins of the loop ``L = C G_i`` (negative feedback, see
    :meth:`PolyModel.margins`)."""
    model = _check_model(model)
    i = _input_index(model, input)
    ts = model.ts
    nyq = math.pi / ts

    def loop(wv: np.ndarray) -> np.ndarray:
        d = _model_response(model, _norm_w(wv, ts), False)
        g = _complex_rows(d, "g")[i]
        return g * _controller_at(controller, np.exp(1j * wv * ts), ts)

    wg = np.logspace(math.log10(nyq) - 5.0, math.log10(nyq), n_grid)
    L = loop(wg)
    lm = np.log(np.maximum(np.abs(L), 1e-300))
    ph = np.unwrap(np.angle(L))

    def refine(fun: Any, lo: float, hi: float) -> float:
        flo = fun(lo)
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            fm = fun(mid)
            if (fm > 0) == (flo > 0):
                lo, flo = mid, fm
            else:
                hi = mid
        return math.sqrt(lo * hi)

    def mag_f(x: float) -> float:
        return float(np.log(max(abs(loop(np.array([x]))[0]), 1e-300)))

    gc = [refine(mag_f, wg[k], wg[k + 1]) for k in np.nonzero(np.diff(np.sign(lm)) != 0)[0]]
    # phase crossovers: the unwrapped phase passes -180 deg + j 360 deg
    shifted = (ph + math.pi) / (2.0 * math.pi)
    pc = []
    for k in np.nonzero(np.floor(shifted[:-1]) != np.floor(shifted[1:]))[0]:
        target = math.floor(max(shifted[k], shifted[k + 1])) * 2.0 * math.pi - math.pi
        base = ph[k]

        def ph_f(x: float, target: float = target, base: float = base, ref: complex = L[k]) -> float:
            val = loop(np.array([x]))[0]
            return base + float(np.angle(val / ref)) - target

        pc.append(refine(ph_f, wg[k], wg[k + 1]))
    out: Dict[str, Any] = {
        "w_gain_crossover": None,
        "phase_margin_deg": None,
        "w_phase_crossover": None,
        "gain_margin": None,
        "gain_margin_db": None,
    }
    if gc:
        wc = gc[0]
        out["w_gain_crossover"] = wc
        ang = math.degrees(float(np.angle(loop(np.array([wc]))[0])))
        out["phase_margin_deg"] = (ang + 180.0 + 180.0) % 360.0 - 180.0
    if pc:
        wp = pc[0]
        mag = abs(loop(np.array([wp]))[0])
        if mag > 0:
            out["w_phase_crossover"] = wp
            out["gain_margin"] = 1.0 / mag
            out["gain_margin_db"] = -20.0 * math.log10(mag)
    out["all_gain_crossovers"] = gc
    out["all_phase_crossovers"] = pc
    return out


def _register_kinds() -> None:
    from .io import register_kind

    register_kind("frequency_response", FrequencyResponse.from_dict)
    register_kind("model_comparison", ModelComparison.from_dict)


_register_kinds()

__all__ += [
    "FrequencyResponse",
    "freqresp",
    "spa",
    "etfe",
    "h1",
    "closed_loop_frf",
    "c2d",
    "MAX_FREQS",
    "MAX_DRAWS",
    "POLY_RTOL",
]
