"""The ``quadid`` command line: ``quadid <verb> [...]``, ``--json`` on every verb.

Exit codes: 0 success, 2 bad input (one-line reason on stderr), 1 internal error.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from .errors import QuadidError


def _int_grid(text: str) -> List[int]:
    """``"1:10"`` (inclusive), ``"2,4,6"`` or ``"5"``."""
    out: List[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if ":" in part:
                lo, hi = part.split(":", 1)
                lo_i, hi_i = int(lo), int(hi)
                if hi_i < lo_i:
                    raise ValueError
                out.extend(range(lo_i, hi_i + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer, a list a,b,c or an inclusive range a:b") from None
    if any(v < 0 for v in out):
        raise argparse.ArgumentTypeError(f"{text!r}: orders and delays must be >= 0")
    return out


def read_csv_columns(path: str, columns: Sequence[str]) -> Dict[str, np.ndarray]:
    """Reads named numeric columns from a CSV file with a header row."""
    from .errors import DataError, ShapeError

    p = Path(path)
    with open(p, newline="") as f:
        reader = csv.reader(f)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise DataError(f"{p}: empty file") from None
        missing = [c for c in columns if c not in header]
        if missing:
            raise ShapeError(f"{p}: column(s) {missing} not in the header {header}")
        idx = [header.index(c) for c in columns]
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not x.strip() for x in row):
                continue
            try:
                rows.append([float(row[i]) for i in idx])
            except (ValueError, IndexError):
                raise DataError(f"{p}:{line_no}: not a number in column(s) {list(columns)}") from None
    if not rows:
        raise DataError(f"{p}: no data rows")
    arr = np.asarray(rows, dtype=float)
    return {c: arr[:, k] for k, c in enumerate(columns)}


def _cmd_demo(args: argparse.Namespace) -> int:
    from ._demo import run

    s = run(out_dir=args.out, seed=args.seed, progress=not args.json and not args.quiet)
    if args.json:
        s = dict(s)
        s.pop("text", None)
        print(json.dumps(s, indent=1, default=float))
    else:
        print(s["text"])
        print(f"\nartefacts in {args.out}/")
    return 0


def _cmd_identify(args: argparse.Namespace) -> int:
    from . import arx_sweep, compare, resid, save
    from .data import IdData

    def load(path: str) -> IdData:
        cols = read_csv_columns(path, [args.y] + args.u)
        u = np.column_stack([cols[c] for c in args.u])
        return IdData(cols[args.y], u, args.ts, output_names=[args.y], input_names=args.u)

    est = load(args.file)
    if args.val:
        val = load(args.val)
    elif args.split:
        est, val = est.split(args.split)
    else:
        val = None
    sweep = arx_sweep(est, val, na=args.na, nb=args.nb, nk=args.nk, criterion=args.criterion)
    m = sweep.best
    result: Dict[str, Any] = {
        "best": {
            "na": m.na,
            "nb": m.nb,
            "nk": m.nk,
            "aic": m.aic,
            "params": dict(zip(m.param_names, m.params.tolist())),
            "std": m.std.tolist(),
            "stable": m.is_stable,
        },
        "structures": len(sweep.table),
        "top": sweep.top(10),
    }
    if val is not None:
        rr = resid(m, val)
        result["validation"] = {
            "fit": compare(m, val),
            "white": rr.white,
            "independent": rr.independent,
            "p_white": rr.p_white,
            "p_independent": rr.p_indep,
        }
    if args.out:
        save(m, args.out)
        result["saved"] = args.out
    if args.json:
        print(json.dumps(result, indent=1, default=float))
    else:
        print(sweep.summary(10))
        print()
        print(m.summary())
        if val is not None:
            v = result["validation"]
            fit = v["fit"] if isinstance(v["fit"], float) else v["fit"][0]
            print(f"\nvalidation fit {fit:.2f} %; {rr.verdict}")
        if args.out:
            print(f"model saved to {args.out}")
    return 0


def _delegate(module: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        import importlib

        mod = importlib.import_module(f"quadid.{module}")
        return int(mod.cli_main(list(args.rest)))

    return run


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="quadid", description="Flight-test data to calibrated sensors, identified dynamics and tuned controllers."
    )
    sub = p.add_subparsers(dest="verb", required=True)

    d = sub.add_parser("demo", help="identify the thesis rig from simulated closed-loop PRBS data")
    d.add_argument("--out", default="quadid-demo", help="output folder (default quadid-demo)")
    d.add_argument("--seed", type=int, default=2024)
    d.add_argument("--json", action="store_true", help="print the summary as JSON")
    d.add_argument("--quiet", action="store_true", help="no progress lines")
    d.set_defaults(func=_cmd_demo)

    i = sub.add_parser("identify", help="ARX order/delay sweep on a CSV file")
    i.add_argument("file")
    i.add_argument("--y", required=True, help="output column")
    i.add_argument("--u", required=True, action="append", help="input column (repeat for MISO)")
    i.add_argument("--ts", required=True, type=float, help="sample time in seconds")
    i.add_argument("--na", type=_int_grid, default=_int_grid("1:10"))
    i.add_argument("--nb", type=_int_grid, default=_int_grid("1:10"))
    i.add_argument("--nk", type=_int_grid, default=_int_grid("1:9"))
    i.add_argument("--val", help="validation CSV with the same columns")
    i.add_argument("--split", type=float, help="use this fraction of FILE for estimation, the rest for validation")
    i.add_argument("--criterion", default="aic", choices=["aic", "fpe", "val_fit"])
    i.add_argument("--out", help="save the chosen model as JSON")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=_cmd_identify)

    for verb, helptext in (
        ("vibration", "vibration spectra, strength and balancing reports"),
        ("tune", "tune controllers on an identified model"),
    ):
        v = sub.add_parser(verb, help=helptext, add_help=False)
        v.add_argument("rest", nargs=argparse.REMAINDER)
        v.set_defaults(func=_delegate(verb))
    return p


_DELEGATED = ("vibration", "tune")


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in _DELEGATED:
        # These verbs own their whole argument list (including --help).
        args = argparse.Namespace(verb=argv[0], rest=argv[1:], func=_delegate(argv[0]))
    else:
        args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except QuadidError as exc:
        if isinstance(exc, ValueError) or not type(exc).__name__ == "InternalError":
            print(f"quadid {args.verb}: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 2
        raise
    except (FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        print(f"quadid {args.verb}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
