"""Versioned JSON files for models, calibrations, gains and results (never pickles).

Every saved object is the ``to_dict()`` of a quadid result with ``"schema": "quadid/1"`` and a
``"kind"``; :func:`load` dispatches on the kind. Files are written atomically (a temporary
file in the same folder, then renamed), so an interrupted save never leaves half a file, and
no temporary file is left behind on any failure.

Targets: quadid writes regular files only. A path that is empty, a directory, a device node, a
FIFO, a socket or anything else that is not a regular file is refused with
:class:`~quadid.errors.PathError` before anything is written. A symbolic link is followed: the
file it finally points to is replaced (the link itself stays a link), provided that target is
a regular file or does not exist yet; a link to a device or a directory is refused like the
device or directory itself. A new file gets the permissions ``0o666 & ~umask`` (as ``open``
would give it); a replaced file keeps its permission bits.
"""

from __future__ import annotations

import csv
import io as _io
import json
import math
import os
import secrets
import stat
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Sequence, Union

from .errors import InvalidParameterError, LogFormatError, MissingFileError, PathError

__all__ = [
    "SCHEMA",
    "register_kind",
    "save",
    "load",
    "write_text_atomic",
    "write_json_atomic",
    "write_csv_atomic",
    "check_target",
    "check_source",
]

SCHEMA = "quadid/1"
_LOADERS: Dict[str, Callable[[Dict[str, Any]], Any]] = {}

PathLike = Union[str, "os.PathLike[str]"]


def __dir__() -> List[str]:
    return sorted(__all__)


def register_kind(kind: str, loader: Callable[[Dict[str, Any]], Any]) -> None:
    """Makes :func:`load` rebuild objects of ``kind`` with ``loader(dict)``."""
    if not isinstance(kind, str) or not kind:
        raise InvalidParameterError(f"kind = {kind!r}: must be a non-empty string")
    if not callable(loader):
        raise InvalidParameterError(f"loader = {loader!r}: must be callable")
    _LOADERS[kind] = loader


def _clean(x: Any) -> Any:
    # JSON has no NaN/Inf: store them as null so files stay valid JSON for every reader.
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    try:
        import numpy as np

        if isinstance(x, np.ndarray):
            return _clean(x.tolist())
        if isinstance(x, np.generic):
            return _clean(x.item())
    except ImportError:  # pragma: no cover
        pass
    return x


def _path_error(arg: str, value: Any, reason: str, cls: type = PathError) -> PathError:
    err = cls(f"{arg} = {value!r}: {reason}")
    err.path, err.reason = value, reason
    return err


