"""Typed field access for JSON objects, with errors that name the file and the dotted field.

Shared by the scene-spec loader and the scene-folder reader. Every function raises
:class:`~posekit.errors.PosekitError` with a message ``"<file>: <field>: <problem>, got <value> (<type>)"``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ..errors import PosekitError

MISSING: Any = object()

__all__ = ["MISSING", "FieldReader", "load_json_object", "aruco_dictionary", "dictionary_names"]


def _show(value: Any) -> str:
    text = json.dumps(value) if isinstance(value, (int, float, str, bool, list, dict, type(None))) else repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


class FieldReader:
    """Reads typed values out of a JSON object; ``source`` (the file) and ``prefix`` (the field path) name errors."""

    def __init__(self, obj: Any, source: object, prefix: str = ""):
        self.source = source
        self.prefix = prefix
        if not isinstance(obj, dict):
            where = prefix or "top level"
            raise PosekitError(f"{source}: {where}: expected a JSON object, got {_show(obj)}")
        self.obj = obj

    def name(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.prefix}[{key}]"
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str | int, problem: str, value: Any = MISSING) -> PosekitError:
        got = "" if value is MISSING else f", got {_show(value)}"
        return PosekitError(f"{self.source}: {self.name(key)}: {problem}{got}")

    def has(self, key: str) -> bool:
        return key in self.obj

    def raw(self, key: str, default: Any = MISSING) -> Any:
        if key not in self.obj:
            if default is MISSING:
                raise PosekitError(f"{self.source}: {self.name(key)}: missing required field")
            return default
        return self.obj[key]

    def sub(self, key: str, default: Any = MISSING) -> FieldReader:
        value = self.raw(key, default)
        if not isinstance(value, dict):
            raise self.fail(key, "expected a JSON object", value)
        return FieldReader(value, self.source, self.name(key))

    def number(
        self,
        key: str,
        default: Any = MISSING,
        *,
        positive: bool = False,
        nonneg: bool = False,
        lo: float | None = None,
        hi: float | None = None,
    ) -> float:
        value = self.raw(key, default)
        if value is default and key not in self.obj:
            return value
        return self.check_number(key, value, positive=positive, nonneg=nonneg, lo=lo, hi=hi)

    def check_number(
        self,
        key: str | int,
        value: Any,
        *,
        positive: bool = False,
        nonneg: bool = False,
        lo: float | None = None,
        hi: float | None = None,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, "expected a number", value)
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(key, "expected a finite number", value)
        if positive and not v > 0:
            raise self.fail(key, "expected a number > 0", value)
        if nonneg and not v >= 0:
            raise self.fail(key, "expected a number >= 0", value)
        if lo is not None and v < lo:
            raise self.fail(key, f"expected a number >= {lo:g}", value)
        if hi is not None and v > hi:
            raise self.fail(key, f"expected a number <= {hi:g}", value)
        return v

    def integer(self, key: str, default: Any = MISSING, *, lo: int | None = None, hi: int | None = None) -> int:
        value = self.raw(key, default)
        if value is default and key not in self.obj:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise self.fail(key, "expected an integer", value)
        if lo is not None and value < lo:
            raise self.fail(key, f"expected an integer >= {lo}", value)
        if hi is not None and value > hi:
            raise self.fail(key, f"expected an integer <= {hi}", value)
        return int(value)

    def string(self, key: str, default: Any = MISSING, *, choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(key, default)
        if value is default and key not in self.obj:
            return value
        if not isinstance(value, str):
            raise self.fail(key, "expected a string", value)
        if choices is not None and value not in choices:
            raise self.fail(key, f"expected one of {', '.join(repr(c) for c in choices)}", value)
        return value

    def boolean(self, key: str, default: Any = MISSING) -> bool:
        value = self.raw(key, default)
        if value is default and key not in self.obj:
            return value
        if not isinstance(value, bool):
            raise self.fail(key, "expected true or false", value)
        return value

    def numbers(self, key: str, length: int | None = None, default: Any = MISSING, **checks: Any) -> list[float]:
        value = self.raw(key, default)
        if value is default and key not in self.obj:
            return value
        if not isinstance(value, list):
            raise self.fail(key, f"expected a list of {length or ''} numbers".replace("  ", " "), value)
        if length is not None and len(value) != length:
            raise self.fail(key, f"expected a list of {length} numbers", value)
        sub = FieldReader({}, self.source, self.name(key))
        return [sub.check_number(i, v, **checks) for i, v in enumerate(value)]

    def range_pair(self, key: str, default: Any = MISSING, **checks: Any) -> tuple[float, float]:
        """A number ``v`` (meaning ``[v, v]``) or a pair ``[lo, hi]`` with ``lo <= hi``."""
        value = self.raw(key, default)
        if value is default and key not in self.obj:
            return value
        if isinstance(value, list):
            pair = self.numbers(key, 2, **checks)
            if pair[0] > pair[1]:
                raise self.fail(key, "expected [low, high] with low <= high", value)
            return pair[0], pair[1]
        v = self.check_number(key, value, **checks)
        return v, v


def load_json_object(path: Path, what: str = "file") -> dict:
    """Read a JSON file whose top level must be an object; errors name the file (and line/column)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PosekitError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise PosekitError(f"{path}: is a folder, expected a JSON {what}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PosekitError(f"{path}: cannot be read as UTF-8 text ({exc})") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PosekitError(f"{path}:{exc.lineno}:{exc.colno}: invalid JSON ({exc.msg})") from None
    if not isinstance(obj, dict):
        raise PosekitError(f"{path}: top level: expected a JSON object, got {_show(obj)}")
    return obj


def dictionary_names() -> list[str]:
    """Names of OpenCV's predefined ArUco dictionaries (``cv2.aruco.DICT_*``)."""
    import cv2

    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int))


def aruco_dictionary(name: str, source: object, field: str) -> Any:
    """``cv2.aruco.getPredefinedDictionary`` of a ``DICT_*`` name; an unknown name names file and field."""
    import cv2

    names = dictionary_names()
    if name not in names:
        close = [n for n in names if name.upper().replace("DICT_", "") in n][:4]
        hint = f" (did you mean {', '.join(close)}?)" if close else f" (one of {names[0]} ... {names[-1]})"
        raise PosekitError(f"{source}: {field}: unknown ArUco dictionary {name!r}{hint}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
