"""Flight logs: open a log of any flight stack, read its topics as numpy columns, turn its
rate loop into identification data.

>>> import quadid as qi
>>> log = qi.logs.open("flight.ulg")                     # doctest: +SKIP
>>> log.topics()                                         # doctest: +SKIP
>>> gyro = log["sensor_combined"]; gyro["gyro_rad[0]"]   # doctest: +SKIP
>>> data = qi.logs.rate_loop(log, axis="roll")           # doctest: +SKIP

The format is recognised from the content, not the file name. PX4 ULog, ArduPilot DataFlash
(binary ``.bin`` and text ``.log``) and Betaflight / INAV / Cleanflight blackbox logs are
read by the Rust core (``quadcore::logs``).

Column conventions follow pyulog so that scripts port over: arrays are expanded as
``name[i]``, nested types flattened with ``.`` (``esc[0].esc_rpm``), ``bool`` and ``char``
columns are ``int8``, trailing ``_padding*`` fields are dropped, each column keeps the type the
log stores. ``timestamp`` is the raw time in microseconds since boot (uint64) and every topic
also has ``t``: the same time in seconds (float64).

A damaged file is read as far as it is readable: ``log.complete`` is False and ``log.damage``
lists the byte ranges skipped and why. A file cut exactly between two messages cannot be told
from a complete one (ULog has no end marker).

Frames: :func:`rate_loop` delivers rates and torques in the package's body frame, FLU (x
forward, y left, z up). PX4 logs FRD (x forward, y right, z down), so the y (pitch) and z (yaw)
components are negated; the result records ``frame="FLU"`` and ``source_frame="FRD"``
(CONVENTIONS.md). ArduPilot's body frame is FRD as well and is converted the same way.

ArduPilot DataFlash: every message type is a topic with the field names of its FMT, plus
``timestamp`` (µs, from ``TimeUS``, ``TimeMS`` x 1000, or the newest earlier time for records
without a clock); scaled letters are converted (``c``/``C``/``e``/``E`` / 100, ``L`` / 1e7,
as pymavlink does), text fields are numpy str arrays, ``log.units`` holds the FMTU units and
multipliers (not applied). PARM fills ``parameters``, MSG ``messages``, the firmware banner
and VER ``info``. Text logs decode numbers as float64 (int fields keep their integer type).
"""

from __future__ import annotations

import argparse
import bisect
import builtins
import contextlib
import math
import mmap
import os
import sys
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._arrays import positive
from .data import IdData
from .errors import DTypeError, InvalidParameterError, LogFormatError, ResourceLimitError, ShapeError, TooShortError

__all__ = [
    "FlightLog",
    "TopicData",
    "Damage",
    "Dropout",
    "LogMessage",
    "MissingTopicError",
    "FORMAT_NAMES",
    "open",
    "read_bytes",
    "log_count",
    "detect",
    "write_ulog",
    "write_dataflash",
    "rate_loop",
    "rate_loop_betaflight",
    "cli_main",
    "StepResponse",
    "step_response",
    "steps_main",
]

#: Names of the formats recognised from their content (the key is ``FlightLog.format``).
FORMAT_NAMES = {
    "ulog": "PX4 ULog",
    "dataflash": "ArduPilot DataFlash",
    "dataflash_text": "ArduPilot DataFlash",
    "blackbox": "Betaflight blackbox",
}

#: ULog level bytes ('0' .. '7') and their names.
LEVELS = ["EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG"]

#: Largest number of samples a resampled rate-loop experiment may hold (a day at 1 kHz x 100).
MAX_GRID = 10**8


class MissingTopicError(LogFormatError, KeyError):
    """A topic, instance or field the log does not have (``missing`` names it)."""

    missing: Any

    def __init__(self, msg: str, missing: Any = None) -> None:
        super().__init__(msg)
        self.missing = missing

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class Damage(NamedTuple):
    """Bytes ``[start, end)`` of the file that were not decoded, and why."""

    start: int
    end: int
    reason: str


class Dropout(NamedTuple):
    """``duration_ms`` milliseconds of data lost by the logger after ``timestamp`` (µs since boot)."""

    timestamp: int
    duration_ms: int

    @property
    def duration(self) -> float:
        """The lost time in seconds."""
        return self.duration_ms * 1e-3


class LogMessage(NamedTuple):
    """A line of text the flight software logged."""

    timestamp: int
    level: str
    text: str
    tag: Optional[int]

    @property
    def t(self) -> float:
        """Time in seconds since boot."""
        return self.timestamp * 1e-6


def _path(path: Any, what: str = "path") -> str:
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise InvalidParameterError(f"{what}: expected a file path (str or os.PathLike), got {type(path).__name__}")
    p = os.fspath(path)
    if not isinstance(p, str) or not p:
        raise InvalidParameterError(f"{what}: expected a non-empty file path, got {p!r}")
    return p


def _rate(t0_us: int, t1_us: int, count: int) -> float:
    """Mean record rate [Hz] of ``count`` records from ``t0_us`` to ``t1_us`` [µs] (0 for fewer
    than 2 records or no time span)."""
    if count < 2 or t1_us <= t0_us:
        return 0.0
    return float((count - 1) / ((t1_us - t0_us) * 1e-6))


class TopicData(Dict[str, np.ndarray]):
    """The decoded columns of one topic instance: ``topic["gyro_rad[0]"]``.

    A dict of read-only numpy arrays. ``timestamp`` (µs since boot, uint64) and ``t`` (seconds
    since boot, float64) are always present; the other keys are the field names of the log, in
    record order. A field of the log named ``t`` keeps its name and hides the seconds column,
    which stays at :attr:`t`. A missing key raises :class:`MissingTopicError` naming the fields.
    """

    def __init__(
        self,
        name: str,
        instance: int,
        fields: Tuple[List[str], List[str]],
        names: List[str],
        runs: List[np.ndarray],
        n_records: int,
    ):
        super().__init__()
        self.name = name
        self.instance = instance
        # (field names, field types) of the record, paired on first use of ``fields``: a
        # script that reads every topic of a log never asks for most of them.
        self._field_lists = fields
        self._fields: Optional[List[Tuple[str, str]]] = None
        self.n_records = int(n_records)
        # A decoded field named "t" keeps the key; the seconds are then only at .t.
        self._t_field = "t" in names
        # The decoder hands over the columns as runs (consecutive columns of one type are the
        # rows of one (k, n) array); the core makes each run read-only and enters its rows
        # (views, no copy) under ``names``, with ``t`` after ``timestamp``. Column lookup is
        # then the dict's own: a script reading every column of a log does thousands.
        _core.logs_fill_columns(self, names, runs)

    @property
    def fields(self) -> List[Tuple[str, str]]:
        """Every field of the record: (name, log type), decoded or not."""
        if self._fields is None:
            self._fields = list(zip(*self._field_lists))
        return self._fields

    @property
    def t(self) -> np.ndarray:
        """Record times in seconds since boot."""
        if not self._t_field:
            return self["t"]
        ts = self.timestamp
        t = ts.astype(np.float64) * 1e-6
        t.setflags(write=False)
        return t

    @property
    def timestamp(self) -> np.ndarray:
        """Record times in microseconds since boot."""
        ts = self.get("timestamp")
        return ts if ts is not None else np.zeros(0, dtype=np.uint64)

    @property
    def rate(self) -> float:
        """Mean record rate in Hz over the topic's span (0 for fewer than 2 records)."""
        # From the integer timestamps [µs]: a summary of every topic builds no seconds column.
        ts = self.get("timestamp")
        if ts is None or ts.size == 0:
            return 0.0
        return _rate(int(ts[0]), int(ts[-1]), ts.size)

    def __missing__(self, key: Any) -> np.ndarray:
        raise MissingTopicError(
            f"{self.name}[{self.instance}] has no decoded field {key!r}; fields: {', '.join(list(self)[:60])}", missing=key
        )

    def _read_only(self, *args: Any, **kwargs: Any) -> Any:
        raise InvalidParameterError(
            f"TopicData {self.name}[{self.instance}] is read-only (the log's decoded columns); copy it with dict(topic) to edit"
        )

    # The columns are the log's: entering, replacing or removing one is refused (the arrays
    # themselves are read-only); dict(topic) is an editable copy.
    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _read_only

    def __reduce__(self) -> Any:
        # Rebuilt without __setitem__ (copy, pickle).
        return (_topic_data, (self.name, self.instance, self._field_lists, self.n_records, dict(self), self._t_field))

    def __repr__(self) -> str:
        return f"TopicData({self.name!r}, instance={self.instance}, {self.n_records} records, {len(self)} columns)"

    def to_pandas(self) -> Any:
        """The columns as a ``pandas.DataFrame`` (pandas is optional: ``pip install quadid[pandas]``)."""
        pd = _optional("pandas", "to_pandas", "pandas")
        return pd.DataFrame({k: self[k] for k in self})

    def to_arrow(self) -> Any:
        """The columns as a ``pyarrow.Table`` (pyarrow is optional: ``pip install quadid[arrow]``).

        Numeric columns are handed over without a copy (the table's buffers are the log's
        read-only arrays); text fields become string columns. The schema metadata names the
        topic (``topic``) and its instance (``instance``).
        """
        pa = _optional("pyarrow", "to_arrow", "arrow")
        cols = {k: pa.array(v) for k, v in self.items()}
        return pa.table(cols, metadata={"topic": self.name, "instance": str(self.instance)})


