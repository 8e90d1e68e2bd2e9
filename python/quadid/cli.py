"""The ``quadid`` command line: ``quadid <verb> [...]``, ``--json`` on every verb.

Exit codes: 0 success, 2 bad input (one-line reason on stderr), 1 internal error.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import warnings
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from .errors import QuadidError, QuadidWarning

__all__ = ["main", "build_parser", "read_csv_columns", "CSV_LAYOUT"]


def __dir__() -> List[str]:
    return sorted(__all__)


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
    """Reads named numeric columns from a CSV file with a header row (see :data:`CSV_LAYOUT`)."""
    from .errors import DataError, InvalidParameterError, ShapeError
    from .io import check_source

    if isinstance(columns, str) or not isinstance(columns, (list, tuple)) or not all(isinstance(c, str) for c in columns):
        raise InvalidParameterError(f"columns = {columns!r}: expected a list of column names")
    p = check_source(path)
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
    from .errors import InvalidParameterError

    if len(args.y) > 1:
        raise InvalidParameterError(
            f"--y given {len(args.y)} times ({', '.join(args.y)}): identify fits one output per run (a MISO model of that "
            "output on every --u); run it once per output"
        )
    if args.val and args.split is not None:
        raise InvalidParameterError("--val and --split both choose the validation data; give one of them")
    if args.criterion == "val_fit" and not args.val and args.split is None:
        raise InvalidParameterError("--criterion val_fit needs validation data (--val FILE or --split FRACTION)")
    if args.out:
        from .io import check_target

        check_target(args.out, "--out")  # refuse a device or a folder before any work
    y_name = args.y[0]
    if y_name in args.u or len(set(args.u)) != len(args.u):
        raise InvalidParameterError(f"--y {y_name} and --u {args.u}: every column may be used once")

    def load(path: str) -> IdData:
        cols = read_csv_columns(path, [y_name] + args.u)
        u = np.column_stack([cols[c] for c in args.u])
        return IdData(cols[y_name], u, args.ts, output_names=[y_name], input_names=args.u)

    est = load(args.file)
    if args.val:
        val: Optional[IdData] = load(args.val)
    elif args.split is not None:
        est, val = est.split(args.split)
    else:
        val = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", QuadidWarning)
        sweep = arx_sweep(est, val, na=args.na, nb=args.nb, nk=args.nk, criterion=args.criterion)
    notes = [str(w.message) for w in caught if issubclass(w.category, QuadidWarning)]
    m = sweep.best
    result: Dict[str, Any] = {
        "best": {
            "na": m.na,
            "nb": m.nb,
            "nk": m.nk,
            "aic": m.aic,
            "n_obs": m.n_obs,
            "aic_sweep": sweep.best_row["aic_sweep"],
            "n_sweep": sweep.n_sweep,
            "params": dict(zip(m.param_names, m.params.tolist())),
            "std": m.std.tolist(),
            "stable": m.is_stable,
            "solver": m.solver,
            "cond": m.cond,
        },
        "structures": len(sweep.table),
        "status_counts": sweep.status_counts(),
        "edges": sweep.edges,
        "warnings": notes,
        "top": sweep.top(10),
    }
    if val is not None:
        rr = resid(m, val)
        fit = compare(m, val)
        f0 = fit if not isinstance(fit, list) else fit[0]
        result["validation"] = {
            "fit": float(f0),
            "rms": f0.rms,
            "mode": f0.mode,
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
            print(f"\nvalidation: {f0.describe()}; {rr.verdict}")
        for n in notes:
            if not any(n.endswith(e["suggest"] + ")") for e in sweep.edges):
                print(f"Warning: {n}")
        if args.out:
            print(f"model saved to {args.out}")
    return 0


_VERB_MODULES = {"log": "logs", "steps": "logs:steps_main", "batch": "batch"}


def _delegate(module: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        import importlib

        # The verb is singular ("quadid log FILE"); the capability module is quadid.logs.
        name, _, entry = _VERB_MODULES.get(module, module).partition(":")
        mod = importlib.import_module(f"quadid.{name}")
        return int(getattr(mod, entry or "cli_main")(list(args.rest)))

    return run


class _Once(argparse.Action):
    """Stores an option's value and refuses the option given twice (argparse would silently
    keep the last one)."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: Optional[str] = None
    ) -> None:
        seen = getattr(namespace, "_given", None)
        if seen is None:
            seen = set()
            namespace._given = seen
        if self.dest in seen:
            parser.error(f"{option_string} given more than once; it takes one value")
        seen.add(self.dest)
        setattr(namespace, self.dest, values)


_GRID_HELP = (
    "an integer (5), a comma list (2,4,6) or an inclusive range lo:hi (1:10 means 1, 2, ..., 10); "
    "ranges and values combine: 1:3,8"
)

