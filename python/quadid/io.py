"""Versioned JSON files for models, calibrations, gains and results (never pickles).

Every saved object is the ``to_dict()`` of a quadid result with ``"schema": "quadid/1"`` and a
``"kind"``; :func:`load` dispatches on the kind. Files are written atomically (a temporary
file in the same folder, then renamed), so an interrupted save never leaves half a file.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Dict, Union

from .errors import InvalidParameterError, LogFormatError

SCHEMA = "quadid/1"
_LOADERS: Dict[str, Callable[[Dict[str, Any]], Any]] = {}


def register_kind(kind: str, loader: Callable[[Dict[str, Any]], Any]) -> None:
    """Makes :func:`load` rebuild objects of ``kind`` with ``loader(dict)``."""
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


def write_text_atomic(path: Union[str, os.PathLike], text: str) -> Path:
    """Writes ``text`` to ``path`` through a temporary file in the same folder and a rename, so
    readers see the old file or the new one, never half of one."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=str(p.parent))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return p


def write_json_atomic(path: Union[str, os.PathLike], payload: Dict[str, Any]) -> Path:
    """Writes ``payload`` as JSON to ``path`` atomically (NaN/Inf stored as null)."""
    return write_text_atomic(path, json.dumps(_clean(payload), indent=1, allow_nan=False))


def save(obj: Any, path: Union[str, os.PathLike]) -> Path:
    """Saves a quadid object (anything with ``to_dict()``) as versioned JSON."""
    if not hasattr(obj, "to_dict"):
        raise InvalidParameterError(f"cannot save {type(obj).__name__}: it has no to_dict()")
    d = obj.to_dict()
    if d.get("schema") != SCHEMA or "kind" not in d:
        raise InvalidParameterError(f"{type(obj).__name__}.to_dict() must carry schema {SCHEMA!r} and a kind")
    return write_json_atomic(path, d)


def load(path: Union[str, os.PathLike]) -> Any:
    """Loads a file written by :func:`save`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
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
