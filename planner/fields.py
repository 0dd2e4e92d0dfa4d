"""Reading untrusted input files, collecting every problem with its path.

Two layers, used by every file kind mortar reads (missions, agent configs, plans, fault
files, state files):

* `load_document(path, problems, kind=...)` reads one file defensively: a size limit
  checked before the file is read, refusal of binary (NUL bytes) and non-UTF-8 files,
  YAML without aliases (no alias bombs) and without duplicate keys, JSON without duplicate
  keys, and a walk of the parsed data that reports every NaN/infinite number, every number
  too large for a float and nesting deeper than `MAX_DEPTH`, each with its path.
* A `Reader` wraps one mapping; each `get_*` call records a problem (path + message)
  instead of raising, and returns a usable default so that reading can go on and report
  everything at once.  `finish()` reports the keys nobody asked for (unknown keys).

`read_document(path, parse, kind=...)` puts the two together for a new file kind and
raises `InputError` (exit code 2 from the `mortar` command) listing every problem.
"""

from __future__ import annotations

import json
import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, TypeVar

import yaml

MAX_FILE_BYTES = 1 << 20        # 1 MiB: missions, agent configs, fault and state files
MAX_PLAN_BYTES = 16 << 20       # 16 MiB: plans (a 200-brick plan is about 0.5 MB)
MAX_DEPTH = 64                  # nesting levels of lists and mappings in any file
MAX_MAGNITUDE = 1e300           # larger numbers are refused (they overflow any arithmetic)
FILE_EXIT_CODE = 2              # `mortar` exit code for a bad plan/agent/fault/state file

T = TypeVar("T")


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
    """Raised with every problem found in one or more input files.

    `exit_code` is what the `mortar` command exits with: 1 (the default, mission files and
    command-line values) or `FILE_EXIT_CODE` (plan, agent config, fault and state files).
    The same problem found twice (e.g. by the NaN walk and by the field reader) is listed once.
    """

    def __init__(self, problems: list[Problem], exit_code: int = 1):
        self.problems = list(dict.fromkeys(problems))
        self.exit_code = exit_code
        super().__init__("\n".join(str(p) for p in self.problems))


def join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _size(n: int) -> str:
    return f"{n / (1 << 20):g} MiB" if n >= 1 << 20 else f"{n / 1024:g} KiB"


