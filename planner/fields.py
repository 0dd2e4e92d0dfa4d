"""Reading untrusted YAML mappings field by field, collecting every problem with its path.

A `Reader` wraps one mapping; each `get_*` call records a problem (path + message) instead
of raising, and returns a usable default so that reading can go on and report everything
at once.  `finish()` reports the keys nobody asked for (unknown keys).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input file, located by its path inside the file."""

    path: str
    message: str
    file: str = ""

    def __str__(self) -> str:
        where = f"{self.file}: " if self.file else ""
        return f"{where}{self.path}: {self.message}" if self.path else f"{where}{self.message}"


class InputError(Exception):
    """Raised with every problem found in one or more input files."""

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


def join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def load_yaml(path: Path, problems: list[Problem]) -> Any:
    """Parse a YAML file; syntax errors become one problem naming the line."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        problems.append(Problem("", "file not found", str(path)))
        return None
    except OSError as exc:
        problems.append(Problem("", f"cannot read file: {exc.strerror}", str(path)))
        return None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problems.append(Problem("", f"YAML syntax error: {where}{what}", str(path)))
        return None


def type_name(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class Reader:
    """Typed access to one mapping of a YAML document."""

    def __init__(self, data: Any, path: str, problems: list[Problem], file: str = ""):
        self.path = path
        self.problems = problems
        self.file = file
        self.used: set[str] = set()
        if data is None:
            data = {}
        if not isinstance(data, dict):
            self.error("", f"expected a mapping, got {type_name(data)}")
            data = {}
        self.data: dict = data

    def error(self, key: str | int, message: str) -> None:
        path = join(self.path, key) if key != "" else self.path
        self.problems.append(Problem(path, message, self.file))

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None, required: bool = False) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                self.error(key, "missing required field")
            return default
        return self.data[key]

    def number(self, key: str, default: float | None = None, *, required: bool = False,
               positive: bool = False, minimum: float | None = None,
               maximum: float | None = None) -> float:
        value = self.raw(key, default, required=required and default is None)
        if value is None:
            return float("nan") if default is None else float(default)
        if not is_number(value):
            self.error(key, f"expected a number, got {type_name(value)}")
            return float("nan") if default is None else float(default)
        value = float(value)
        if positive and not value > 0:
            self.error(key, f"must be positive, got {value:g}")
        if minimum is not None and value < minimum:
            self.error(key, f"must be at least {minimum:g}, got {value:g}")
        if maximum is not None and value > maximum:
            self.error(key, f"must be at most {maximum:g}, got {value:g}")
        return value

    def integer(self, key: str, default: int | None = None, *, required: bool = False,
                minimum: int | None = None, maximum: int | None = None) -> int:
        value = self.raw(key, default, required=required and default is None)
        if value is None:
            return 0 if default is None else default
        if isinstance(value, bool) or not isinstance(value, int):
            self.error(key, f"expected a whole number, got {type_name(value)}")
            return 0 if default is None else default
        if minimum is not None and value < minimum:
            self.error(key, f"must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            self.error(key, f"must be at most {maximum}, got {value}")
        return value

    def string(self, key: str, default: str | None = None, *, required: bool = False,
               choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(key, default, required=required and default is None)
        if value is None:
            return "" if default is None else default
        if not isinstance(value, str):
            self.error(key, f"expected a string, got {type_name(value)}")
            return "" if default is None else default
        if choices is not None and value not in choices:
            self.error(key, f"unknown value '{value}' (expected one of: {', '.join(choices)})")
        return value

    def vector(self, key: str, size: int, default: tuple[float, ...] | None = None, *,
               required: bool = False) -> tuple[float, ...]:
        value = self.raw(key, default, required=required and default is None)
        fallback = tuple(default) if default is not None else (float("nan"),) * size
        if value is None:
            return fallback
        return read_vector(value, size, join(self.path, key), self.problems, self.file) or fallback

    def mapping(self, key: str, *, required: bool = False) -> "Reader":
        value = self.raw(key, None, required=required)
        return Reader(value, join(self.path, key), self.problems, self.file)

    def items(self, key: str, *, required: bool = False) -> list:
        value = self.raw(key, None, required=required)
        if value is None:
            return []
        if not isinstance(value, list):
            self.error(key, f"expected a list, got {type_name(value)}")
            return []
        return value

    def finish(self) -> None:
        for key in self.data:
            if key not in self.used:
                self.error(str(key), "unknown key")


def read_vector(value: Any, size: int, path: str, problems: list[Problem],
                file: str = "") -> tuple[float, ...] | None:
    if (not isinstance(value, list) or len(value) != size
            or not all(is_number(v) for v in value)):
        problems.append(Problem(path, f"expected a list of {size} numbers, got {type_name(value)}"
                                f"{'' if not isinstance(value, list) else f' of {len(value)}'}",
                                file))
        return None
    return tuple(float(v) for v in value)
