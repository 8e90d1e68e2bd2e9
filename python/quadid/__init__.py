"""quadid: flight-test data to calibrated sensors, identified dynamics and tuned controllers.

>>> import quadid as qi
>>> est, val = data.split(0.7)                      # doctest: +SKIP
>>> sweep = qi.arx_sweep(est, val)                  # doctest: +SKIP
>>> m = sweep.best; qi.compare(m, val); qi.resid(m, val).white   # doctest: +SKIP
"""

from __future__ import annotations

from . import _cpu

_cpu.check()

from . import (
    _core,  # noqa: E402  (after the CPU check)
    errors,
)
from .data import IdData
from .errors import (
    CalibrationError,
    ConvergenceError,
    DataError,
    DegenerateGeometryError,
    DTypeError,
    ExcitationError,
    FrameError,
    IdentificationError,
    InternalError,
    InvalidParameterError,
    LogFormatError,
    MissingFileError,
    NonFiniteError,
    PathError,
    QuadidError,
    QuadidWarning,
    RankDeficientError,
    ResourceLimitError,
    ShapeError,
    TimeGapWarning,
    TooShortError,
    UnstableSimulationError,
)
from .ident import (
    CompareResult,
    FrequencyResponse,
    ModelComparison,
    PemSweepResult,
    PolyModel,
    ResidResult,
    SweepResult,
    armax,
    arx,
    arx_sweep,
    bj,
    c2d,
    closed_loop_frf,
    compare,
    compare_models,
    etfe,
    excitation_order,
    freqresp,
    h1,
    iv,
    iv4,
    oe,
    pem,
    pem_sweep,
    prbs,
    prbs_design,
    resid,
    spa,
)
from .io import load, register_kind, save

__version__ = _core.__version__

register_kind("poly_model", PolyModel.from_dict)
register_kind("sweep_result", SweepResult.from_dict)
register_kind("id_data", IdData.from_dict)

# Capability modules: the same names as the Rust core (quadcore::<name>) and the bindings
# (quadpy/src/<name>.rs). Every one is always built, so an import error here is an error.
from . import anfis, batch, calib, filters, greybox, ident, logs, plot, px4, quadsim, report, reproduce, sim, tune, vibration  # noqa: E402

register_kind("anfis_model", anfis.from_dict)

# Calibration results load through qi.load as well.
for _kind in calib._KINDS:
    register_kind(_kind, calib.from_dict)


def demo(out_dir: str = "quadid-demo", seed: int = 2024, quiet: bool = False):
    """Runs the end-to-end demonstration (see ``quadid._demo``) and returns its summary."""
    from ._demo import run

    return run(out_dir=out_dir, seed=seed, progress=not quiet)


__all__ = [
    "IdData",
    "PolyModel",
    "SweepResult",
    "ResidResult",
    "arx",
    "iv",
    "arx_sweep",
    "compare",
    "resid",
    "prbs",
    "prbs_design",
    "excitation_order",
    "save",
    "load",
    "register_kind",
    "demo",
    "errors",
    "anfis",
    "batch",
    "calib",
    "filters",
    "greybox",
    "ident",
    "logs",
    "px4",
    "plot",
    "report",
    "reproduce",
    "quadsim",
    "sim",
    "tune",
    "vibration",
    "QuadidError",
    "DataError",
    "NonFiniteError",
    "ShapeError",
    "DTypeError",
    "TooShortError",
    "ExcitationError",
    "IdentificationError",
    "RankDeficientError",
    "ConvergenceError",
    "UnstableSimulationError",
    "CalibrationError",
    "DegenerateGeometryError",
    "InvalidParameterError",
    "ResourceLimitError",
    "LogFormatError",
    "InternalError",
    "QuadidWarning",
    "FrameError",
    "TimeGapWarning",
    "PathError",
    "MissingFileError",
    "CompareResult",
    "FrequencyResponse",
    "ModelComparison",
    "freqresp",
    "spa",
    "etfe",
    "h1",
    "closed_loop_frf",
    "c2d",
    "compare_models",
    "armax",
    "oe",
    "bj",
    "pem",
    "iv4",
    "pem_sweep",
    "PemSweepResult",
]


def __dir__() -> list:
    """The public surface only (no helper imports such as ``annotations``)."""
    return sorted(__all__)
