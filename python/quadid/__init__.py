"""quadid: flight-test data to calibrated sensors, identified dynamics and tuned controllers.

>>> import quadid as qi
>>> est, val = data.split(0.7)                      # doctest: +SKIP
>>> sweep = qi.arx_sweep(est, val)                  # doctest: +SKIP
>>> m = sweep.best; qi.compare(m, val); qi.resid(m, val).white   # doctest: +SKIP
"""

from __future__ import annotations

from . import _cpu

_cpu.check()

from . import _core  # noqa: E402  (after the CPU check)
from . import errors
from .data import IdData
from .errors import (
    CalibrationError,
    ConvergenceError,
    DataError,
    DegenerateGeometryError,
    DTypeError,
    ExcitationError,
    IdentificationError,
    InternalError,
    InvalidParameterError,
    LogFormatError,
    NonFiniteError,
    QuadidError,
    QuadidWarning,
    RankDeficientError,
    ResourceLimitError,
    ShapeError,
    TooShortError,
    UnstableSimulationError,
)
from .ident import (
    PolyModel,
    ResidResult,
    SweepResult,
    arx,
    arx_sweep,
    compare,
    excitation_order,
    iv,
    prbs,
    prbs_design,
    resid,
)
from .io import load, register_kind, save

__version__ = _core.__version__

register_kind("poly_model", PolyModel.from_dict)
register_kind("sweep_result", SweepResult.from_dict)
register_kind("id_data", IdData.from_dict)

# Capability modules (same names as in the Rust core).
import importlib as _importlib

for _name in ("calib", "filters", "vibration", "tune", "sim", "greybox", "quadsim", "px4"):
    try:
        globals()[_name] = _importlib.import_module(f".{_name}", __name__)
    except ImportError as _exc:  # a capability whose module is absent in this build
        if getattr(_exc, "name", "") != f"{__name__}.{_name}":
            raise


# Calibration results load through qi.load as well.
if "calib" in globals():
    for _kind in calib._KINDS:  # noqa: F821
        register_kind(_kind, calib.from_dict)  # noqa: F821


def demo(out_dir: str = "quadid-demo", seed: int = 2024, quiet: bool = False):
    """Runs the end-to-end demonstration (see :mod:`quadid.demo`) and returns its summary."""
    from .demo import run

    return run(out_dir=out_dir, seed=seed, progress=not quiet)


__all__ = [
    "IdData", "PolyModel", "SweepResult", "ResidResult", "arx", "iv", "arx_sweep", "compare", "resid",
    "prbs", "prbs_design", "excitation_order", "save", "load", "register_kind", "demo", "errors",
    "QuadidError", "DataError", "NonFiniteError", "ShapeError", "DTypeError", "TooShortError", "ExcitationError",
    "IdentificationError", "RankDeficientError", "ConvergenceError", "UnstableSimulationError", "CalibrationError",
    "DegenerateGeometryError", "InvalidParameterError", "ResourceLimitError", "LogFormatError", "InternalError",
    "QuadidWarning",
]
