"""The exception and warning hierarchy of quadid.

Every error quadid raises on purpose derives from :class:`QuadidError` (an ``Exception``), and
the classes for bad input also derive from the builtin they specialise (``ValueError``,
``TypeError``, ``MemoryError``), so ``except ValueError`` keeps working. Errors raised by the
Rust core carry their structured fields as attributes (``err.index``, ``err.rank``, ...).
"""

from __future__ import annotations

from typing import Any


class QuadidError(Exception):
    """Base class of every quadid error."""


class InternalError(QuadidError):
    """A bug inside quadid (a caught Rust panic). Please report it with the message."""


class DataError(QuadidError, ValueError):
    """The data cannot be used as given."""


class NonFiniteError(DataError):
    """NaN or Inf in a channel; ``channel``, ``index`` (first) and ``count`` say where."""

    channel: str
    index: int
    count: int


class ShapeError(DataError):
    """Lengths, shapes or channel counts that do not agree."""

    what: str
    expected: Any
    got: Any
    motor: Any  # set by the balancing comparison for a motor without every condition
    missing: Any


class DTypeError(DataError, TypeError):
    """An array of a kind quadid does not convert (bool, complex, object, strings)."""


class TooShortError(DataError):
    """Too few samples for the requested structure (``needed``, ``got``)."""

    needed: int
    got: int
    reason: str


class ExcitationError(DataError):
    """An input that does not excite the structure (``needed``, ``achieved`` orders)."""

    channel: Any
    needed: int
    achieved: int


class TimestampError(DataError):
    """Time stamps that are not strictly increasing."""


class IdentificationError(QuadidError, ValueError):
    """An estimation that cannot deliver a model."""


class RankDeficientError(IdentificationError):
    """Regressor of lower numerical rank than columns (``rank``, ``cols``, ``rcond``)."""

    rank: int
    cols: int
    rcond: float


class ConvergenceError(IdentificationError):
    """An iterative method that did not converge."""

    what: str
    reason: str


class UnstableSimulationError(IdentificationError):
    """Simulation of an unstable model or loop (``max_pole_radius``)."""

    reason: str
    max_pole_radius: float


class CalibrationError(QuadidError, ValueError):
    """A calibration that the data cannot support."""


class DegenerateGeometryError(CalibrationError):
    """A point cloud that does not determine the fit (``coverage``)."""

    coverage: float


class InvalidParameterError(QuadidError, ValueError):
    """An option outside its domain (``name``, ``value``, ``constraint``)."""

    name: str
    value: Any
    constraint: str


class ResourceLimitError(QuadidError, MemoryError):
    """A request beyond a size guard (``what``, ``requested``, ``limit``)."""

    what: str
    requested: Any
    limit: Any


class LogFormatError(QuadidError, ValueError):
    """A log file that cannot be decoded."""


class QuadidWarning(UserWarning):
    """Base class of quadid warnings."""


class IllConditionedWarning(QuadidWarning):
    """The problem is ill-conditioned; the estimate may be inaccurate."""


class UnstableModelWarning(QuadidWarning):
    """The identified model is unstable."""


class ResidualWarning(QuadidWarning):
    """The residual tests reject whiteness or independence."""


class FrameError(DataError):
    """Sensor data in another body-frame convention than the one declared (``frame``): e.g.
    forward-right-down data, whose accelerometer reads about -g on z at rest, given as quadid's
    forward-left-up (+g on z at rest). ``expected``, ``detected`` and ``fix`` say which."""

    expected: str
    detected: str
    fix: str


class TimeGapWarning(QuadidWarning):
    """Sample intervals well above the nominal one (``count`` gaps, the ``largest`` in s)."""

    count: int
    largest: float
    threshold: float


class PathError(InvalidParameterError, OSError):
    """A file path quadid refuses or cannot use: empty, a directory, a device node or other
    non-regular file, a missing file to read (``path``, ``reason``). Also an ``OSError``, so
    ``except OSError`` keeps working."""

    path: Any
    reason: str


class MissingFileError(PathError, FileNotFoundError):
    """A file to read that does not exist (also a ``FileNotFoundError``)."""


__all__ = [name for name in dir() if name.endswith(("Error", "Warning"))]