def _as_path(path: Any, arg: str = "path") -> Path:
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise _path_error(arg, path, f"expected a file path (str or os.PathLike), got {type(path).__name__}")
    text = os.fspath(path)
    if not isinstance(text, str):
        raise _path_error(arg, path, "expected a text path")
    if text.strip() == "":
        raise _path_error(arg, path, "the path is empty")
    if "\x00" in text:
        raise _path_error(arg, path, "the path contains a NUL character")
    return Path(text)


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def check_target(path: PathLike, arg: str = "path") -> Path:
    """The regular file a write to ``path`` replaces or creates (symbolic links followed), or
    :class:`~quadid.errors.PathError` when ``path`` is empty or names anything but a regular
    file (see the module docstring)."""
    p = _as_path(path, arg)
    if p.name in ("", ".", ".."):
        raise _path_error(arg, path, "names a directory, not a file")
    target = Path(os.path.realpath(p))
    try:
        st = os.stat(target)
    except FileNotFoundError:
        if target.parent.exists() and not target.parent.is_dir():
            raise _path_error(arg, path, f"its folder {str(target.parent)!r} is not a directory") from None
        return target
    except OSError as exc:
        raise _path_error(arg, path, f"cannot be examined ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        via = f" (through the link to {str(target)!r})" if str(target) != os.path.abspath(p) else ""
        raise _path_error(arg, path, f"is {_kind(st.st_mode)}{via}; quadid writes regular files only")
    return target


def _current_umask() -> int:
    # /proc gives the umask without changing it (os.umask would, for every thread, briefly).
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def write_text_atomic(path: PathLike, text: str) -> Path:
    """Writes ``text`` to ``path`` through a temporary file in the target's folder and a rename,
    so readers see the old file or the new one, never half of one. Missing folders are created.
    Returns the path as given. Refuses non-regular targets (:func:`check_target`); the
    temporary file is removed on every failure."""
    if not isinstance(text, str):
        raise InvalidParameterError(f"text: expected a str, got {type(text).__name__}")
    p = _as_path(path)
    target = check_target(p)
    folder = target.parent
    folder.mkdir(parents=True, exist_ok=True)
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        mode = 0o666 & ~_current_umask()
    tmp = ""
    fd = -1
    for _ in range(100):
        cand = folder / f".{target.name}.{secrets.token_hex(4)}.tmp"
        try:
            # O_EXCL: never reuse or follow someone else's file; 0o600 until the mode is set.
            fd = os.open(cand, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
        except FileExistsError:
            continue
        tmp = str(cand)
        break
    if fd < 0:
        raise _path_error("path", path, "no free temporary name in its folder")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            fd = -1
            f.write(text)
            f.flush()
            os.fchmod(f.fileno(), mode)
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        if fd >= 0:
            os.close(fd)
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return p


def write_json_atomic(path: PathLike, payload: Dict[str, Any]) -> Path:
    """Writes ``payload`` as JSON to ``path`` atomically (NaN/Inf stored as null)."""
    try:
        text = json.dumps(_clean(payload), indent=1, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"payload cannot be written as JSON ({exc})") from None
    return write_text_atomic(path, text)


def write_csv_atomic(path: PathLike, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Writes a CSV file (a header row, then ``rows``) to ``path`` atomically."""
    if isinstance(header, str) or not isinstance(header, (list, tuple)) or not all(isinstance(h, str) for h in header):
        raise InvalidParameterError(f"header = {header!r}: expected a list of column names")
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(header))
    try:
        for r in rows:
            if isinstance(r, (str, bytes)) or len(r) != len(header):
                raise InvalidParameterError(f"rows: every row needs {len(header)} values, got {r!r}")
            w.writerow(list(r))
    except TypeError:
        raise InvalidParameterError("rows: expected an iterable of rows (sequences of values)") from None
    return write_text_atomic(path, buf.getvalue())


def save(obj: Any, path: PathLike) -> Path:
    """Saves a quadid object (anything with ``to_dict()``) as versioned JSON, atomically, to a
    regular file (see the module docstring for the target and permission rules)."""
    if not hasattr(obj, "to_dict"):
        raise InvalidParameterError(f"cannot save {type(obj).__name__}: it has no to_dict()")
    check_target(path)
    d = obj.to_dict()
    if not isinstance(d, dict) or d.get("schema") != SCHEMA or "kind" not in d:
        raise InvalidParameterError(f"{type(obj).__name__}.to_dict() must carry schema {SCHEMA!r} and a kind")
    return write_json_atomic(path, d)


def check_source(path: PathLike, arg: str = "path") -> Path:
    """``path`` as a :class:`~pathlib.Path` when it names an existing regular file (symbolic
    links followed); :class:`~quadid.errors.MissingFileError` when nothing is there,
    :class:`~quadid.errors.PathError` for an empty path, a directory, a device or another
    non-regular file."""
    p = _as_path(path, arg)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise _path_error(arg, path, "no such file", MissingFileError) from None
    except OSError as exc:
        raise _path_error(arg, path, f"cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise _path_error(arg, path, f"is {_kind(st.st_mode)}, not a data file")
    return p


def load(path: PathLike) -> Any:
    """Loads a file written by :func:`save`. A missing, empty-named or non-regular path raises
    :class:`~quadid.errors.PathError` (also an ``OSError``; :class:`~quadid.errors.MissingFileError`,
    a ``FileNotFoundError``, when the file does not exist)."""
    p = check_source(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise LogFormatError(f"{p}: not a quadid JSON file (not UTF-8 text)") from None
    except OSError as exc:
        raise _path_error("path", path, f"cannot be read ({exc.strerror or exc})") from None
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise LogFormatError(f"{p}: not a quadid JSON file ({exc})") from None
    if not isinstance(d, dict) or d.get("schema") != SCHEMA:
        raise LogFormatError(
            f"{p}: missing or unknown schema (expected {SCHEMA!r}, got {d.get('schema') if isinstance(d, dict) else None!r})"
        )
    kind = d.get("kind")
    loader = _LOADERS.get(kind) if isinstance(kind, str) else None
    if loader is None:
        raise LogFormatError(f"{p}: unknown kind {kind!r} (known: {sorted(_LOADERS)})")
    return loader(d)
