"""The hostile-input matrix shared by the fuzz tests of every module (tests/test_fuzz_*.py).

A module's fuzz test names each public callable with one valid call (``Entry``); the matrix
then replaces one argument at a time by every hostile value of its category and checks the
contract of the package:

- the call returns, or raises a :class:`quadid.QuadidError` (a typed refusal); any other
  exception (``IndexError``, ``OverflowError``, ``LinAlgError``, a raw ``TypeError``, ...) is a
  failure, and so is :class:`quadid.InternalError` (a caught Rust panic);
- a refusal names what it refused (the message is not empty);
- a result that returns holds no NaN or Inf unless the entry declares where they are allowed
  (``nan_ok``): finite input gives finite output or a typed error;
- the caller's arrays are left exactly as they were (values and flags);
- every case finishes inside the per-case time limit (``pytest-timeout`` guards the whole
  test, a hang fails it).

Hostile values are chosen per category, inferred from the valid value of the argument: arrays
(NaN, Inf, empty, wrong ndim, wrong dtype, transposed, huge magnitudes, strided and read-only
views), integers (negative, zero, huge, 2**64, fractional, bool, NaN), floats (NaN, +-Inf,
negative, zero, 1e300, -1e300, strings), strings (empty, unknown, non-string), paths (empty,
a directory, a device node, a missing folder, a symlink).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

import quadid as qi

#: Cases slower than this are reported as suspected hangs (seconds).
SLOW_CASE_S = 20.0


class Path_(str):
    """Marks a string argument that is a file path (its hostile values are odd paths)."""


@dataclass
class Entry:
    """One public callable with a valid call: ``fn(*args, **kwargs)``."""

    name: str
    fn: Callable[..., Any]
    args: Tuple[Any, ...] = ()
    kwargs: Dict[str, Any] = field(default_factory=dict)
    #: attribute / key paths of the result where NaN or Inf are part of the contract
    nan_ok: Sequence[str] = ()
    #: arguments left out of the matrix, with the reason (e.g. a callback)
    skip: Dict[str, str] = field(default_factory=dict)
    #: extra (argument, value) cases specific to this entry
    extra: Sequence[Tuple[str, Any]] = ()


def _arrays_like(v: np.ndarray) -> List[Tuple[str, Any]]:
    out: List[Tuple[str, Any]] = []
    n = v.shape[0] if v.ndim else 1
    nan = v.astype(float, copy=True)
    if nan.size:
        nan.reshape(-1)[nan.size // 2] = np.nan
        out.append(("nan", nan))
        inf = v.astype(float, copy=True)
        inf.reshape(-1)[0] = np.inf
        out.append(("inf", inf))
        ninf = v.astype(float, copy=True)
        ninf.reshape(-1)[-1] = -np.inf
        out.append(("-inf", ninf))
        out.append(("1e300", np.full(v.shape, 1e300)))
        out.append(("-1e300 alternating", np.where(np.arange(v.size).reshape(v.shape) % 2 == 0, 1e300, -1e300)))
        out.append(("1e-300", np.full(v.shape, 1e-300)))
        out.append(("subnormal", np.full(v.shape, 5e-324)))
        out.append(("1e308 and -1e308", np.where(np.arange(v.size).reshape(v.shape) % 3 == 0, 1e308, -1e308)))
        alln = np.full(v.shape, np.nan)
        out.append(("all nan", alln))
        out.append(("nan first", np.concatenate([[np.nan], v.astype(float).reshape(-1)[1:]]).reshape(v.shape)))
        out.append(("scaled by 1e150", v.astype(float) * 1e150))
        out.append(("negated", -v.astype(float)))
        out.append(("zeros", np.zeros(v.shape)))
        out.append(("constant", np.ones(v.shape)))
    out.append(("empty", np.zeros((0,) + v.shape[1:])))
    out.append(("empty 1-D", np.zeros(0)))
    out.append(("one sample", v[:1].astype(float) if v.ndim else np.zeros(1)))
    out.append(("scalar array", np.float64(1.0)))
    out.append(("3-D", np.zeros((2, 2, 2))))
    if v.ndim == 2:
        out.append(("transposed", np.ascontiguousarray(v.T)))
        out.append(("1-D", v[:, 0].astype(float)))
        out.append(("wrong columns", np.zeros((n, v.shape[1] + 1))))
    if v.ndim == 1:
        out.append(("2-D column", v.reshape(-1, 1).astype(float)))
        out.append(("2-D row pair", np.vstack([v, v]).astype(float)))
    out.append(("bool", np.ones(v.shape, dtype=bool)))
    out.append(("complex", v.astype(complex)))
    out.append(("strings", np.full(v.shape if v.size else (3,), "a")))
    out.append(("object", np.array([object()] * max(1, n), dtype=object)))
    if v.size:
        big = np.zeros((2 * v.shape[0],) + v.shape[1:])
        big[::2] = v
        out.append(("strided view", big[::2]))
        ro = v.astype(float, copy=True)
        ro.setflags(write=False)
        out.append(("read-only", ro))
        out.append(("float32", v.astype(np.float32)))
        out.append(("int64", np.round(v.astype(float)).astype(np.int64)))
        out.append(("Fortran order", np.asfortranarray(v.astype(float))))
        out.append(("big-endian", v.astype(">f8")))
        out.append(("list", v.tolist()))
    out.append(("ragged list", [[1.0, 2.0], [3.0]]))
    out.append(("None", None))
    out.append(("string", "abc"))
    return out


_INTS: List[Tuple[str, Any]] = [
    ("-1", -1),
    ("0", 0),
    ("10**12", 10**12),
    ("2**64", 2**64),
    ("-(2**63)", -(2**63)),
    ("2**31", 2**31),
    ("2**63", 2**63),
    ("numpy int64 max", np.int64(2**63 - 1)),
    ("numpy uint8", np.uint8(255)),
    ("numpy float nan", np.float64("nan")),
    ("0.5", 0.5),
    ("True", True),
    ("nan", math.nan),
    ("inf", math.inf),
    ("string", "3"),
    ("None", None),
    ("list", [1]),
]

_FLOATS: List[Tuple[str, Any]] = [
    ("nan", math.nan),
    ("inf", math.inf),
    ("-inf", -math.inf),
    ("-1", -1.0),
    ("0", 0.0),
    ("1e300", 1e300),
    ("-1e300", -1e300),
    ("1e-300", 1e-300),
    ("subnormal", 5e-324),
    ("-0.0", -0.0),
    ("1e12", 1e12),
    ("-1e12", -1e12),
    ("numpy float32 inf", np.float32("inf")),
    ("numpy int", np.int64(3)),
    ("string", "x"),
    ("None", None),
    ("list", [1.0]),
    ("complex", 1j),
]

_STRINGS: List[Tuple[str, Any]] = [("empty", ""), ("unknown", "no-such-option"), ("int", 3), ("None", None)]


def _paths(tmp: str) -> List[Tuple[str, Any]]:
    link = os.path.join(tmp, "link-to-null")
    if not os.path.lexists(link):
        os.symlink("/dev/null", link)
    return [
        ("empty path", ""),
        ("directory", tmp),
        ("device node", "/dev/null"),
        ("missing folder", os.path.join(tmp, "no", "such", "dir", "f.json")),
        ("symlink to a device", link),
        ("int", 3),
    ]


def hostile_values(valid: Any, tmp: str) -> List[Tuple[str, Any]]:
    """The hostile replacements for an argument whose valid value is ``valid``."""
    if isinstance(valid, Path_):
        return _paths(tmp)
    if isinstance(valid, bool):
        return [("int 2", 2), ("string", "yes"), ("None", None), ("nan", math.nan)]
    if isinstance(valid, (int, np.integer)):
        return _INTS
    if isinstance(valid, (float, np.floating)):
        return _FLOATS
    if isinstance(valid, str):
        return _STRINGS
    if isinstance(valid, np.ndarray):
        return _arrays_like(valid)
    if isinstance(valid, (list, tuple)) and valid and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in valid):
        arr = np.asarray(valid, dtype=float)
        vals = [
            (f"sequence {k}", x)
            for k, x in _arrays_like(arr)
            if k in ("nan", "inf", "1e300", "empty 1-D", "3-D", "strings", "None", "string")
        ]
        vals += [("negative entries", [-abs(float(x)) - 1.0 for x in valid]), ("one longer", list(valid) + [valid[-1]])]
        return vals
    return [("None", None), ("string", "abc"), ("nan", math.nan)]


@dataclass
class Failure:
    entry: str
    arg: str
    case: str
    what: str

    def __str__(self) -> str:
        return f"{self.entry}({self.arg} = {self.case}): {self.what}"


def _snapshot(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return (x.copy(), x.flags.writeable, x.strides)
    return None


def _unchanged(x: Any, snap: Any) -> bool:
    if snap is None or not isinstance(x, np.ndarray):
        return True
    arr, w, strides = snap
    if x.flags.writeable != w or x.strides != strides or x.shape != arr.shape:
        return False
    if x.dtype.kind in "fc":
        return bool(np.array_equal(x, arr, equal_nan=True))
    return bool(np.array_equal(x, arr))


def non_finite_paths(obj: Any, prefix: str = "", depth: int = 0, seen: Optional[set] = None) -> List[str]:
    """Where a result holds NaN or Inf: attribute / key paths (``a.b[2]``)."""
    if seen is None:
        seen = set()
    if depth > 6 or id(obj) in seen:
        return []
    out: List[str] = []
    if isinstance(obj, bool) or obj is None or isinstance(obj, (str, bytes)):
        return []
    if isinstance(obj, (float, np.floating)):
        return [] if math.isfinite(float(obj)) else [prefix or "<result>"]
    if isinstance(obj, (complex, np.complexfloating)):
        return [] if np.isfinite(obj) else [prefix or "<result>"]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and obj.size and not np.all(np.isfinite(obj)):
            return [prefix or "<result>"]
        if obj.dtype.kind == "O":
            seen.add(id(obj))
            for i, v in enumerate(obj.reshape(-1)[:1000]):
                out += non_finite_paths(v, f"{prefix}[{i}]", depth + 1, seen)
        return out
    seen.add(id(obj))
    if isinstance(obj, dict):
        for k, v in list(obj.items())[:1000]:
            out += non_finite_paths(v, f"{prefix}.{k}" if prefix else str(k), depth + 1, seen)
        return out
    if isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj[:1000]):
            out += non_finite_paths(v, f"{prefix}[{i}]", depth + 1, seen)
        return out
    d = getattr(obj, "__dict__", None)
    if isinstance(d, dict) and type(obj).__module__.startswith("quadid"):
        for k, v in d.items():
            if k.startswith("_"):
                continue
            out += non_finite_paths(v, f"{prefix}.{k}" if prefix else k, depth + 1, seen)
    return out


def _allowed(path: str, nan_ok: Sequence[str]) -> bool:
    return any(path == p or path.startswith(p + ".") or path.startswith(p + "[") for p in nan_ok)


def run_case(
    entry: Entry, args: Sequence[Any], kwargs: Dict[str, Any], arg: str, case: str, check_output: bool
) -> Optional[Failure]:
    snaps = [(a, _snapshot(a)) for a in list(args) + list(kwargs.values())]
    t0 = time.perf_counter()
    if arg == "<valid>":
        try:
            out = entry.fn(*args, **kwargs)
        except Exception as e:  # noqa: BLE001
            return Failure(entry.name, arg, case, f"the valid call failed: {type(e).__name__}: {e}")
        bad = [p for p in non_finite_paths(out) if not _allowed(p, entry.nan_ok)]
        return Failure(entry.name, arg, case, f"non-finite result at {bad[:5]}") if bad else None
    try:
        out = entry.fn(*args, **kwargs)
    except qi.InternalError as e:
        return Failure(entry.name, arg, case, f"panic surfaced as InternalError: {e}")
    except qi.QuadidError as e:
        if not str(e).strip():
            return Failure(entry.name, arg, case, f"{type(e).__name__} without a message")
        out = None
    except RecursionError as e:
        return Failure(entry.name, arg, case, f"RecursionError: {e}")
    except Exception as e:  # noqa: BLE001 - any other class is the failure being looked for
        return Failure(entry.name, arg, case, f"untyped {type(e).__name__}: {str(e)[:200]}")
    dt = time.perf_counter() - t0
    for a, s in snaps:
        if not _unchanged(a, s):
            return Failure(entry.name, arg, case, "mutated its input")
    if dt > SLOW_CASE_S:
        return Failure(entry.name, arg, case, f"took {dt:.1f} s (suspected hang)")
    if check_output and out is not None:
        bad = [p for p in non_finite_paths(out) if not _allowed(p, entry.nan_ok)]
        if bad:
            return Failure(entry.name, arg, case, f"silent non-finite result at {bad[:5]}")
    return None


def cases(entry: Entry, tmp: str) -> Iterable[Tuple[str, str, Tuple[Any, ...], Dict[str, Any], bool]]:
    """(argument, case, args, kwargs, check_output) for every hostile substitution."""
    # The valid call itself must hold to the contract too.
    yield ("<valid>", "valid", tuple(entry.args), dict(entry.kwargs), True)
    for i, v in enumerate(entry.args):
        name = f"arg{i}"
        if name in entry.skip:
            continue
        for case, h in hostile_values(v, tmp):
            a = list(entry.args)
            a[i] = h
            yield (name, case, tuple(a), dict(entry.kwargs), True)
    for k, v in entry.kwargs.items():
        if k in entry.skip:
            continue
        for case, h in hostile_values(v, tmp):
            kw = dict(entry.kwargs)
            kw[k] = h
            yield (k, case, tuple(entry.args), kw, True)
    for k, h in entry.extra:
        if k.startswith("arg") and k[3:].isdigit():
            a = list(entry.args)
            a[int(k[3:])] = h
            yield (k, f"extra {h!r}"[:60], tuple(a), dict(entry.kwargs), True)
        else:
            kw = dict(entry.kwargs)
            kw[k] = h
            yield (k, f"extra {h!r}"[:60], tuple(entry.args), kw, True)


def run_matrix(entries: Sequence[Entry], tmp: str) -> Tuple[int, List[Failure]]:
    """Runs every case of every entry; returns (number of cases, failures)."""
    n = 0
    failures: List[Failure] = []
    for e in entries:
        for arg, case, a, kw, check in cases(e, tmp):
            n += 1
            f = run_case(e, a, kw, arg, case, check)
            if f is not None:
                failures.append(f)
    return n, failures


def assert_clean(entries: Sequence[Entry], tmp: str, min_cases: int = 0) -> int:
    n, failures = run_matrix(entries, tmp)
    if os.environ.get("QUADID_FUZZ_COUNT"):
        with open(os.environ["QUADID_FUZZ_COUNT"], "a") as f:
            f.write(f"{n}\n")
    assert n >= min_cases, f"only {n} cases"
    if failures:
        listing = "\n".join(str(f) for f in failures[:60])
        raise AssertionError(f"{len(failures)} of {n} hostile cases broke the contract:\n{listing}")
    return n