def _optional(module: str, what: str, extra: str) -> Any:
    """Imports an optional package, or refuses with a typed error saying what to install."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InvalidParameterError(f"{what} needs {module}, which is not installed (pip install quadid[{extra}])") from None


def _topic_data(
    name: str, instance: int, fields: Tuple[List[str], List[str]], n_records: int, cols: Dict[str, np.ndarray], t_field: bool
) -> TopicData:
    """A TopicData with the given columns (the inverse of ``TopicData.__reduce__``)."""
    td = TopicData.__new__(TopicData)
    dict.update(td, cols)
    td.name, td.instance, td.n_records = name, instance, n_records
    td._field_lists, td._fields, td._t_field = fields, None, t_field
    return td


class FlightLog:
    """A decoded flight log (see :func:`open`).

    Attributes: ``format`` (``"ulog"``), ``format_name``, ``path``, ``version``,
    ``start_timestamp`` / ``last_timestamp`` (µs), ``duration`` (s), ``parameters`` (initial
    values), ``default_parameters`` ({kind bit: {name: value}}, ULog bit 0 system, 1 current
    setup), ``changed_parameters`` [(timestamp, name, value)], ``info``, ``info_multiple``,
    ``messages`` (:class:`LogMessage`), ``dropouts`` (:class:`Dropout`), ``complete``,
    ``damage`` (:class:`Damage`), ``n_bytes``.
    """

    def __init__(self, raw: Dict[str, Any], path: Optional[str] = None) -> None:
        self.path = path
        self.format: str = raw["format"]
        self.format_name: str = raw["format_name"]
        self.version: int = raw["version"]
        self.start_timestamp: int = raw["start_timestamp"]
        self.last_timestamp: int = raw["last_timestamp"]
        self.complete: bool = bool(raw["complete"])
        self.n_bytes: int = raw["n_bytes"]
        self.n_sync: int = raw["n_sync"]
        self.damage: List[Damage] = [Damage(*s) for s in raw["skipped"]]
        self.dropouts: List[Dropout] = [Dropout(ts, ms) for ts, ms in raw["dropouts"]]
        self.messages: List[LogMessage] = [
            LogMessage(ts, LEVELS[lv - 48] if 48 <= lv < 56 else "UNKNOWN", text, tag) for ts, lv, tag, text in raw["messages"]
        ]
        self.parameters: Dict[str, Any] = raw["parameters"]
        self.default_parameters: Dict[int, Dict[str, Any]] = {}
        for bits, k, v in raw["default_parameters"]:
            for bit in range(8):
                if bits & (1 << bit):
                    self.default_parameters.setdefault(bit, {})[k] = v
        self.changed_parameters: List[Tuple[int, str, Any]] = [(int(a), str(b), c) for a, b, c in raw["changed_parameters"]]
        self.info: Dict[str, Any] = dict(raw["info"])
        self.info_multiple: Dict[str, List[List[Any]]] = dict(raw["info_multiple"])
        #: which log of the file this is (0-based) and how many the file holds (blackbox: one per arming)
        self.log_index: int = int(self.info.get("log_index", 0))
        self.log_count: int = int(self.info.get("log_count", 1))
        self._topics: Dict[Tuple[str, int], Dict[str, Any]] = {(t["name"], t["instance"]): t for t in raw["topics"]}
        # Text fields (DataFlash n/N/Z) beside the numeric columns; declared units (FMTU).
        self._text: Dict[Tuple[str, int], Dict[str, List[str]]] = {}
        for topic, inst, field, values in raw.get("text_columns", []):
            self._text.setdefault((topic, inst), {})[field] = values
        #: {topic: {field: (unit or None, multiplier or None)}} as the log declares them (DataFlash FMTU)
        self.units: Dict[str, Dict[str, Tuple[Optional[str], Optional[float]]]] = {}
        for topic, field, unit, mult in raw.get("units", []):
            self.units.setdefault(topic, {})[field] = (unit, mult)
        self._cache: Dict[Tuple[str, int], TopicData] = {}

    @property
    def duration(self) -> float:
        """Seconds from the header time to the newest record."""
        return max(0, self.last_timestamp - self.start_timestamp) * 1e-6

    def topics(self) -> List[str]:
        """Names of the topics with at least one record, sorted."""
        return sorted({n for n, _ in self._topics})

    def instances(self, name: str) -> List[int]:
        """Instance numbers of topic ``name``."""
        out = sorted(i for n, i in self._topics if n == name)
        if not out:
            raise self._missing(name)
        return out

    def topic_info(self) -> List[Dict[str, Any]]:
        """One dict per topic instance: name, instance, records, rate (Hz, 0 when not decoded), fields."""
        rows = []
        for (n, i), t in sorted(self._topics.items()):
            rate = 0.0
            span = t.get("ts_span")
            if t["decoded"] and span is not None:
                # TopicData.rate from the decoder's (first, last, count), no column built.
                rate = _rate(int(span[0]), int(span[1]), int(span[2]))
            elif t["decoded"]:
                rate = self[n, i].rate
            rows.append({"name": n, "instance": i, "records": t["n_records"], "rate": rate, "fields": list(t["field_names"])})
        return rows

    def _missing(self, name: Any, instance: Any = None) -> MissingTopicError:
        have = ", ".join(self.topics()[:80])
        if instance is None:
            return MissingTopicError(f"the log has no topic {name!r}; topics: {have}", missing=name)
        return MissingTopicError(
            f"the log has no instance {instance!r} of {name!r} (instances: {sorted(i for n, i in self._topics if n == name)})",
            missing=(name, instance),
        )

    def __contains__(self, key: Any) -> bool:
        if isinstance(key, tuple) and len(key) == 2:
            return key in self._topics
        return isinstance(key, str) and any(n == key for n, _ in self._topics)

    def __getitem__(self, key: Union[str, Tuple[str, int]]) -> TopicData:
        if isinstance(key, tuple) and len(key) == 2:
            name, inst = key
        else:
            name, inst = key, 0
        if not isinstance(name, str):
            raise InvalidParameterError(f"topic: expected a topic name (str) or (name, instance), got {type(name).__name__}")
        if isinstance(inst, bool) or not isinstance(inst, (int, np.integer)):
            raise InvalidParameterError(f"instance: expected an integer, got {inst!r}")
        k = (name, int(inst))
        if k not in self._topics:
            if name in self:
                raise self._missing(name, inst)
            raise self._missing(name)
        if k not in self._cache:
            t = self._topics[k]
            if not t["decoded"]:
                raise InvalidParameterError(f"topic {name!r} was not selected when the log was opened (topics=...)")
            td = TopicData(name, int(inst), (t["field_names"], t["field_types"]), t["names"], t["runs"], t["n_records"])
            if k in self._text:
                # Text fields (DataFlash n/N/Z) as read-only numpy str arrays, every column in
                # record order.
                text = self._text[k]
                merged = {c: td[c] for c in ("timestamp", "t") if c in td}
                for f, _ in td.fields:
                    if f in td:
                        merged[f] = td[f]
                    elif f in text:
                        arr = np.array(text[f], dtype=str)
                        arr.setflags(write=False)
                        merged[f] = arr
                dict.clear(td)
                dict.update(td, merged)
            self._cache[k] = td
        return self._cache[k]

    def to_pandas(self, name: str, instance: int = 0) -> Any:
        """Topic ``name`` (instance ``instance``) as a ``pandas.DataFrame``."""
        return self[name, instance].to_pandas()

    def to_arrow(self, name: str, instance: int = 0) -> Any:
        """Topic ``name`` (instance ``instance``) as a ``pyarrow.Table`` (see :meth:`TopicData.to_arrow`)."""
        return self[name, instance].to_arrow()

    def summary(self) -> Dict[str, Any]:
        """Format, duration, topics with their rates, completeness and damage, as plain data."""
        return {
            "path": self.path,
            "format": self.format,
            "format_name": self.format_name,
            "duration_s": self.duration,
            "bytes": self.n_bytes,
            "complete": self.complete,
            "damage": [d._asdict() for d in self.damage],
            "dropouts": len(self.dropouts),
            "dropout_s": float(sum(d.duration for d in self.dropouts)),
            "messages": len(self.messages),
            "parameters": len(self.parameters),
            "topics": [{k: v for k, v in r.items() if k != "fields"} for r in self.topic_info()],
        }

    def plot(self, ax: Any = None) -> Any:
        """Record times of each topic, dropouts and damage marked (see
        :func:`quadid.plot.timeline`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        return (
            f"FlightLog({self.format_name}, {self.duration:.1f} s, {len(self._topics)} topic instances, "
            f"{'complete' if self.complete else f'damaged: {len(self.damage)} skipped ranges'})"
        )


def _selection(topics: Any, fields: Any) -> Tuple[Optional[List[str]], Optional[Dict[str, List[str]]]]:
    if topics is not None:
        if isinstance(topics, str):
            topics = [topics]
        if not isinstance(topics, (list, tuple, set, frozenset)) or not all(isinstance(t, str) and t for t in topics):
            raise InvalidParameterError(f"topics: expected a list of topic names, got {topics!r}"[:200])
        topics = sorted(set(topics))
    if fields is not None:
        if not isinstance(fields, Mapping):
            raise InvalidParameterError(f"fields: expected a dict topic -> list of field names, got {type(fields).__name__}")
        out: Dict[str, List[str]] = {}
        for k, v in fields.items():
            if isinstance(v, str):
                v = [v]
            if not isinstance(k, str) or not isinstance(v, (list, tuple)) or not all(isinstance(f, str) for f in v):
                raise InvalidParameterError(f"fields: expected topic name -> list of field names, got {k!r}: {v!r}"[:200])
            out[k] = list(v)
        fields = out
    return topics, fields


#: Format keys whose reader is available (each reader's section adds its key).
_READABLE = {"ulog"}


def _refuse(found: Optional[str]) -> None:
    if found is not None and found not in _READABLE:
        raise LogFormatError(
            f"recognised an {FORMAT_NAMES[found]} log, but its reader is not available yet; quadid reads PX4 ULog, ArduPilot DataFlash and Betaflight blackbox",
        )


def open(path: Any, topics: Any = None, fields: Any = None, index: int = 0) -> FlightLog:
    """Opens a flight log, recognising its format from the content.

    ``topics``: the topic names to decode (default all); ``fields``: {topic: [field names]} to
    decode only those fields of a topic (``timestamp`` always comes along). What is not selected
    is skipped over, never decoded. ``index``: which log of a file holding several (a
    Betaflight blackbox file holds one per arming; :func:`log_count` counts them), 0-based;
    other formats hold one log. Raises :class:`LogFormatError` for a file that is not a
    flight log (naming the bytes found) or whose format's reader is not available yet, and
    :class:`InvalidParameterError` for a path that is not a readable regular file or an index
    past the last log.
    """
    p = _path(path)
    topics, fields = _selection(topics, fields)
    index = _log_index(index)
    with _log_bytes(p) as data:
        _refuse(_core.logs_detect(bytes(data[:4096])))
        return FlightLog(_core.logs_read_log(data, index, topics, fields), path=p)


#: Files from this size [bytes] on are memory-mapped rather than read: below it, one read
#: costs less than setting up and tearing down a map (measured: 0.07 ms vs 0.15 ms for a
#: 427 KB log, 0.7 ms vs 0.4 ms for a 4 MB one), and the copy is small.
MAP_FROM_BYTES = 1 << 20


def _map(fd: int) -> mmap.mmap:
    """A read-only map of the whole file ``fd``. Where the platform can (Linux), its pages are
    mapped in one call (``MAP_POPULATE``) rather than one fault at a time as the reader reaches
    them: the reader touches every page anyway (measured: 1.0 ms less on a 40 MB log, about
    two thirds of the time the faults took)."""
    if hasattr(mmap, "MAP_POPULATE"):
        return mmap.mmap(fd, 0, flags=mmap.MAP_SHARED | mmap.MAP_POPULATE, prot=mmap.PROT_READ)
    return mmap.mmap(fd, 0, access=mmap.ACCESS_READ)


@contextlib.contextmanager
def _log_bytes(p: str) -> Iterator[Any]:
    """The bytes of the log file ``p``: for a file of ``MAP_FROM_BYTES`` or more, a read-only
    uint8 array over a memory map of the file, which the readers decode in place (the file is
    never copied, its pages are mapped from the page cache); a smaller file, or one
    that cannot be mapped, is read into ``bytes``. While mapped, the file must not be truncated
    by another process (reading a page that no longer exists stops the process, as for any
    memory-mapped reader); a file that grows is harmless, the bytes present when it was opened
    are read."""
    if not os.path.exists(p):
        raise InvalidParameterError(f"path: {p!r} does not exist")
    if not os.path.isfile(p):
        raise InvalidParameterError(f"path: {p!r} is not a regular file")
    m: Optional[mmap.mmap] = None
    data: Any = b""
    try:
        with builtins.open(p, "rb") as f:
            if os.fstat(f.fileno()).st_size >= MAP_FROM_BYTES:
                try:
                    m = _map(f.fileno())
                except (ValueError, OSError):
                    m = None
            if m is None:
                data = f.read()
    except OSError as exc:
        raise InvalidParameterError(f"path: cannot read {p!r} ({exc.strerror or exc})") from None
    if m is None:
        yield data
        return
    arr = np.frombuffer(m, dtype=np.uint8)
    try:
        yield arr
    finally:
        del arr
        try:
            m.close()
        except BufferError:  # a view still alive (in a traceback): the map closes with it
            pass


def read_bytes(data: Any, topics: Any = None, fields: Any = None, index: int = 0) -> FlightLog:
    """Like :func:`open`, for a log held in memory (``bytes``, ``bytearray`` or ``memoryview``)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise InvalidParameterError(f"data: expected bytes, got {type(data).__name__}")
    # A bytearray or memoryview is copied: its owner could change it while it is decoded.
    b = data if isinstance(data, bytes) else bytes(data)
    topics, fields = _selection(topics, fields)
    index = _log_index(index)
    _refuse(_core.logs_detect(b[:4096]))
    return FlightLog(_core.logs_read_log(b, index, topics, fields))


def detect(path: Any) -> Optional[str]:
    """The format key (``"ulog"``, ``"dataflash"``, ``"dataflash_text"``, ``"blackbox"``) of the
    file at ``path`` from its first bytes, or None when no known format matches."""
    p = _path(path)
    if not os.path.isfile(p):
        raise InvalidParameterError(f"path: {p!r} is not an existing regular file")
    try:
        with builtins.open(p, "rb") as f:
            head = f.read(4096)
    except OSError as exc:
        raise InvalidParameterError(f"path: cannot read {p!r} ({exc.strerror or exc})") from None
    return _core.logs_detect(head)


# -- writer -----------------------------------------------------------------------------

_DTYPES = {
    np.dtype(np.int8): "int8",
    np.dtype(np.uint8): "uint8",
    np.dtype(np.int16): "int16",
    np.dtype(np.uint16): "uint16",
    np.dtype(np.int32): "int32",
    np.dtype(np.uint32): "uint32",
    np.dtype(np.int64): "int64",
    np.dtype(np.uint64): "uint64",
    np.dtype(np.float32): "float32",
    np.dtype(np.float64): "float64",
}


def _timestamps(x: Any, what: str) -> np.ndarray:
    try:
        a = np.asarray(x)
    except (ValueError, TypeError):
        raise DTypeError(f"{what}: expected an array of microsecond timestamps") from None
    if a.dtype.kind not in "iuf" or a.dtype.kind == "b":
        raise DTypeError(f"{what}: expected integer microseconds, got dtype {a.dtype}")
    if a.ndim != 1:
        raise ShapeError(f"{what}: expected a 1-D array, got shape {a.shape}")
    if a.dtype.kind == "f":
        if not np.all(np.isfinite(a)):
            raise InvalidParameterError(f"{what}: timestamps must be finite")
        if np.any(a != np.round(a)):
            raise InvalidParameterError(f"{what}: timestamps are integer microseconds; got fractional values")
    if a.size and (np.any(a < 0) or np.any(a.astype(np.float64) >= 2.0**64)):
        raise InvalidParameterError(f"{what}: timestamps must be in 0 .. 2**64 - 1 microseconds")
    a = a.astype(np.uint64)
    if a.size > 1 and np.any(a[1:] < a[:-1]):
        raise InvalidParameterError(f"{what}: timestamps must be non-decreasing")
    return a


def _field(name: str, x: Any, n: int) -> Tuple[int, np.ndarray, str]:
    try:
        a = np.asarray(x)
    except (ValueError, TypeError):
        raise DTypeError(f"{name}: expected a numeric array") from None
    if a.dtype == np.bool_:
        a, dt = a.astype(np.int8), "bool"
    elif a.dtype.newbyteorder("=") in _DTYPES:
        a = a.astype(a.dtype.newbyteorder("="))
        dt = _DTYPES[a.dtype]
    else:
        raise DTypeError(f"{name}: dtype {a.dtype} cannot be stored in a ULog (use bool, (u)int8..64, float32 or float64)")
    if a.ndim == 1:
        length = 0
    elif a.ndim == 2:
        length = a.shape[1]
        if length == 0:
            raise ShapeError(f"{name}: an array field needs at least one column, got shape {a.shape}")
    else:
        raise ShapeError(f"{name}: expected shape (N,) or (N, k), got {a.shape}")
    if a.shape[0] != n:
        raise ShapeError(f"{name}: {a.shape[0]} records but {n} timestamps")
    return length, np.ascontiguousarray(a).reshape(-1), dt


def _level(v: Any, what: str) -> int:
    if isinstance(v, str) and v.upper() in LEVELS:
        return 48 + LEVELS.index(v.upper())
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 0 <= int(v) <= 7:
        return 48 + int(v)
    raise InvalidParameterError(f"{what}: expected a level 0..7 or one of {LEVELS}, got {v!r}")


def write_ulog(
    path: Any,
    topics: Mapping[Any, Mapping[str, Any]],
    timestamps: Any,
    parameters: Optional[Mapping[str, Any]] = None,
    info: Optional[Mapping[str, Any]] = None,
    messages: Optional[Sequence[Sequence[Any]]] = None,
    start_timestamp: int = 0,
    dropouts: Optional[Sequence[Sequence[Any]]] = None,
    sync_every: int = 500,
) -> Path:
    """Writes a PX4 ULog file (version 1) atomically and returns its path.

    ``topics``: {name or (name, instance): {field: array}}; an (N,) array is a scalar field, an
    (N, k) array the array field ``field[0..k-1]``; the ULog type follows the dtype (bool,
    (u)int8..64, float32, float64; lists become float64 or int64). The name ``timestamp`` is
    reserved. ``timestamps``: one array of microseconds since boot for every topic, or
    {same keys: array}; non-decreasing per topic. ``parameters``: {name: int (int32) or float
    (stored as float32)}; ``info``: {name: str, int, float, bool or bytes}; ``messages``:
    [(timestamp µs, level 0..7 or name, text[, tag])]; ``dropouts``: [(timestamp µs, duration
    ms)]. Records, messages and dropouts are written in time order, with a sync message every
    ``sync_every`` records (0: none). Values are stored as given (NaN included, as PX4 does).
    """
    p = _path(path)
    if os.path.isdir(p):
        raise InvalidParameterError(f"path: {p!r} is a directory")
    parent = os.path.dirname(p) or "."
    if not os.path.isdir(parent):
        raise InvalidParameterError(f"path: the folder {parent!r} does not exist")
    if os.path.exists(p) and not os.path.isfile(p):
        raise InvalidParameterError(f"path: {p!r} exists and is not a regular file")
    if not isinstance(topics, Mapping) or not topics:
        raise InvalidParameterError("topics: expected a non-empty dict {name: {field: array}}")
    if (
        isinstance(start_timestamp, bool)
        or not isinstance(start_timestamp, (int, np.integer))
        or not 0 <= int(start_timestamp) < 2**64
    ):
        raise InvalidParameterError(f"start_timestamp: expected integer microseconds in 0 .. 2**64 - 1, got {start_timestamp!r}")
    if isinstance(sync_every, bool) or not isinstance(sync_every, (int, np.integer)) or not 0 <= int(sync_every) <= 10**9:
        raise InvalidParameterError(f"sync_every: expected an integer in 0 .. 10**9, got {sync_every!r}")
    for what, given, kind in (
        ("parameters", parameters, Mapping),
        ("info", info, Mapping),
        ("messages", messages, (list, tuple)),
        ("dropouts", dropouts, (list, tuple)),
    ):
        if given is not None and not isinstance(given, kind):
            raise InvalidParameterError(
                f"{what}: expected {'a dict' if kind is Mapping else 'a list'} or None, got {type(given).__name__}"
            )
    shared = None if isinstance(timestamps, Mapping) else _timestamps(timestamps, "timestamps")
    spec: List[Any] = []
    for key, fields in topics.items():
        if isinstance(key, tuple) and len(key) == 2:
            name, inst = key
        else:
            name, inst = key, 0
        if (
            not isinstance(name, str)
            or isinstance(inst, bool)
            or not isinstance(inst, (int, np.integer))
            or not 0 <= int(inst) <= 255
        ):
            raise InvalidParameterError(f"topics: keys are a name or (name, instance 0..255), got {key!r}")
        if shared is not None:
            ts = shared
        else:
            assert isinstance(timestamps, Mapping)
            if key not in timestamps:
                raise ShapeError(f"timestamps: no entry for topic {key!r}")
            ts = _timestamps(timestamps[key], f"timestamps[{key!r}]")
        if not isinstance(fields, Mapping):
            raise InvalidParameterError(f"topics[{key!r}]: expected a dict {{field: array}}")
        fl = []
        for fname, arr in fields.items():
            if not isinstance(fname, str):
                raise InvalidParameterError(f"topics[{key!r}]: field names must be str, got {fname!r}")
            length, flat, dt = _field(f"{name}.{fname}", arr, ts.shape[0])
            fl.append((fname, length, flat, dt))
        spec.append((name, int(inst), ts, fl))
    params = []
    for k, v in (parameters or {}).items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise InvalidParameterError(f"parameters[{k!r}]: expected an int or a float, got {type(v).__name__}")
        if isinstance(v, (float, np.floating)) and not (math.isfinite(float(v)) and abs(float(v)) <= 3.4028234663852886e38):
            raise InvalidParameterError(f"parameters[{k!r}] = {v!r}: a float parameter must be finite and fit in float32")
        params.append((str(k), int(v) if isinstance(v, (int, np.integer)) else float(v)))
    inf = []
    for k, v in (info or {}).items():
        if isinstance(v, (np.integer, np.floating)):
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            raise InvalidParameterError(f"info[{k!r}] = {v!r}: must be finite")
        inf.append((str(k), v))
    msgs = []
    for i, m in enumerate(messages or []):
        if not isinstance(m, (list, tuple)) or len(m) not in (3, 4):
            raise InvalidParameterError(f"messages[{i}]: expected (timestamp, level, text[, tag]), got {m!r}"[:200])
        ts_m = _timestamps([m[0]], f"messages[{i}] timestamp")[0]
        if not isinstance(m[2], str):
            raise InvalidParameterError(f"messages[{i}]: the text must be a str")
        tag = None
        if len(m) == 4 and m[3] is not None:
            if isinstance(m[3], bool) or not isinstance(m[3], (int, np.integer)) or not 0 <= int(m[3]) <= 65535:
                raise InvalidParameterError(f"messages[{i}]: the tag must be an integer 0..65535")
            tag = int(m[3])
        msgs.append((int(ts_m), _level(m[1], f"messages[{i}] level"), tag, m[2]))
    drops = []
    for i, dr in enumerate(dropouts or []):
        if not isinstance(dr, (list, tuple)) or len(dr) != 2:
            raise InvalidParameterError(f"dropouts[{i}]: expected (timestamp, duration_ms)")
        ts_d = _timestamps([dr[0]], f"dropouts[{i}] timestamp")[0]
        ms = dr[1]
        if isinstance(ms, bool) or not isinstance(ms, (int, np.integer)) or not 0 <= int(ms) <= 65535:
            raise InvalidParameterError(f"dropouts[{i}]: the duration is integer milliseconds 0..65535, got {ms!r}")
        drops.append((int(ts_d), int(ms)))
    _core.logs_write_ulog(p, int(start_timestamp), spec, params, inf, msgs, drops, int(sync_every))
    return Path(p)


# -- rate loop --------------------------------------------------------------------------

_AXES = {"roll": 0, "pitch": 1, "yaw": 2}
# FRD -> FLU: x kept, y and z negated (a rotation of pi about x).
_FLU_SIGN = (1.0, -1.0, -1.0)

#: PX4 topics of the rate loop, newest generation first: (topic, field pattern with {i}).
PX4_INPUTS = (("vehicle_torque_setpoint", "xyz[{i}]"), ("actuator_controls_0", "control[{i}]"))
PX4_OUTPUTS = (("vehicle_angular_velocity", "xyz[{i}]"), ("sensor_combined", "gyro_rad[{i}]"))
PX4_SETPOINT = ("vehicle_rates_setpoint", ("roll", "pitch", "yaw"))


def _f64(a: Any) -> np.ndarray:
    """A log column as float64. Random bytes in a damaged log can hold a signalling NaN, whose
    cast sets numpy's "invalid value" flag; the NaN itself is kept (as a quiet NaN) and the rate
    loop keeps only the finite runs of its channels, so the flag would only be noise."""
    with np.errstate(invalid="ignore"):
        return np.asarray(a, dtype=np.float64)


def _us(td: TopicData) -> np.ndarray:
    """The record times of ``td`` in µs as int64. A :class:`LogFormatError` when the log's
    ``timestamp`` field of the topic is not an integer (a damaged format definition): a float
    time, NaN included, must not be cast silently."""
    ts = td.timestamp
    if ts.dtype.kind not in "ui":
        raise LogFormatError(
            f"{td.name}.timestamp is {ts.dtype}, not an integer count of microseconds: the log's definition of {td.name} is damaged"
        )
    return ts.astype(np.int64)


def _pick(log: FlightLog, options: Sequence[Tuple[str, str]], i: int) -> Optional[Tuple[str, str, np.ndarray, np.ndarray]]:
    for topic, pattern in options:
        if topic in log:
            td = log[topic]
            f = pattern.format(i=i)
            if f in td and td.n_records >= 2:
                return topic, f, _us(td), _f64(td[f])
    return None


def _on_spans(t: np.ndarray, a: np.ndarray) -> List[Tuple[int, int]]:
    """Intervals [start, end) in µs where the state ``a`` (one bool per record time ``t``) is on;
    a state still on at the last record stays on to the end of time."""
    spans: List[Tuple[int, int]] = []
    start = None
    for k in range(t.size):
        if a[k] and start is None:
            start = int(t[k])
        elif not a[k] and start is not None:
            spans.append((start, int(t[k])))
            start = None
    if start is not None:
        spans.append((start, np.iinfo(np.int64).max))
    return spans


def _armed_spans(log: FlightLog) -> Optional[List[Tuple[int, int]]]:
    """Armed intervals [start, end) in µs from actuator_armed.armed or vehicle_status.arming_state."""
    src = None
    if "actuator_armed" in log and "armed" in log["actuator_armed"]:
        td = log["actuator_armed"]
        src = (_us(td), np.asarray(td["armed"]) != 0)
    elif "vehicle_status" in log and "arming_state" in log["vehicle_status"]:
        td = log["vehicle_status"]
        src = (_us(td), np.asarray(td["arming_state"]) == 2)  # ARMING_STATE_ARMED
    if src is None or src[0].size == 0:
        return None
    t, a = src
    return _on_spans(t, a)


def _segments(t: np.ndarray, max_gap: int) -> List[Tuple[int, int, int, int]]:
    """Runs of the record times ``t`` [µs] with no step above ``max_gap`` and none backwards:
    (first time, last time, first index, last index) each, in record order. A step back in
    time (a damaged record, a clock reset) ends a run like a gap, so that no run mixes records
    out of time order."""
    if t.size == 0:
        return []
    d = np.diff(np.asarray(t, dtype=np.int64))
    cut = np.nonzero((d > max_gap) | (d < 0))[0]
    starts = np.concatenate([[0], cut + 1])
    ends = np.concatenate([cut, [t.size - 1]])
    return [(int(t[a]), int(t[b]), int(a), int(b)) for a, b in zip(starts, ends)]


def _disjoint(t: np.ndarray, runs: List[Tuple[int, int, int, int]]) -> Tuple[List[Tuple[int, int, int, int]], int]:
    """The runs of records ``runs`` (see ``_segments``) of the record times ``t``, taken in
    record order, without the records whose time lies in time already covered by the records
    kept before them (a clock that went back over logged time: such records cannot share one
    time axis with the first ones). A run that meets covered time is cut around it, so that a
    record stamped a little early costs that record, not the rest of its run. Returns the runs
    kept, sorted by time and disjoint, and how many records were left out."""
    kept: List[Tuple[int, int, int, int]] = []
    starts: List[int] = []
    ends: List[int] = []
    left_out = 0

    def keep(run: Tuple[int, int, int, int]) -> None:
        i = bisect.bisect_left(starts, run[0])
        kept.insert(i, run)
        starts.insert(i, run[0])
        ends.insert(i, run[1])

    for r in runs:
        # The kept runs that meet [r first time, r last time] (closed): a slice of the sorted list.
        lo, hi = bisect.bisect_left(ends, r[0]), bisect.bisect_right(starts, r[1])
        if lo >= hi:
            keep(r)
            continue
        tr = np.asarray(t[r[2] : r[3] + 1], dtype=np.int64)
        ks, ke = np.array(starts[lo:hi], dtype=np.int64), np.array(ends[lo:hi], dtype=np.int64)
        j = np.searchsorted(ks, tr, side="right") - 1  # the kept run starting at or before each record
        covered = (j >= 0) & (tr <= ke[np.maximum(j, 0)])
        left_out += int(np.count_nonzero(covered))
        free = np.flatnonzero(~covered)
        if free.size == 0:
            continue
        # Free records between the same two kept runs are one piece (the times are in order).
        cut = np.flatnonzero((np.diff(free) != 1) | (np.diff(j[free]) != 0))
        for a, b in zip(np.concatenate([[0], cut + 1]), np.concatenate([cut, [free.size - 1]])):
            p, q = int(free[a]), int(free[b])
            keep((int(tr[p]), int(tr[q]), r[2] + p, r[2] + q))
    return kept, left_out


def _normalise(spans: Sequence[Tuple[int, int]]) -> List[Tuple[int, int]]:
    """Spans (start, end) sorted by start, empty or reversed ones dropped and overlapping ones
    merged; spans that only touch stay apart (a split at an instant, such as a dropout of 0 ms,
    stays a split)."""
    out: List[Tuple[int, int]] = []
    for a, b in sorted(p for p in spans if p[1] > p[0]):
        if out and a < out[-1][1]:
            if b > out[-1][1]:
                out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


def _intersect(a: Sequence[Tuple[int, int]], b: Sequence[Tuple[int, int]]) -> List[Tuple[int, int]]:
    """Where both sets of time spans (start, end) hold: the non-empty overlaps of a span of
    ``a`` with a span of ``b``, in time order. One sweep over both lists (sorted and merged
    first), so the time is linear in their lengths: a damaged log can have thousands of gaps
    in each channel."""
    a, b = _normalise(a), _normalise(b)
    out = []
    i = j = 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        if hi > lo:
            out.append((lo, hi))
        # The span that ends first meets nothing further in the other list.
        if a[i][1] <= b[j][1]:
            i += 1
        else:
            j += 1
    return out


def _subtract(spans: Sequence[Tuple[int, int]], removed: Sequence[Tuple[int, int]]) -> List[Tuple[int, int]]:
    """``spans`` without the time of the ``removed`` spans [start, end] (dropouts, disarmed
    stretches): the spans intersected with what lies between the removed ones, in one sweep."""
    keep = []
    prev = -(2**62)
    for a, b in sorted(removed):
        keep.append((prev, a))
        prev = max(prev, b)
    keep.append((prev, 2**62))
    return _intersect(spans, keep)


class Channel(NamedTuple):
    """One signal of a rate-loop preset: where it comes from and its samples."""

    topic: str
    field: str
    timestamp: np.ndarray  # int64 µs, the clock of the log
    values: np.ndarray  # float64, already in the preset's units and in FLU


class Preset(NamedTuple):
    """What a flight stack's preset hands to :func:`rate_loop` for one axis.

    ``u``: the rate controller's output (torque setpoint, PID sum); ``y``: the measured rate;
    ``sp``: the rate setpoint (only when asked for). ``armed``: armed spans [start, end) in µs, or
    ``None`` when the log does not say. ``units`` maps ``"y"`` and each input name to its unit.
    """

    u: Channel
    y: Channel
    sp: Optional[Channel]
    armed: Optional[List[Tuple[int, int]]]
    units: Dict[str, str]
    frame: str
    source_frame: str


def _missing_rate_loop(log: FlightLog, missing: List[str]) -> MissingTopicError:
    return MissingTopicError(
        f"rate_loop: the log has no rate-loop data ({'; '.join(missing)}); topics present: {', '.join(log.topics()[:80])}",
        missing=missing,
    )


def _preset_px4(log: FlightLog, i: int, setpoint: bool, armed_only: bool) -> Preset:
    """PX4: torque setpoint (normalised) -> angular velocity (rad/s), FRD converted to FLU."""
    sign = _FLU_SIGN[i]
    u = _pick(log, PX4_INPUTS, i)
    y = _pick(log, PX4_OUTPUTS, i)
    missing = []
    if u is None:
        missing.append("input: none of " + ", ".join(t for t, _ in PX4_INPUTS))
    if y is None:
        missing.append("output: none of " + ", ".join(t for t, _ in PX4_OUTPUTS))
    sp = None
    if setpoint:
        if PX4_SETPOINT[0] in log and PX4_SETPOINT[1][i] in log[PX4_SETPOINT[0]]:
            td = log[PX4_SETPOINT[0]]
            f = PX4_SETPOINT[1][i]
            sp = Channel(PX4_SETPOINT[0], f, _us(td), sign * _f64(td[f]))
        else:
            missing.append(f"setpoint: {PX4_SETPOINT[0]}")
    if missing:
        raise _missing_rate_loop(log, missing)
    assert u is not None and y is not None
    uc = Channel(u[0], u[1], u[2], sign * u[3])
    yc = Channel(y[0], y[1], y[2], sign * y[3])
    units = {"y": "rad/s", f"{uc.topic}.{uc.field}": "normalised torque setpoint [-1, 1]"}
    if sp is not None:
        units[f"{sp.topic}.{sp.field}"] = "rad/s"
    return Preset(uc, yc, sp, _armed_spans(log) if armed_only else None, units, "FLU", "FRD")


#: Rate-loop presets by log format key (FlightLog.format).
_PRESETS: Dict[str, Callable[[FlightLog, int, bool, bool], Preset]] = {"ulog": _preset_px4}


# -- Betaflight --------------------------------------------------------------------------
#
# A blackbox file holds one log per arming: ``open(path, index=k)`` reads log k (0-based),
# ``log_count(path)`` counts them, ``FlightLog.log_index`` / ``log_count`` say which one a log
# is. Topics: ``main`` (I and P frames, the header's field names, ``timestamp`` = the unwrapped
# ``time`` in µs), ``slow`` (flight-mode and state flags), ``gnss``, ``gnss_home`` and
# ``events`` (``event`` code, ``arg0``, ``arg1``: flight mode new/old flags, disarm reason,
# logging-resume iteration/time, ...; also listed in ``messages``). Headers: ``info`` (product,
# firmware, board, craft, frame intervals, field definitions) and ``parameters`` (the tune).
# Values are the integers the log stores (gyroADC and setpoint in deg/s, accSmooth in LSB,
# motor in the ESC protocol's units, axisP/I/D/F in Betaflight's PID-sum units).

_READABLE.add("blackbox")

#: Blackbox event codes (``events["event"]``).
BLACKBOX_EVENTS = {
    0: "sync beep",
    13: "in-flight adjustment",
    14: "logging resume",
    15: "disarm",
    30: "flight mode",
    40: "IMU failure",
    255: "log end",
}

#: The terms whose sum is the rate controller's output (Betaflight's ``pidSum``), by axis.
BETAFLIGHT_PID_TERMS = ("axisP[{i}]", "axisI[{i}]", "axisD[{i}]", "axisF[{i}]")
#: Quad-X motor mix of Betaflight (motor 0 rear right, 1 front right, 2 rear left, 3 front
#: left): the roll, pitch and yaw coefficient of each motor.
BETAFLIGHT_QUADX_MIX = ((-1.0, 1.0, -1.0), (-1.0, -1.0, 1.0), (1.0, 1.0, 1.0), (1.0, -1.0, -1.0))


def _log_index(index: Any) -> int:
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= int(index) <= 10**6:
        raise InvalidParameterError(f"index: expected a log index, an integer in 0 .. 10**6, got {index!r}"[:200])
    return int(index)


def log_count(path: Any) -> int:
    """Number of logs in the file at ``path``: a Betaflight blackbox file holds one per arming
    (read log k with ``open(path, index=k)``); the other formats hold one."""
    p = _path(path)
    with _log_bytes(p) as data:
        return int(_core.logs_log_count(data))


def _truthy(v: Any) -> bool:
    """A header flag: an integer, or a string such as "1" / "ON"."""
    if isinstance(v, str):
        return v.strip().upper() in ("1", "ON", "TRUE")
    return bool(v)


def _gyro_scale(log: FlightLog) -> float:
    """deg/s per gyroADC unit: the ``gyro_scale`` header (an IEEE float as hex), 1 when absent."""
    v = log.parameters.get("gyro_scale")
    if isinstance(v, str) and v.lower().startswith("0x"):
        import struct

        try:
            f = float(struct.unpack("<f", struct.pack("<I", int(v, 16) & 0xFFFFFFFF))[0])
        except (ValueError, struct.error):
            return 1.0
        if math.isfinite(f) and f > 0:
            return f
    return 1.0


def _betaflight_armed(log: FlightLog, main_t: np.ndarray) -> List[Tuple[int, int]]:
    """Armed spans [start, end) in µs.

    A blackbox log is written from arming to disarming, so the log span is the armed span; a
    ``disarm`` event (code 15) ends it early, and while the slow frames say the ARM mode is off
    (``flightModeFlags`` bit 0, Betaflight's BOXARM) the craft counts as disarmed.
    """
    if main_t.size == 0:
        return []
    start, end = int(main_t[0]), int(main_t[-1]) + 1
    if "events" in log:
        ev = log["events"]
        codes = np.asarray(ev["event"]) if "event" in ev else np.zeros(0)
        disarm = _us(ev)[codes == 15]
        if disarm.size:
            end = min(end, int(disarm[0]))
    spans = [(start, end)] if end > start else []
    if "slow" in log and "flightModeFlags" in log["slow"] and log["slow"].n_records:
        sl = log["slow"]
        t = _us(sl)
        on = (np.asarray(sl["flightModeFlags"]).astype(np.int64) & 1) != 0
        off = np.flatnonzero(~on)
        nxt = np.append(t[1:], end)
        spans = _subtract(spans, [(int(t[k]), int(nxt[k])) for k in off])
    return spans


def _preset_betaflight(log: FlightLog, i: int, setpoint: bool, armed_only: bool) -> Preset:
    """Betaflight / INAV / Cleanflight blackbox: PID sum -> gyro rate.

    Input ``u``: the rate controller's output, ``axisP[i] + axisI[i] + axisD[i] (+ axisF[i])``
    of the terms the log has (Betaflight does not log yaw D when it is 0), in Betaflight's
    PID-sum units (the mixer divides them by 1000); with ``input="motor"``, the quad-X motor
    mix of ``motor[0..3]`` for the axis (:data:`BETAFLIGHT_QUADX_MIX`, divided by 4) in the
    ESC command's units. Output ``y``: ``gyroADC[i]`` (deg/s times the ``gyro_scale`` header)
    converted to rad/s. Setpoint: ``setpoint[i]`` (deg/s) in rad/s.

    Axes: Betaflight's body axes are roll positive right wing down, pitch positive nose down,
    yaw positive nose left (its mixer raises the rear motors for positive pitch and negates the
    yaw sum before mixing); that is the FLU frame (x forward, y left, z up), so no component
    changes sign and ``source_frame`` is ``"FLU"``.
    """
    input = getattr(log, "rate_loop_input", "pid")
    if "main" not in log:
        raise _missing_rate_loop(log, ["main frames"])
    m = log["main"]
    t = _us(m)
    missing = []
    deg = math.pi / 180.0
    gname = f"gyroADC[{i}]"
    if gname not in m:
        missing.append(f"output: main.{gname}")
    if input == "pid":
        terms = [p.format(i=i) for p in BETAFLIGHT_PID_TERMS if p.format(i=i) in m]
        if not any(x.startswith("axisP") for x in terms):
            missing.append(f"input: main.axisP[{i}]")
        field = "+".join(terms)
        uval = np.zeros(t.size)
        for x in terms:
            uval = uval + _f64(m[x])
        uunit = "Betaflight PID-sum units (pidSum; the mixer scales by 1/1000)"
    elif input == "motor":
        mot = [f"motor[{k}]" for k in range(4)]
        if not all(x in m for x in mot):
            missing.append("input: main.motor[0..3]")
            uval = np.zeros(t.size)
        else:
            # The mix projects the motor commands back onto the axis: u = sum_k mix[k][i] *
            # motor[k] / 4. With the table's signs a positive PID sum raises u on every axis, yaw
            # included (on btfl_002.bbl the yaw projection follows the yaw PID sum with
            # correlation +0.995; negating it, as a reading of the mixer's yaw inversion
            # suggests, gives -0.995). yaw_motors_reversed flips the yaw column.
            sign = -1.0 if i == 2 and _truthy(log.parameters.get("yaw_motors_reversed", 0)) else 1.0
            uval = np.zeros(t.size)
            for k in range(4):
                uval = uval + BETAFLIGHT_QUADX_MIX[k][i] * _f64(m[mot[k]])
            uval = uval * (sign / 4.0)
        field = f"quadX mix of motor[0..3], axis {i}"
        uunit = "ESC command units (mean of the signed motor commands)"
    else:
        raise InvalidParameterError(f"input: expected 'pid' or 'motor', got {input!r}")
    sp = None
    if setpoint:
        sname = f"setpoint[{i}]"
        if sname in m:
            sp = Channel("main", sname, t, _f64(m[sname]) * deg)
        else:
            missing.append(f"setpoint: main.{sname} (Betaflight before 3.2 does not log it)")
    if missing:
        raise _missing_rate_loop(log, missing)
    yc = Channel("main", gname, t, _f64(m[gname]) * (_gyro_scale(log) * deg))
    uc = Channel("main", field, t, uval)
    units = {"y": "rad/s", f"main.{field}": uunit}
    if sp is not None:
        units[f"main.{sp.field}"] = "rad/s"
    return Preset(uc, yc, sp, _betaflight_armed(log, t) if armed_only else None, units, "FLU", "FLU")


_PRESETS["blackbox"] = _preset_betaflight


def rate_loop_betaflight(log: FlightLog, axis: str = "roll", input: str = "pid", **kwargs: Any) -> IdData:
    """:func:`rate_loop` of a blackbox log with the input chosen: ``"pid"`` (the PID sum,
    default, as :func:`rate_loop` uses) or ``"motor"`` (the quad-X motor mix for the axis).
    Other keyword arguments go to :func:`rate_loop`; the log is not modified."""
    import copy

    if not isinstance(log, FlightLog) or log.format != "blackbox":
        raise InvalidParameterError(f"log: expected a blackbox FlightLog, got {getattr(log, 'format', type(log).__name__)!r}")
    if input not in ("pid", "motor"):
        raise InvalidParameterError(f"input: expected 'pid' or 'motor', got {input!r}"[:200])
    view = copy.copy(log)
    view.rate_loop_input = input  # type: ignore[attr-defined]
    return rate_loop(view, axis, **kwargs)


def rate_loop(
    log: FlightLog,
    axis: str = "roll",
    rate: Optional[float] = None,
    max_gap: Optional[float] = None,
    min_duration: float = 1.0,
    armed_only: bool = True,
    setpoint: bool = False,
) -> IdData:
    """Identification data of one axis of the rate loop of a flight log.

    PX4 (ULog): input ``u`` the torque setpoint (``vehicle_torque_setpoint.xyz``, or
    ``actuator_controls_0.control[0..2]`` in logs before it existed), normalised [-1, 1];
    output ``y`` the angular rate in rad/s (``vehicle_angular_velocity.xyz``, or
    ``sensor_combined.gyro_rad``); with ``setpoint=True`` the rate setpoint
    (``vehicle_rates_setpoint``) becomes a second input. Components are in the FLU body frame
    (PX4's FRD pitch and yaw negated). Other flight stacks: see their presets in this module.
    The result carries ``frame="FLU"``, ``source_frame``, ``sources`` (the topics and fields
    used) and ``method``.

    Resampling: a uniform grid at ``rate`` Hz (default: the slower of the input's and the
    output's median logging rate, so no channel is interpolated beyond what it holds); the
    input is sampled as a zero-order hold (the newest setpoint published at or before each grid
    time, as the mixer receives it), the output by linear interpolation between samples.
    Times are the records' timestamps.

    Experiments: the log is split wherever either channel has a gap longer than ``max_gap``
    seconds (default 5 median sample intervals of that channel), at each logger dropout, and at
    arming changes (with ``armed_only``, only armed spans are kept; logs without arming
    information count as armed throughout). Spans shorter than ``min_duration`` seconds are
    dropped; the rest are merged with :meth:`IdData.merge`, so no regressor crosses a gap. The
    grid of experiment k starts at ``start_timestamps[k]`` µs (exact; ``t_start`` is in seconds).

    Records out of time order (a damaged log): a step back in time splits a channel like a gap,
    and a record whose time lies in time that the channel's earlier records already cover is
    left out (it cannot share one time axis with them); ``left_out`` counts those per channel
    ({"topic.field": records}) and ``method`` says so. A topic whose ``timestamp`` field is not
    an integer raises :class:`LogFormatError`.
    """
    if not isinstance(log, FlightLog):
        raise InvalidParameterError(f"log: expected a FlightLog (qi.logs.open), got {type(log).__name__}")
    preset_fn = _PRESETS.get(log.format or "")
    if preset_fn is None:
        raise LogFormatError(f"rate_loop: no rate-loop preset for {log.format_name} logs")
    if not isinstance(axis, str) or axis not in _AXES:
        raise InvalidParameterError(f"axis: expected one of {list(_AXES)}, got {axis!r}")
    if not isinstance(armed_only, bool) or not isinstance(setpoint, bool):
        raise InvalidParameterError("armed_only and setpoint: expected True or False")
    min_duration = positive(min_duration, "min_duration")
    if rate is not None:
        rate = positive(rate, "rate")
    if max_gap is not None:
        max_gap = positive(max_gap, "max_gap")
    pre = preset_fn(log, _AXES[axis], setpoint, armed_only)
    u, y, sp = pre.u, pre.y, pre.sp
    chans = [u, y] + ([sp] if sp is not None else [])
    med = []
    for c in chans:
        steps = np.diff(c.timestamp)
        steps = steps[steps > 0]
        if steps.size == 0:
            raise TooShortError(f"rate_loop: {c.topic} has no two records at different times")
        med.append(float(np.median(steps)))
    if rate is None:
        ts_us = max(med[0], med[1])
    else:
        ts_us = 1e6 / rate
        if ts_us < 1.0:
            raise InvalidParameterError(f"rate = {rate!r}: above 1 MHz, finer than the microsecond timestamps")
    # Each channel in runs of records in time order without gaps; a span of the data is where
    # every channel has a run (and no dropout, and armed), so each span lies in one run of
    # each channel and is resampled from that run's records alone.
    runs: List[List[Tuple[int, int, int, int]]] = []
    left_out: Dict[str, int] = {}
    spans: List[Tuple[int, int]] = []
    for k, c in enumerate(chans):
        gap = 5.0 * med[k] if max_gap is None else max_gap * 1e6
        kept, n_out = _disjoint(c.timestamp, _segments(c.timestamp, int(min(gap, 2**62))))
        runs.append(kept)
        if n_out:
            left_out[f"{c.topic}.{c.field}"] = n_out
        seg = [(r[0], r[1]) for r in kept]
        spans = seg if k == 0 else _intersect(spans, seg)
    if log.dropouts:
        spans = _subtract(spans, [(int(d.timestamp), int(d.timestamp) + 1000 * int(d.duration_ms)) for d in log.dropouts])
    arm = pre.armed
    if arm is not None:
        spans = _intersect(spans, arm)
    pieces = []
    tcs = [c.timestamp.astype(np.float64) for c in chans]
    run_starts = [[r[0] for r in rk] for rk in runs]
    for s, e in spans:
        if (e - s) * 1e-6 < min_duration:
            continue
        n = int(math.floor((e - s) / ts_us)) + 1
        if n > MAX_GRID:
            raise InvalidParameterError(
                f"rate = {rate!r}: the span of {(e - s) * 1e-6:.1f} s would need {n} samples (limit {MAX_GRID})"
            )
        grid = s + ts_us * np.arange(n)
        cols = []
        for k, c in enumerate(chans):
            r = runs[k][bisect.bisect_right(run_starts[k], s) - 1]
            tc, vc = tcs[k][r[2] : r[3] + 1], c.values[r[2] : r[3] + 1]
            if k == 1:
                cols.append(np.interp(grid, tc, vc))  # output: linear interpolation
            else:
                j = np.searchsorted(tc, grid, side="right") - 1  # input: zero-order hold
                cols.append(vc[np.clip(j, 0, vc.size - 1)])
        yv = cols[1]
        uv = np.column_stack([cols[0]] + ([cols[2]] if sp is not None else []))
        if not (np.all(np.isfinite(yv)) and np.all(np.isfinite(uv))):
            # Logs mark invalid samples with NaN: keep the finite runs only.
            ok = np.isfinite(yv) & np.all(np.isfinite(uv), axis=1)
            edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
            for a, b in zip(edges[::2], edges[1::2]):
                if (b - a) * ts_us * 1e-6 >= min_duration:
                    pieces.append((yv[a:b], uv[a:b], int(round(grid[a]))))
            continue
        pieces.append((yv, uv, int(s)))
    if not pieces:
        raise TooShortError(
            f"rate_loop: no span of at least {min_duration} s with {u.topic} and {y.topic} both present"
            + (" while armed" if arm is not None else "")
            + f" ({len(spans)} candidate spans)"
        )
    names = [f"{u.topic}.{u.field}"] + ([f"{sp.topic}.{sp.field}"] if sp is not None else [])
    units = dict(pre.units)
    ts = ts_us * 1e-6
    parts = [
        IdData(yv, uv, ts, output_names=[f"{y.topic}.{y.field}"], input_names=names, units=units, t_start=t0 * 1e-6)
        for yv, uv, t0 in pieces
    ]
    data = IdData.merge(*parts) if len(parts) > 1 else parts[0]
    data.units = units
    data.frame = pre.frame  # type: ignore[attr-defined]
    data.source_frame = pre.source_frame  # type: ignore[attr-defined]
    data.axis = axis  # type: ignore[attr-defined]
    # Exact grid origins in µs of the log's clock (t_start in seconds rounds for epoch-based clocks).
    data.start_timestamps = [t0 for _, _, t0 in pieces]  # type: ignore[attr-defined]
    data.sources = {"input": names[0], "output": f"{y.topic}.{y.field}", "setpoint": names[1] if sp is not None else None}  # type: ignore[attr-defined]
    data.method = (  # type: ignore[attr-defined]
        f"uniform grid at {1.0 / ts:.6g} Hz from the record timestamps; input(s) zero-order hold, "
        f"output linear interpolation; split at gaps, dropouts" + (" and arming changes" if arm is not None else "")
    )
    if left_out:
        back = ", ".join(f"{n} of {name}" for name, n in left_out.items())
        data.method += f"; records whose time went back over time already logged left out ({back})"  # type: ignore[attr-defined]
    #: {channel: records left out because their timestamps went back over time already logged}
    data.left_out = left_out  # type: ignore[attr-defined]
    return data


# -- step response --------------------------------------------------------------------

#: Largest step-response window accepted, in samples (the core's limit).
MAX_STEP_WINDOW = 1 << 20


def _fraction(value: Any, name: str, lo_open: bool, hi_open: bool) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"{name} = {value!r}: must be a number")
    v = float(value)
    ok = math.isfinite(v) and (v > 0 if lo_open else v >= 0) and (v < 1 if hi_open else v <= 1)
    if not ok:
        lo, hi = "(" if lo_open else "[", ")" if hi_open else "]"
        raise InvalidParameterError(f"{name} = {value!r}: must be a fraction in {lo}0, 1{hi}")
    return v


def _samples(seconds: Any, ts: float, name: str, lo: int) -> int:
    s = positive(seconds, name)
    n = s / ts
    if n > MAX_STEP_WINDOW:
        err = ResourceLimitError(
            f"{name} = {seconds!r} s: {n:.3g} samples at {1 / ts:.6g} Hz, above the limit of {MAX_STEP_WINDOW}"
        )
        err.what, err.requested, err.limit = name, int(min(n, 2**62)), MAX_STEP_WINDOW
        raise err
    k = int(round(n))
    if k < lo:
        raise InvalidParameterError(f"{name} = {seconds!r} s: only {k} samples at {1 / ts:.6g} Hz, at least {lo} needed")
    return k


class StepResponse:
    """Closed-loop step response estimated from ordinary flight data (:func:`step_response`).

    ``t`` [s] and ``response``: the weighted mean unit-step response of the usable windows,
    ``spread`` its weighted standard deviation; ``responses`` (one row per usable window) and
    their ``weights``; ``windows``: every window as ``{experiment, start, t_start, activity,
    used}``; ``n_windows`` (usable) and ``n_windows_total``; ``final_value`` (mean of the last
    fifth of the response), ``peak``, ``peak_time``, ``rise_time`` (10-90 % of the final value,
    s), ``overshoot`` (% of the final value), ``settling_time`` (s, within ``settle_band`` of the
    final value); metrics that are not defined (a final value <= 0, a level never reached, not
    settled within the response) are ``None``. ``options``, ``axis``, ``sources``, ``method``.
    """

    def __init__(self, d: Mapping[str, Any]) -> None:
        self.ts = float(d["ts"])
        self.response = np.asarray(d["response"], dtype=np.float64)
        self.t = self.ts * np.arange(self.response.size)
        self.spread = np.asarray(d["spread"], dtype=np.float64)
        self.responses = np.asarray(d["responses"], dtype=np.float64).reshape(-1, self.response.size)
        self.weights = np.asarray(d["weights"], dtype=np.float64)
        self.windows: List[Dict[str, Any]] = [dict(w) for w in d["windows"]]
        self.n_windows = int(self.responses.shape[0])
        self.n_windows_total = len(self.windows)
        self.final_value = float(d["final_value"])
        self.peak = float(d["peak"])
        self.peak_time = float(d["peak_time"])
        self.rise_time: Optional[float] = None if d.get("rise_time") is None else float(d["rise_time"])
        self.overshoot: Optional[float] = None if d.get("overshoot") is None else float(d["overshoot"])
        self.settling_time: Optional[float] = None if d.get("settling_time") is None else float(d["settling_time"])
        self.options: Dict[str, Any] = dict(d.get("options") or {})
        self.axis: Optional[str] = d.get("axis")
        self.sources: Dict[str, Any] = dict(d.get("sources") or {})
        self.method: str = str(d.get("method", ""))
        for a in (self.response, self.t, self.spread, self.responses, self.weights):
            a.setflags(write=False)

    def metrics(self) -> Dict[str, Any]:
        """Rise time, overshoot, settling time, final value, peak and window counts as plain data."""
        return {
            "axis": self.axis,
            "rise_time": self.rise_time,
            "overshoot": self.overshoot,
            "settling_time": self.settling_time,
            "final_value": self.final_value,
            "peak": self.peak,
            "peak_time": self.peak_time,
            "n_windows": self.n_windows,
            "n_windows_total": self.n_windows_total,
        }

    def summary(self) -> str:
        def ms(v: Optional[float]) -> str:
            return "n/a" if v is None else f"{1e3 * v:.1f} ms"

        ov = "n/a" if self.overshoot is None else f"{self.overshoot:.1f} %"
        return "\n".join(
            [
                f"step response{'' if self.axis is None else ' (' + self.axis + ')'}: "
                f"{self.n_windows} of {self.n_windows_total} windows used",
                f"  rise time (10-90 %): {ms(self.rise_time)}",
                f"  overshoot:           {ov}",
                f"  settling time ({100 * float(self.options.get('settle_band', 0.02)):g} %): {ms(self.settling_time)}",
                f"  final value:         {self.final_value:.3f}",
                f"  peak:                {self.peak:.3f} at {ms(self.peak_time)}",
            ]
        )

    def plot(self, ax: Any = None) -> Any:
        """Mean step response with its spread band, rise time and overshoot marked (see :func:`quadid.plot.step_response`); returns the axes."""
        from . import plot

        return plot.draw(self, ax=ax)

    def _repr_html_(self) -> str:
        """The summary table (notebooks)."""
        from .report import summary_html

        return summary_html(self)

    def __repr__(self) -> str:
        return f"<StepResponse {self.axis} windows={self.n_windows}/{self.n_windows_total} final={self.final_value:.3f}>"

    def to_dict(self) -> Dict[str, Any]:
        return {
            "schema": "quadid/1",
            "kind": "step_response",
            "ts": self.ts,
            "response": self.response.tolist(),
            "spread": self.spread.tolist(),
            "responses": self.responses.tolist(),
            "weights": self.weights.tolist(),
            "windows": [dict(w) for w in self.windows],
            "final_value": self.final_value,
            "peak": self.peak,
            "peak_time": self.peak_time,
            "rise_time": self.rise_time,
            "overshoot": self.overshoot,
            "settling_time": self.settling_time,
            "options": dict(self.options),
            "axis": self.axis,
            "sources": dict(self.sources),
            "method": self.method,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "StepResponse":
        if not isinstance(d, Mapping) or d.get("kind") != "step_response":
            raise InvalidParameterError("StepResponse.from_dict: expected a dict of kind 'step_response'")
        try:
            out = cls(d)
            n = out.response.size
            if n < 2 or out.spread.shape != (n,) or out.weights.shape != (out.n_windows,) or not (out.ts > 0):
                raise ValueError("inconsistent shapes")
            if not all(np.all(np.isfinite(a)) for a in (out.response, out.spread, out.responses, out.weights)):
                raise ValueError("non-finite values")
            return out
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InvalidParameterError(
                f"StepResponse.from_dict: malformed document ({type(exc).__name__}: {exc})"[:300]
            ) from None


def step_response(
    log: Any,
    axis: str = "roll",
    *,
    window: float = 2.0,
    overlap: float = 0.5,
    taper: float = 1.0,
    response: float = 0.5,
    reg: float = 1e-3,
    min_activity: float = 0.05,
    settle_band: float = 0.02,
    rate: Optional[float] = None,
    armed_only: bool = True,
) -> StepResponse:
    """Closed-loop step response setpoint -> measured rate of one axis from an ordinary flight.

    ``log``: a :class:`FlightLog` (its rate loop is taken from :func:`rate_loop` with
    ``setpoint=True``: every flight stack with a preset works; ``rate`` and ``armed_only`` go
    there), or an :class:`~quadid.IdData` whose output is the measured rate and whose LAST input
    is the setpoint (what ``rate_loop(..., setpoint=True)`` returns). Each experiment (span
    without gaps) is analysed separately; no window crosses a gap.

    Method (numerics in ``quadcore::ident::steps``): windows of ``window`` seconds starting
    every ``(1 - overlap) window`` seconds; setpoint and rate of a window multiplied by a Tukey
    taper (``taper`` 0: rectangular, 1: Hann), zero-padded to a power of two >= twice the
    window, and deconvolved in the frequency domain with a Tikhonov regulariser:
    ``H = Z X* / (|X|^2 + reg mean|X|^2)``; the impulse response ``h = IFFT(H)`` is summed into
    the step response over the first ``response`` seconds. A window is usable when the standard
    deviation of its setpoint is > 0 and >= ``min_activity`` (setpoint units: rad/s from
    :func:`rate_loop`; the default 0.05 rad/s, about 3 deg/s, leaves out hover with the sticks
    still, where the rate is mostly noise); usable windows are weighted by that standard
    deviation, the mean response is their weighted mean and ``spread`` the weighted standard
    deviation. Deterministic: no random numbers, no seed; the same data gives the same numbers.

    Raises :class:`TooShortError` when no experiment is one window long or no window is
    usable, :class:`InvalidParameterError` for options out of range (``response`` must not
    exceed ``window``), :class:`ResourceLimitError` for windows above 2**20 samples.
    """
    overlap = _fraction(overlap, "overlap", lo_open=False, hi_open=True)
    taper = _fraction(taper, "taper", lo_open=False, hi_open=False)
    settle_band = _fraction(settle_band, "settle_band", lo_open=True, hi_open=True)
    reg = positive(reg, "reg")
    if isinstance(min_activity, (bool, np.bool_)) or not isinstance(min_activity, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"min_activity = {min_activity!r}: must be a number >= 0")
    min_act = float(min_activity)
    if not (math.isfinite(min_act) and min_act >= 0):
        raise InvalidParameterError(f"min_activity = {min_activity!r}: must be finite and >= 0")
    if isinstance(log, FlightLog):
        data = rate_loop(log, axis=axis, rate=rate, armed_only=armed_only, setpoint=True)
        sources = dict(getattr(data, "sources", {}) or {})
    elif isinstance(log, IdData):
        if rate is not None:
            raise InvalidParameterError("rate: only for a FlightLog (IdData already has its sample time)")
        if not isinstance(axis, str):
            raise InvalidParameterError(f"axis: expected a name, got {axis!r}")
        data = log
        sources = {"output": data.output_names[0], "setpoint": data.input_names[-1]}
    else:
        raise InvalidParameterError(f"log: expected a FlightLog (qi.logs.open) or an IdData, got {type(log).__name__}")
    ts = float(data.ts)
    nw = _samples(window, ts, "window", 16)
    nr = _samples(response, ts, "response", 2)
    if nr > nw:
        raise InvalidParameterError(f"response = {response!r} s is longer than window = {window!r} s")
    exps = data.experiments() if data.n_experiments > 1 else [data]
    sps = [np.ascontiguousarray(e.u[:, -1], dtype=np.float64) for e in exps]
    ys = [np.ascontiguousarray(e.y, dtype=np.float64) for e in exps]
    raw = _core.step_response(sps, ys, ts, nw, overlap, taper, nr, reg, min_act, settle_band)
    t0 = [float(e.time[0]) for e in exps]
    windows = [
        {"experiment": int(r), "start": int(s), "t_start": t0[int(r)] + int(s) * ts, "activity": float(a), "used": bool(u)}
        for r, s, a, u in raw["windows"]
    ]
    opts = {
        "window": nw * ts,
        "window_samples": nw,
        "hop_samples": int(raw["hop"]),
        "overlap": overlap,
        "taper": taper,
        "response": nr * ts,
        "reg": reg,
        "min_activity": min_act,
        "settle_band": settle_band,
    }
    method = (
        f"windows of {nw} samples every {int(raw['hop'])}, Tukey taper {taper:g}, FFT deconvolution with Tikhonov "
        f"regulariser {reg:g} x mean input power, step = cumulative sum of the impulse response; windows with setpoint "
        f"sd >= {min_act:g} used, weighted by that sd"
    )
    return StepResponse(
        {
            "ts": ts,
            "response": raw["mean"],
            "spread": raw["spread"],
            "responses": raw["responses"],
            "weights": raw["weights"],
            "windows": windows,
            "final_value": raw["final_value"],
            "peak": raw["peak"],
            "peak_time": raw["peak_time"],
            "rise_time": raw["rise_time"],
            "overshoot": raw["overshoot"],
            "settling_time": raw["settling_time"],
            "options": opts,
            "axis": axis,
            "sources": sources,
            "method": method,
        }
    )


def _register_step_response() -> None:
    from .io import register_kind

    register_kind("step_response", StepResponse.from_dict)


_register_step_response()


def _steps_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadid steps", description="Step response of one axis of a flight log's rate loop.")
    p.add_argument("file", help="the log file (format recognised from its content)")
    p.add_argument("--axis", default="roll", choices=sorted(_AXES), help="axis (default roll)")
    p.add_argument("--window", type=float, default=2.0, help="window length in seconds (default 2)")
    p.add_argument("--response", type=float, default=0.5, help="response length in seconds (default 0.5)")
    p.add_argument(
        "--min-activity", type=float, default=0.05, help="smallest setpoint sd of a usable window (default 0.05 rad/s)"
    )
    p.add_argument("--json", action="store_true", help="print the metrics and the mean response as JSON")
    return p


def steps_main(argv: Optional[Sequence[str]] = None) -> int:
    """``quadid steps FILE [--axis roll|pitch|yaw] [--window S] [--response S] [--json]``: rise
    time, overshoot, settling time and windows of the rate loop's step response; exit 2 with one
    line on stderr for a file it cannot read or a log without usable rate-loop data."""
    import json

    if argv is None:
        argv = sys.argv[1:]
    if isinstance(argv, (str, bytes)) or not isinstance(argv, (list, tuple)) or not all(isinstance(a, str) for a in argv):
        raise InvalidParameterError(f"argv: expected a list of str arguments, got {argv!r}"[:200])
    try:
        args = _steps_parser().parse_args(list(argv))
    except SystemExit as exc:  # --help (0) or a usage error (2, reported by argparse)
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    try:
        log = open(args.file)
        res = step_response(log, args.axis, window=args.window, response=args.response, min_activity=args.min_activity)
    except (LogFormatError, InvalidParameterError, ShapeError, TooShortError, ResourceLimitError) as exc:
        print(f"quadid steps: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    if args.json:
        out = res.metrics()
        out.update({"path": args.file, "t": res.t.tolist(), "response": res.response.tolist(), "spread": res.spread.tolist()})
        print(json.dumps(out))
        return 0
    print(f"{args.file}: {log.format_name}")
    print(res.summary())
    return 0


# -- ArduPilot --------------------------------------------------------------------------

#: DataFlash letters the writer takes for each numpy dtype (the default letter of a field).
_DF_LETTERS = {
    "int8": "b",
    "uint8": "B",
    "bool": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
    "float32": "f",
    "float64": "d",
}
#: The numpy dtype that holds each numeric DataFlash letter as the writer takes it.
_DF_DTYPES = {
    "b": "int8",
    "B": "uint8",
    "M": "uint8",
    "h": "int16",
    "H": "uint16",
    "i": "int32",
    "I": "uint32",
    "q": "int64",
    "Q": "uint64",
    "f": "float32",
    "d": "float64",
    "g": "float64",
    "c": "float64",
    "C": "float64",
    "e": "float64",
    "E": "float64",
    "L": "float64",
    "a": "int16",
}
_DF_TEXT = {"n": 4, "N": 16, "Z": 64}


def _df_sub(given: Any, what: str, name: str) -> Mapping[str, Any]:
    if given is None:
        return {}
    if not isinstance(given, Mapping):
        raise InvalidParameterError(f"{what}: expected a dict {{message: {{field: value}}}}, got {type(given).__name__}")
    sub = given.get(name, {})
    if not isinstance(sub, Mapping):
        raise InvalidParameterError(f"{what}[{name!r}]: expected a dict {{field: value}}, got {type(sub).__name__}")
    return sub


def _df_field(what: str, x: Any, n: int, letter: Optional[str]) -> Tuple[str, Any, str]:
    """(letter, values, dtype name or "str") of one field to write."""
    if letter is not None and (not isinstance(letter, str) or len(letter) != 1 or letter not in {**_DF_DTYPES, **_DF_TEXT}):
        raise InvalidParameterError(
            f"{what}: format letter {letter!r} is not a DataFlash type letter ({''.join(sorted({**_DF_DTYPES, **_DF_TEXT}))})"
        )
    if isinstance(x, (list, tuple)) and x and all(isinstance(v, str) for v in x):
        x = np.array(x, dtype=str)
    try:
        a = np.asarray(x)
    except (ValueError, TypeError):
        raise DTypeError(f"{what}: expected a numeric array or a list of str") from None
    if a.dtype.kind in "US":
        if a.ndim != 1 or a.shape[0] != n:
            raise ShapeError(f"{what}: expected {n} texts, got shape {a.shape}")
        vals = [str(v) if a.dtype.kind == "U" else bytes(v).decode("latin-1") for v in a.tolist()]
        longest = max((len(v.encode()) for v in vals), default=0)
        if letter is None:
            letter = "n" if longest <= 4 else "N" if longest <= 16 else "Z"
        if letter not in _DF_TEXT:
            raise DTypeError(f"{what}: texts need a text letter (n, N, Z), not {letter!r}")
        if longest > _DF_TEXT[letter]:
            raise InvalidParameterError(
                f"{what}: a text of {longest} bytes does not fit letter {letter!r} ({_DF_TEXT[letter]} bytes)"
            )
        if any("\0" in v for v in vals):
            raise InvalidParameterError(f"{what}: texts must not contain NUL")
        return letter, vals, "str"
    if a.dtype.kind not in "biuf":
        raise DTypeError(f"{what}: dtype {a.dtype} cannot be stored in a DataFlash log (use integers, floats, bool or str)")
    if letter in _DF_TEXT:
        raise DTypeError(f"{what}: letter {letter!r} stores text, got a {a.dtype} array")
    if a.ndim == 2 and (letter == "a" or (letter is None and a.shape[1] == 32 and a.dtype == np.int16)):
        letter = "a"
        if a.shape[1] != 32:
            raise ShapeError(f"{what}: letter 'a' stores 32 int16 values per record, got shape {a.shape}")
    elif a.ndim != 1:
        raise ShapeError(f"{what}: expected shape (N,) (or (N, 32) int16 for letter 'a'), got {a.shape}")
    elif letter == "a":
        raise ShapeError(f"{what}: letter 'a' stores 32 int16 values per record, got shape {a.shape}")
    if a.shape[0] != n:
        raise ShapeError(f"{what}: {a.shape[0]} records but {n} timestamps")
    if letter is None:
        key = "bool" if a.dtype == np.bool_ else a.dtype.newbyteorder("=").name
        if key not in _DF_LETTERS:
            raise DTypeError(f"{what}: dtype {a.dtype} has no DataFlash letter")
        letter = _DF_LETTERS[key]
    dt = np.dtype(_DF_DTYPES[letter])
    if a.dtype.kind == "f" and dt.kind == "f":
        if dt == np.float32 and a.size and np.any(np.isfinite(a) & (np.abs(a) > np.finfo(np.float32).max)):
            raise InvalidParameterError(f"{what}: values beyond the float32 range for letter 'f'")
        b = a.astype(dt)
    else:
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise InvalidParameterError(f"{what}: letter {letter!r} stores integers; got NaN or Inf")
        if dt.kind in "iu":
            info = np.iinfo(dt)
            af = a.astype(np.float64) if a.dtype.kind == "f" else a
            if a.size and (np.any(af < info.min) or np.any(af > info.max)):
                raise InvalidParameterError(f"{what}: values outside {info.min}..{info.max} for letter {letter!r}")
            if a.dtype.kind == "f" and np.any(a != np.round(a)):
                raise InvalidParameterError(f"{what}: letter {letter!r} stores integers; got fractional values")
        b = a.astype(dt)
    return letter, np.ascontiguousarray(b).reshape(-1), dt.name


def write_dataflash(
    path: Any,
    messages: Mapping[str, Mapping[str, Any]],
    timestamps: Any,
    formats: Optional[Mapping[str, Mapping[str, str]]] = None,
    units: Optional[Mapping[str, Mapping[str, str]]] = None,
    multipliers: Optional[Mapping[str, Mapping[str, float]]] = None,
    parameters: Optional[Mapping[str, Any]] = None,
    texts: Optional[Sequence[Sequence[Any]]] = None,
    start_timestamp: int = 0,
) -> Path:
    """Writes an ArduPilot DataFlash ``.bin`` file atomically and returns its path.

    ``messages``: {name (1-4 characters): {field: values}}; every message gets ``TimeUS``
    (uint64 µs) first, written from ``timestamps`` (one array for every message, or {name:
    array}; non-decreasing). At most 15 fields per message (16 with TimeUS), labels at most 64
    characters together. The type letter of a field follows its dtype (int8 ``b``, uint8/bool
    ``B``, int16 ``h``, uint16 ``H``, int32 ``i``, uint32 ``I``, int64 ``q``, uint64 ``Q``,
    float32 ``f``, float64 ``d``, (N, 32) int16 ``a``, str ``n``/``N``/``Z`` by length) or is
    given in ``formats`` {name: {field: letter}}. The scaled letters ``c``, ``C``, ``e``, ``E``
    (hundredths: centidegrees, cm, ...), ``L`` (1e-7 degrees) and the half float ``g`` take
    values in the unit the reader returns (degrees, m, ...) and store them rounded; a value
    whose stored integer does not fit is refused. ``units`` {name: {field: unit}} and
    ``multipliers`` {name: {field: float}} are written as FMTU/UNIT/MULT metadata.
    ``parameters``: {name (at most 16 characters): float} (PARM, stored as float32, at
    ``start_timestamp``); ``texts``: [(timestamp µs, text of at most 64 bytes)] (MSG).
    """
    p = _path(path)
    if os.path.isdir(p):
        raise InvalidParameterError(f"path: {p!r} is a directory")
    parent = os.path.dirname(p) or "."
    if not os.path.isdir(parent):
        raise InvalidParameterError(f"path: the folder {parent!r} does not exist")
    if os.path.exists(p) and not os.path.isfile(p):
        raise InvalidParameterError(f"path: {p!r} exists and is not a regular file")
    if not isinstance(messages, Mapping) or not messages:
        raise InvalidParameterError("messages: expected a non-empty dict {name: {field: values}}")
    if (
        isinstance(start_timestamp, bool)
        or not isinstance(start_timestamp, (int, np.integer))
        or not 0 <= int(start_timestamp) < 2**64
    ):
        raise InvalidParameterError(f"start_timestamp: expected integer microseconds in 0 .. 2**64 - 1, got {start_timestamp!r}")
    for what, given, kind in (
        ("formats", formats, Mapping),
        ("units", units, Mapping),
        ("multipliers", multipliers, Mapping),
        ("parameters", parameters, Mapping),
        ("texts", texts, (list, tuple)),
    ):
        if given is not None and not isinstance(given, kind):
            raise InvalidParameterError(
                f"{what}: expected {'a dict' if kind is Mapping else 'a list'} or None, got {type(given).__name__}"
            )
    shared = None if isinstance(timestamps, Mapping) else _timestamps(timestamps, "timestamps")
    spec: List[Any] = []
    for name, fields in messages.items():
        if not isinstance(name, str):
            raise InvalidParameterError(f"messages: names are str, got {name!r}")
        if shared is not None:
            ts = shared
        else:
            assert isinstance(timestamps, Mapping)
            if name not in timestamps:
                raise ShapeError(f"timestamps: no entry for message {name!r}")
            ts = _timestamps(timestamps[name], f"timestamps[{name!r}]")
        if not isinstance(fields, Mapping):
            raise InvalidParameterError(f"messages[{name!r}]: expected a dict {{field: values}}")
        fm, um, mm = _df_sub(formats, "formats", name), _df_sub(units, "units", name), _df_sub(multipliers, "multipliers", name)
        for what, sub in (("formats", fm), ("units", um), ("multipliers", mm)):
            extra = [k for k in sub if k not in fields]
            if extra:
                raise InvalidParameterError(f"{what}[{name!r}]: {extra[0]!r} is not a field of {name!r}")
        fl = []
        for fname, arr in fields.items():
            if not isinstance(fname, str):
                raise InvalidParameterError(f"messages[{name!r}]: field names must be str, got {fname!r}")
            letter, vals, dt = _df_field(f"{name}.{fname}", arr, ts.shape[0], fm.get(fname))
            unit = um.get(fname)
            if unit is not None and not isinstance(unit, str):
                raise InvalidParameterError(f"units[{name!r}][{fname!r}]: expected a str, got {type(unit).__name__}")
            mult = mm.get(fname)
            if mult is not None:
                if isinstance(mult, bool) or not isinstance(mult, (int, float, np.integer, np.floating)):
                    raise InvalidParameterError(f"multipliers[{name!r}][{fname!r}]: expected a number, got {mult!r}")
                if not math.isfinite(float(mult)):
                    raise InvalidParameterError(f"multipliers[{name!r}][{fname!r}] = {mult!r}: must be finite")
                mult = float(mult)
            fl.append((fname, letter, vals, dt, unit, mult))
        spec.append((name, ts, fl))
    params = []
    for k, v in (parameters or {}).items():
        if not isinstance(k, str):
            raise InvalidParameterError(f"parameters: names are str, got {k!r}")
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise InvalidParameterError(f"parameters[{k!r}]: expected a number, got {type(v).__name__}")
        if not (math.isfinite(float(v)) and abs(float(v)) <= 3.4028234663852886e38):
            raise InvalidParameterError(f"parameters[{k!r}] = {v!r}: must be finite and fit in float32")
        params.append((k, float(v)))
    msgs = []
    for i, m in enumerate(texts or []):
        if not isinstance(m, (list, tuple)) or len(m) != 2 or not isinstance(m[1], str):
            raise InvalidParameterError(f"texts[{i}]: expected (timestamp, text), got {m!r}"[:200])
        msgs.append((int(_timestamps([m[0]], f"texts[{i}] timestamp")[0]), m[1]))
    _core.logs_write_dataflash(p, int(start_timestamp), spec, params, msgs)
    return Path(p)


#: ArduPilot rate-loop sources, by preference. RATE: desired and achieved rates (deg/s) and
#: the rate controllers' outputs; IMU/GYR: gyro (rad/s); PIDR/PIDP/PIDY: the PID terms.
AP_RATE = ("RATE", ("R", "P", "Y"), ("RDes", "PDes", "YDes"), ("ROut", "POut", "YOut"))
AP_GYRO = (("IMU", ("GyrX", "GyrY", "GyrZ")), ("GYR", ("GyrX", "GyrY", "GyrZ")))
AP_PID = ("PIDR", "PIDP", "PIDY")
AP_PID_TERMS = ("P", "I", "D", "FF")
#: ArduPilot event ids of arming and disarming (EV.Id).
AP_EV_ARMED, AP_EV_DISARMED = 10, 11


def _ap_records(
    log: FlightLog, topic: str, fields: Sequence[str], instanced: bool = False
) -> Optional[Tuple[np.ndarray, List[np.ndarray]]]:
    """(timestamps µs int64, [columns float64]) of a topic, or None; ``instanced``: a sensor
    message whose instance is its field ``I`` / ``Instance`` (instance 0 is taken). In other
    messages ``I`` is data (the integral term of PIDR/PIDP/PIDY)."""
    if topic not in log:
        return None
    td = log[topic]
    if not all(f in td for f in fields) or td.n_records < 2:
        return None
    keep = np.ones(td.n_records, dtype=bool)
    for inst in ("I", "Instance") if instanced else ():
        if inst in td:  # multi-instance sensors interleave their instances: take instance 0
            keep = np.asarray(td[inst]) == 0
            break
    if np.count_nonzero(keep) < 2:
        return None
    return _us(td)[keep], [_f64(td[f])[keep] for f in fields]


def _ap_armed_spans(log: FlightLog) -> Optional[List[Tuple[int, int]]]:
    """Armed intervals [start, end) in µs from ARM.ArmState or the EV arming events."""
    if "ARM" in log and "ArmState" in log["ARM"]:
        td = log["ARM"]
        t, a = _us(td), np.asarray(td["ArmState"]) != 0
    elif "EV" in log and "Id" in log["EV"]:
        td = log["EV"]
        ids = np.asarray(td["Id"])
        sel = (ids == AP_EV_ARMED) | (ids == AP_EV_DISARMED)
        if not np.any(sel):
            return None
        t, a = _us(td)[sel], ids[sel] == AP_EV_ARMED
    else:
        return None
    return _on_spans(t, a)


def _preset_ardupilot(log: FlightLog, i: int, setpoint: bool, armed_only: bool) -> Preset:
    """ArduPilot: rate-controller output (normalised) -> achieved rate (rad/s), FRD converted to FLU.

    Input: ``RATE.ROut``/``POut``/``YOut``, else the sum of the PID terms of ``PIDR``/``PIDP``/
    ``PIDY`` (P + I + D + FF, those logged). Output: ``RATE.R``/``P``/``Y`` (deg/s, converted to
    rad/s), else the gyro ``IMU.GyrX..Z`` (instance 0), else ``GYR``. Setpoint:
    ``RATE.RDes``/``PDes``/``YDes`` (rad/s). Arming from ``ARM.ArmState`` or the ``EV`` events
    10 (armed) and 11 (disarmed). ArduPilot's body frame is FRD: y and z are negated into FLU.
    """
    sign = _FLU_SIGN[i]
    deg = math.pi / 180.0
    rate_t, rate_y, rate_sp, rate_u = AP_RATE
    u = y = sp = None
    r = _ap_records(log, rate_t, [rate_u[i]])
    if r is not None:
        u = Channel(rate_t, rate_u[i], r[0], sign * r[1][0])
    else:
        pid = AP_PID[i]
        if pid in log:
            terms = [f for f in AP_PID_TERMS if f in log[pid]]
            r = _ap_records(log, pid, terms) if terms else None
            if r is not None:
                u = Channel(pid, "+".join(terms), r[0], sign * np.sum(r[1], axis=0))
    r = _ap_records(log, rate_t, [rate_y[i]])
    if r is not None:
        y = Channel(rate_t, rate_y[i], r[0], sign * deg * r[1][0])
    else:
        for topic, fs in AP_GYRO:
            r = _ap_records(log, topic, [fs[i]], instanced=True)
            if r is not None:
                y = Channel(topic, fs[i], r[0], sign * r[1][0])
                break
    missing = []
    if u is None:
        missing.append(f"input: none of {rate_t}.{rate_u[i]}, {AP_PID[i]} ({'+'.join(AP_PID_TERMS)})")
    if y is None:
        missing.append(f"output: none of {rate_t}.{rate_y[i]}, " + ", ".join(f"{t}.{fs[i]}" for t, fs in AP_GYRO))
    if setpoint:
        r = _ap_records(log, rate_t, [rate_sp[i]])
        if r is not None:
            sp = Channel(rate_t, rate_sp[i], r[0], sign * deg * r[1][0])
        else:
            missing.append(f"setpoint: {rate_t}.{rate_sp[i]}")
    if missing:
        raise _missing_rate_loop(log, missing)
    assert u is not None and y is not None
    units = {"y": "rad/s", f"{u.topic}.{u.field}": "normalised rate-controller output [-1, 1]"}
    if sp is not None:
        units[f"{sp.topic}.{sp.field}"] = "rad/s"
    return Preset(u, y, sp, _ap_armed_spans(log) if armed_only else None, units, "FLU", "FRD")


_PRESETS["dataflash"] = _preset_ardupilot
_PRESETS["dataflash_text"] = _preset_ardupilot
_READABLE.update({"dataflash", "dataflash_text"})


# -- command line -----------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadid log", description="Summarise a flight log or export one topic as CSV.")
    p.add_argument("file", help="the log file (format recognised from its content)")
    p.add_argument("--topic", help="topic to export (with --csv) or to list the fields of")
    p.add_argument("--instance", type=int, default=0, help="instance of a multi-instance topic (default 0)")
    p.add_argument("--csv", metavar="OUT", help="write the topic's columns to this CSV file (needs --topic)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def _write_csv(td: TopicData, out: str) -> None:
    import csv

    from .io import write_text_atomic

    keys = list(td)
    cols = [td[k] for k in keys]
    import io as _io

    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for row in zip(*[c.tolist() for c in cols]):
        w.writerow([repr(v) if isinstance(v, float) else v for v in row])
    write_text_atomic(out, buf.getvalue())


def cli_main(argv: Optional[Sequence[str]] = None) -> int:
    """``quadid log FILE [--topic NAME [--instance I] [--csv OUT]] [--json]``; exit 2 with one
    line on stderr for a file it cannot read."""
    import json

    if argv is None:
        argv = sys.argv[1:]
    if isinstance(argv, (str, bytes)) or not isinstance(argv, (list, tuple)) or not all(isinstance(a, str) for a in argv):
        raise InvalidParameterError(f"argv: expected a list of str arguments, got {argv!r}"[:200])
    try:
        args = _parser().parse_args(list(argv))
    except SystemExit as exc:  # --help (0) or a usage error (2, reported by argparse)
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    try:
        if args.csv and not args.topic:
            raise InvalidParameterError("--csv needs --topic NAME")
        log = open(args.file, topics=[args.topic] if args.topic else None)
        if args.topic:
            td = log[args.topic, args.instance]
            if args.csv:
                _write_csv(td, args.csv)
                print(f"{td.name}[{td.instance}]: {td.n_records} records x {len(td)} columns -> {args.csv}")
                return 0
            if args.json:
                print(
                    json.dumps(
                        {"topic": td.name, "instance": td.instance, "records": td.n_records, "rate": td.rate, "fields": list(td)}
                    )
                )
            else:
                print(f"{td.name}[{td.instance}]: {td.n_records} records, {td.rate:.1f} Hz")
                for k in td:
                    print(f"  {k}")
            return 0
        s = log.summary()
        if args.json:
            print(json.dumps(s, indent=1))
            return 0
        print(f"{s['path']}: {s['format_name']}, {s['duration_s']:.1f} s, {s['bytes']} bytes")
        print(
            f"complete: {'yes' if s['complete'] else 'no'}; {len(s['damage'])} skipped ranges; "
            f"{s['dropouts']} dropouts ({s['dropout_s']:.3f} s); {s['messages']} messages; {s['parameters']} parameters"
        )
        for d in s["damage"][:20]:
            print(f"  skipped bytes {d['start']}..{d['end']}: {d['reason']}")
        print(f"{'topic':<40} {'inst':>4} {'records':>9} {'rate Hz':>9}")
        for r in s["topics"]:
            print(f"{r['name']:<40} {r['instance']:>4} {r['records']:>9} {r['rate']:>9.1f}")
        return 0
    except (LogFormatError, InvalidParameterError, ShapeError, TooShortError) as exc:
        print(f"quadid log: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"quadid log: cannot write {args.csv!r}: {exc.strerror or exc}", file=sys.stderr)
        return 2