CSV_LAYOUT = """CSV layout: one header row of column names, then one row per sample, comma separated,
equally spaced in time (--ts seconds apart). The output (--y) and input (--u) columns are
named in the header and must hold plain numbers; other columns (a time stamp, say) are
ignored. Blank lines are skipped; a row with a missing or non-numeric value in a selected
column is an error naming the line."""


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(
        prog="quadid",
        description="Flight-test data to calibrated sensors, identified dynamics and tuned controllers. "
        "Every verb takes --json for machine-readable output; exit code 0 on success, 2 on bad input "
        "(one-line reason on stderr), 1 on an internal error.",
        epilog="Run 'quadid VERB --help' for the options of a verb.",
    )
    p.add_argument("--version", action="version", version=f"quadid {__version__}", help="print the version and exit")
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB", help="the command to run")

    d = sub.add_parser(
        "demo",
        help="end-to-end demonstration on the simulated aircraft",
        description="Runs the whole workflow on simulated data: sensor calibration, balancing, grey-box "
        "parameters, ARX identification from closed-loop PRBS data, controller tuning and a 6-DOF flight; "
        "writes its artefacts (models, calibrations, gains, firmware header, CSV) into --out.",
    )
    d.add_argument(
        "--out",
        default="quadid-demo",
        action=_Once,
        metavar="DIR",
        help="folder for the artefacts, created if missing (default: quadid-demo)",
    )
    d.add_argument(
        "--seed", type=int, default=2024, action=_Once, help="seed of every random signal of the simulation (default: 2024)"
    )
    d.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    d.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    d.set_defaults(func=_cmd_demo)

    i = sub.add_parser(
        "identify",
        help="ARX order/delay sweep on a CSV file",
        description="Scores every ARX structure of the grid --na x --nb x --nk on FILE, picks the best by "
        "--criterion, refits it and, with validation data (--val or --split), reports its simulation fit "
        "and residual tests. One output per run; several --u give a MISO model.",
        epilog=CSV_LAYOUT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    i.add_argument("file", metavar="FILE", help="estimation data, a CSV file with a header row (layout below)")
    i.add_argument("--y", required=True, action="append", metavar="COLUMN", help="output column (exactly one)")
    i.add_argument("--u", required=True, action="append", metavar="COLUMN", help="input column; repeat for several inputs (MISO)")
    i.add_argument("--ts", required=True, type=float, action=_Once, metavar="SECONDS", help="sample time in seconds (> 0)")
    i.add_argument(
        "--na",
        type=_int_grid,
        default=_int_grid("1:10"),
        action=_Once,
        metavar="GRID",
        help="orders of A to try: " + _GRID_HELP + " (default 1:10)",
    )
    i.add_argument(
        "--nb",
        type=_int_grid,
        default=_int_grid("1:10"),
        action=_Once,
        metavar="GRID",
        help="numbers of B coefficients per input to try (default 1:10)",
    )
    i.add_argument(
        "--nk",
        type=_int_grid,
        default=_int_grid("1:9"),
        action=_Once,
        metavar="GRID",
        help="input delays in samples to try (default 1:9)",
    )
    i.add_argument("--val", action=_Once, metavar="FILE", help="validation CSV with the same columns (excludes --split)")
    i.add_argument(
        "--split",
        type=float,
        action=_Once,
        metavar="FRACTION",
        help="estimate on this fraction (0..1) of FILE, validate on the rest (excludes --val)",
    )
    i.add_argument(
        "--criterion",
        default="aic",
        choices=["aic", "fpe", "val_fit"],
        action=_Once,
        help="how the best structure is chosen: AIC or FPE on the sweep's common rows, or the validation fit (needs --val or --split); default aic",
    )
    i.add_argument(
        "--out",
        action=_Once,
        metavar="FILE",
        help="save the chosen model as versioned JSON (a regular file; loadable with quadid.load)",
    )
    i.add_argument("--json", action="store_true", help="print the result as JSON instead of tables")
    i.set_defaults(func=_cmd_identify)

    for verb, helptext in (
        ("vibration", "vibration spectra, strength and balancing reports"),
        ("tune", "tune controllers on an identified model"),
        ("log", "summarise a flight log (format, duration, topics, damage) or export one topic as CSV"),
        ("steps", "step response of a flight log's rate loop (rise time, overshoot, settling)"),
        ("batch", "identify many logs into an SQLite catalogue; fleet summaries (--summary)"),
        ("report", "one self-contained HTML report of saved results (figures inlined)"),
        ("reproduce", "the thesis' chapter-5 results beside quadid's, with the reason for each difference"),
    ):
        v = sub.add_parser(verb, help=helptext, add_help=False, description=helptext + " (see 'quadid %s --help')" % verb)
        v.add_argument("rest", nargs=argparse.REMAINDER)
        v.set_defaults(func=_delegate(verb))
    return p


_DELEGATED = ("vibration", "tune", "log", "steps", "batch", "report", "reproduce")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Runs ``quadid`` with the argument vector ``argv`` (default ``sys.argv[1:]``) and returns
    the exit code: 0 success (also for ``--help`` and ``--version``), 2 bad input with a
    one-line reason on stderr (argparse's usage errors included), 1 internal error."""
    from .errors import InvalidParameterError

    if argv is None:
        argv = sys.argv[1:]
    if isinstance(argv, (str, bytes)) or not isinstance(argv, (list, tuple)) or not all(isinstance(a, str) for a in argv):
        raise InvalidParameterError(f"argv = {argv!r}: expected a list of strings")
    argv = list(argv)
    if argv and argv[0] in _DELEGATED:
        # These verbs own their whole argument list (including --help).
        args = argparse.Namespace(verb=argv[0], rest=argv[1:], func=_delegate(argv[0]))
    else:
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:
            # argparse exits for --help, --version and usage errors; a library call returns the code.
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    try:
        return int(args.func(args))
    except QuadidError as exc:
        if isinstance(exc, ValueError) or not type(exc).__name__ == "InternalError":
            print(f"quadid {args.verb}: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 2
        raise
    except (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError, UnicodeDecodeError) as exc:
        print(f"quadid {args.verb}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