def read_file_bytes(path: str | Path, problems: list[Problem], *, kind: str = "input",
                    max_bytes: int = MAX_FILE_BYTES) -> bytes | None:
    """The bytes of a regular file of at most `max_bytes` (checked before reading), else None."""
    file = str(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        problems.append(Problem("", "file not found", file))
        return None
    except OSError as exc:
        problems.append(Problem("", f"cannot read file: {exc.strerror}", file))
        return None
    except ValueError:                                   # e.g. a NUL byte in the name
        problems.append(Problem("", "cannot read file: not a valid file name", file[:200]))
        return None
    if stat.S_ISDIR(st.st_mode):
        problems.append(Problem("", f"is a directory, not a {kind} file", file))
        return None
    too_big = (f"file is larger than the {_size(max_bytes)} limit for a {kind} file; "
               "is it the right file?")
    if st.st_size > max_bytes:
        problems.append(Problem("", too_big.replace("larger", f"{st.st_size} bytes, larger"),
                                file))
        return None
    try:
        with open(path, "rb") as fh:
            raw = fh.read(max_bytes + 1)      # bounded even for pipes and growing files
    except OSError as exc:
        problems.append(Problem("", f"cannot read file: {exc.strerror}", file))
        return None
    if len(raw) > max_bytes:
        problems.append(Problem("", too_big, file))
        return None
    return raw


def is_file(path: str | Path) -> bool:
    """Path.is_file() that says False instead of raising (e.g. a name too long for the OS)."""
    try:
        return Path(path).is_file()
    except (OSError, ValueError):
        return False


def decode_text(raw: bytes, problems: list[Problem], file: str = "", *,
                kind: str = "input") -> str | None:
    """UTF-8 text of a file's bytes; binary and non-UTF-8 files become one clear problem."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        problems.append(Problem("", f"UTF-16 text; save the {kind} file as UTF-8", file))
        return None
    nul = raw.find(b"\x00")
    if nul >= 0:
        problems.append(Problem("", f"binary file (NUL byte at offset {nul}), not a {kind} "
                                "file: a text file in UTF-8 is expected", file))
        return None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        problems.append(Problem("", f"not UTF-8 text: byte 0x{raw[exc.start]:02x} on line "
                                f"{line} (offset {exc.start}); save the {kind} file as UTF-8",
                                file))
        return None
    return text[1:] if text.startswith("\ufeff") else text


class _Refused(Exception):
    """A construct mortar refuses in its files (alias, duplicate key), with its location."""

    def __init__(self, message: str, mark=None):
        super().__init__(message)
        self.message = message
        self.mark = mark


class FieldLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases (no alias bombs) and without duplicate keys."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _Refused(f"alias *{event.anchor} is not allowed: mortar files may not use "
                           "YAML anchors and aliases; write the value out", event.start_mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: set = set()
            for key_node, _value in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:
                    continue
                if duplicate:
                    raise _Refused(f"duplicate key '{key}' (each key may appear once)",
                                   key_node.start_mark)
        return super().construct_mapping(node, deep)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise _Refused(f"duplicate key '{key}' (each key may appear once)")
        out[key] = value
    return out


def _where(mark) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""


def parse_text(text: str, problems: list[Problem], file: str = "", *, kind: str = "input",
               syntax: str = "yaml") -> tuple[bool, Any]:
    """Parse YAML or JSON text: (True, data) or (False, None) with the reason in problems."""
    try:
        if syntax == "json":
            return True, json.loads(text, object_pairs_hook=_no_duplicates)
        return True, yaml.load(text, Loader=FieldLoader)  # noqa: S506 - a SafeLoader subclass
    except _Refused as exc:
        message = f"{'JSON' if syntax == 'json' else 'YAML'}: {_where(exc.mark)}{exc.message}"
    except json.JSONDecodeError as exc:
        message = f"JSON syntax error: line {exc.lineno}, column {exc.colno}: {exc.msg}"
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        message = f"YAML syntax error: {_where(mark)}{what}"
    except RecursionError:
        message = f"nested too deeply to read (more than {MAX_DEPTH} levels are refused)"
    except ValueError as exc:
        text_of = str(exc)
        if "integer string conversion" in text_of or "digits" in text_of:
            message = "a number has too many digits"
        else:
            message = f"cannot read a value: {text_of.splitlines()[0] if text_of else 'invalid'}"
    except Exception as exc:  # noqa: BLE001 - whatever the parser says, never a traceback
        message = f"cannot parse the {kind} file ({type(exc).__name__})"
    problems.append(Problem("", message, file))
    return False, None


def finite_message(value: float) -> str:
    return f"expected a finite number, got {value}"


def check_values(data: Any, problems: list[Problem], file: str = "", path: str = "") -> None:
    """Report every NaN/infinite or too large number and too deep nesting, with its path."""
    stack: list[tuple[Any, str, int]] = [(data, path, 0)]
    while stack:
        value, where, depth = stack.pop()
        if isinstance(value, bool):
            continue
        if isinstance(value, float):
            if not math.isfinite(value):
                problems.append(Problem(where, finite_message(value), file))
            elif abs(value) > MAX_MAGNITUDE:
                problems.append(Problem(where, f"number too large ({value:g})", file))
        elif isinstance(value, int):
            if abs(value) > MAX_MAGNITUDE:
                problems.append(Problem(where, f"number too large ({len(str(abs(value)))} "
                                        "digits)", file))
        elif isinstance(value, (dict, list, tuple)):
            if depth >= MAX_DEPTH:
                problems.append(Problem(where, f"nested more than {MAX_DEPTH} levels deep", file))
                continue
            items = value.items() if isinstance(value, dict) else enumerate(value)
            children = [(v, join(where, k if isinstance(k, int) and not isinstance(value, dict)
                                 else str(k)), depth + 1) for k, v in items]
            stack.extend(reversed(children))


def syntax_of(path: str | Path) -> str:
    """'json' for *.json, else 'yaml'."""
    return "json" if Path(path).suffix.lower() == ".json" else "yaml"


def load_document(path: str | Path, problems: list[Problem], *, kind: str = "input",
                  syntax: str | None = None, max_bytes: int = MAX_FILE_BYTES,
                  allow_empty: bool = False, raw_out: list[bytes] | None = None) -> Any:
    """Read and parse one input file with every safeguard (see the module docstring).

    Returns the parsed data, or None when nothing usable could be read (problems then say
    why).  Problems inside the data (NaN, huge numbers, deep nesting) are appended but the
    data is still returned, so that field readers can go on and report the rest.  An empty
    document is a problem unless `allow_empty` (then {} is returned).  `syntax` is 'yaml' or
    'json' (default: by suffix).  `raw_out`, if given, receives the file's bytes (for hashes).
    """
    file = str(path)
    raw = read_file_bytes(path, problems, kind=kind, max_bytes=max_bytes)
    if raw is None:
        return None
    if raw_out is not None:
        raw_out.append(raw)
    text = decode_text(raw, problems, file, kind=kind)
    if text is None:
        return None
    ok, data = parse_text(text, problems, file, kind=kind, syntax=syntax or syntax_of(path))
    if not ok:
        return None
    if data is None:
        if allow_empty:
            return {}
        problems.append(Problem("", f"the {kind} file is empty", file))
        return None
    check_values(data, problems, file)
    return data


def read_document(path: str | Path, parse: Callable[[Any, list[Problem], str], T], *,
                  kind: str, exit_code: int = FILE_EXIT_CODE, **options) -> T:
    """Load a file with `load_document`, then `parse(data, problems, file)`; raise
    InputError(exit_code) listing every problem of both steps."""
    problems: list[Problem] = []
    data = load_document(path, problems, kind=kind, **options)
    value = None
    if data is not None:
        value = parse(data, problems, str(path))
    if problems or data is None:
        raise InputError(problems, exit_code)
    return value  # type: ignore[return-value]


def load_yaml(path: Path, problems: list[Problem]) -> Any:
    """Parse a YAML file with every safeguard of `load_document`; None if unreadable."""
    return load_document(path, problems, kind="YAML", syntax="yaml", allow_empty=True)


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

    def _null(self, key: str, what: str) -> None:
        """A key written with no value (`key:` or `key: null`) is an error, not a default."""
        if key in self.data and self.data[key] is None:
            self.error(key, f"expected {what}, got nothing")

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
        fallback = float("nan") if default is None else float(default)
        if value is None:
            self._null(key, "a number")
            return fallback
        if not is_number(value):
            self.error(key, f"expected a number, got {type_name(value)}")
            return fallback
        if isinstance(value, int) and abs(value) > MAX_MAGNITUDE:
            self.error(key, f"number too large ({len(str(abs(value)))} digits)")
            return fallback
        value = float(value)
        if not math.isfinite(value):
            self.error(key, finite_message(value))
            return fallback
        if abs(value) > MAX_MAGNITUDE:
            self.error(key, f"number too large ({value:g})")
            return fallback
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
            self._null(key, "a whole number")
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
            self._null(key, "a string")
            return "" if default is None else default
        if not isinstance(value, str):
            self.error(key, f"expected a string, got {type_name(value)}")
            return "" if default is None else default
        if choices is not None and value not in choices:
            self.error(key, f"unknown value '{value}' (expected one of: {', '.join(choices)})")
        return value

    def vector(self, key: str, size: int, default: tuple[float, ...] | None = None, *,
               required: bool = False) -> tuple[float, ...]:
        if key not in self.data and default is not None:
            self.used.add(key)
            return tuple(default)
        value = self.raw(key, default, required=required and default is None)
        fallback = tuple(default) if default is not None else (float("nan"),) * size
        if value is None:
            self._null(key, f"a list of {size} numbers")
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

    def strings(self, key: str, *, required: bool = False) -> tuple[str, ...]:
        """A list of strings; each wrong element is reported with its index."""
        value = self.raw(key, None, required=required)
        if value is None:
            self._null(key, "a list of strings")
            return ()
        if not isinstance(value, list):
            self.error(key, f"expected a list of strings, got {type_name(value)}")
            return ()
        out = []
        for i, item in enumerate(value):
            if isinstance(item, str):
                out.append(item)
            else:
                self.problems.append(Problem(join(join(self.path, key), i),
                                             f"expected a string, got {type_name(item)}",
                                             self.file))
        return tuple(out)

    def entries(self) -> list[tuple[str, Any, str]]:
        """(key, value, path) of every entry of a mapping keyed by ids; all keys count as
        used, keys that are not strings are reported."""
        out = []
        for key, value in self.data.items():
            self.used.add(key)
            if not isinstance(key, str) or not key:
                self.error(str(key), f"expected an id (a string) as key, got {type_name(key)}")
                continue
            out.append((key, value, join(self.path, key)))
        return out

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
    bad = False
    for i, v in enumerate(value):
        if isinstance(v, int) and abs(v) > MAX_MAGNITUDE:
            problems.append(Problem(join(path, i), f"number too large ({len(str(abs(v)))} "
                                    "digits)", file))
            bad = True
        elif not math.isfinite(float(v)):
            problems.append(Problem(join(path, i), finite_message(float(v)), file))
            bad = True
        elif abs(v) > MAX_MAGNITUDE:
            problems.append(Problem(join(path, i), f"number too large ({float(v):g})", file))
            bad = True
    if bad:
        return None
    return tuple(float(v) for v in value)
