"""`mortar bench fuzz-files`: seeded malformed files of every kind the field CLI reads.

For each file kind (plan, agent config, fault file, mission) a valid file is mutated N
times from a seed: structural mutations of the parsed document (drop a key at any depth,
wrong types at any depth, NaN/inf, huge numbers, unknown or misspelt keys, containers
swapped) and byte-level ones (truncation, flipped or inserted random bytes, non-UTF-8,
NUL bytes, UTF-16, a YAML alias bomb, deep nesting, duplicate keys, numbers with
thousands of digits, an empty file, a file over the size limit, random bytes).  Each
mutated file goes through what the CLI does with it (`mortar check`/`run` for a plan:
read, mission checks, plan checker, safety check; `mortar run --agents` for an agent
config; `mortar sitl --faults` for a fault file; `mortar validate`/`plan` for a mission)
and the outcome is counted:

* clear error — an InputError whose every problem names its path, or is a file-level
  problem naming the file, in words and not Python's (no "object has no attribute"…);
* unclear error — an InputError that fails that test;
* loaded — the mutation still gave a valid file (e.g. an optional key dropped); for a
  plan, "flagged" when the independent checker or the safety check then objects;
* crash — any other exception (a traceback for the user).

The library part (`mutations`, `run_case`, `fuzz`) is also used by tests/test_fuzz_files.py.
"""

from __future__ import annotations

import copy
import json
import math
import os
import random
import tempfile
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import yaml

from mortar.paths import AGENTS, DEFAULT_MISSION, ROOT
from planner.fields import InputError, MAX_FILE_BYTES, MAX_PLAN_BYTES, Problem

KINDS = ("plan", "agent config", "fault file", "mission")
DEFAULT_CSV = ROOT / "bench" / "results" / "fuzz_files.csv"
PYTHONISMS = ("object has no attribute", "Traceback", "NoneType", "not subscriptable",
              "unhashable", "invalid literal", "KeyError", "object is not", "argument must be",
              "takes ", "positional argument", "unsupported operand", "could not convert")
WRONG_VALUES: tuple[Any, ...] = (None, True, False, "x", "", 0, -1, 42, 1.5, -3.25, [], {},
                                 [1, 2], ["a"], {"a": 1}, [[1, 2, 3]], "NaN", "1e999", "a\x00b",
                                 "a" * 5000, "../" * 50)

FAULTS_DOC = {"faults": {"packet_loss": 0.05, "latency_s": 0.01, "outages": [[10, 12], [30, 31]],
                         "drop_command_ack": {400: 1, 176: 2}, "drop_mission_ack": 1,
                         "gripper_failure_p": 0.1, "die": {"uav2": 120.0},
                         "low_battery": {"uav1": 35.0}, "arm_ready_after_s": 2.0, "seed": 7}}


@dataclass(frozen=True)
class Base:
    """A valid file of one kind: its parsed document and how it is written."""

    kind: str
    document: Any
    syntax: str          # json or yaml


@dataclass(frozen=True)
class Case:
    kind: str
    seed: int
    mutation: str
    data: bytes
    suffix: str


@dataclass(frozen=True)
class Result:
    case: Case
    outcome: str         # clear | unclear | loaded | flagged | crash
    detail: str = ""


# -- the valid files -------------------------------------------------------------------------

def _mission_document() -> dict:
    data = yaml.safe_load(DEFAULT_MISSION.read_text(encoding="utf-8"))
    for entry in data["team"]:
        entry["config"] = str(AGENTS / Path(entry["config"]).name)
    return data


class Context:
    """The valid files and what checking a plan needs, built once per run."""

    def __init__(self) -> None:
        from planner.mission import load_mission
        from planner.plan import plan_to_dict
        from planner.solvers import SolveOptions, plan_mission

        self.mission = load_mission(DEFAULT_MISSION)
        plan, _ = plan_mission(self.mission, "gpgp", SolveOptions())
        self.configs = {a.id: a for a in self.mission.agents}
        self.bases = {
            "plan": Base("plan", plan_to_dict(plan), "json"),
            "agent config": Base("agent config", yaml.safe_load(
                (AGENTS / "uav1.yaml").read_text(encoding="utf-8")), "yaml"),
            "fault file": Base("fault file", FAULTS_DOC, "yaml"),
            "mission": Base("mission", _mission_document(), "yaml"),
        }


# -- mutations ------------------------------------------------------------------------------

def _nodes(doc: Any, path: tuple = ()) -> list[tuple]:
    """Paths (key tuples) of every node of a document, the root included."""
    out = [path]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.extend(_nodes(v, path + (k,)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.extend(_nodes(v, path + (i,)))
    return out


def _get(doc: Any, path: tuple) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def _set(doc: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    _get(doc, path[:-1])[path[-1]] = value
    return doc


def _pick(rng: random.Random, doc: Any, want: Callable[[Any], bool]) -> tuple | None:
    paths = [p for p in _nodes(doc) if want(_get(doc, p))]
    return rng.choice(paths) if paths else None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _drop_key(rng, doc):
    p = _pick(rng, doc, lambda v: isinstance(v, dict) and v)
    if p is not None:
        node = _get(doc, p)
        del node[rng.choice(list(node))]
    return doc


def _wrong_type(rng, doc):
    p = _pick(rng, doc, lambda v: True)
    return _set(doc, p, copy.deepcopy(rng.choice(WRONG_VALUES))) if p is not None else doc


def _wrong_type_deep(rng, doc):
    """A wrong type at a leaf (the deepest places a reader must still check)."""
    p = _pick(rng, doc, lambda v: not isinstance(v, (dict, list)))
    return _set(doc, p, copy.deepcopy(rng.choice(WRONG_VALUES))) if p is not None else doc


def _non_finite(rng, doc):
    p = _pick(rng, doc, _is_number)
    return _set(doc, p, rng.choice((math.nan, math.inf, -math.inf))) if p is not None else doc


def _huge_number(rng, doc):
    p = _pick(rng, doc, _is_number)
    value = rng.choice((1e308, -1e308, 10 ** 400, -(10 ** 400), 1e300, 2 ** 64, -(2 ** 63)))
    return _set(doc, p, value) if p is not None else doc


def _unknown_key(rng, doc):
    p = _pick(rng, doc, lambda v: isinstance(v, dict))
    if p is not None:
        _get(doc, p)["bogus_" + str(rng.randrange(100))] = 1
    return doc


def _misspelt_key(rng, doc):
    p = _pick(rng, doc, lambda v: isinstance(v, dict) and v)
    if p is not None:
        node = _get(doc, p)
        key = rng.choice(list(node))
        node[f"{key}s" if isinstance(key, str) else key + 1] = node.pop(key)
    return doc


def _swap_container(rng, doc):
    p = _pick(rng, doc, lambda v: isinstance(v, (dict, list)) and v)
    if p is None:
        return doc
    node = _get(doc, p)
    new = list(node.values()) if isinstance(node, dict) else {str(i): v for i, v in
                                                               enumerate(node)}
    return _set(doc, p, new)


def _empty_container(rng, doc):
    p = _pick(rng, doc, lambda v: isinstance(v, (dict, list)) and v)
    if p is None:
        return doc
    return _set(doc, p, {} if isinstance(_get(doc, p), dict) else [])


STRUCTURAL: dict[str, Callable] = {
    "drop key": _drop_key, "wrong type": _wrong_type, "wrong type (leaf)": _wrong_type_deep,
    "NaN/inf": _non_finite, "huge number": _huge_number, "unknown key": _unknown_key,
    "misspelt key": _misspelt_key, "container swapped": _swap_container,
    "emptied container": _empty_container,
}


def _truncate(rng, raw):
    return raw[:rng.randrange(len(raw))]


def _flip_bytes(rng, raw):
    b = bytearray(raw)
    for _ in range(rng.randint(1, 6)):
        b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


def _insert_bytes(rng, raw):
    i = rng.randrange(len(raw))
    return raw[:i] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 16))) + raw[i:]


def _non_utf8(rng, raw):
    i = rng.randrange(len(raw))
    return raw[:i] + rng.choice((b"\xff", b"\xe9", b"\xc3\x28", b"\x80\x81")) + raw[i:]


def _nul(rng, raw):
    i = rng.randrange(len(raw))
    return raw[:i] + b"\x00" + raw[i:]


def _utf16(rng, raw):
    return raw.decode("utf-8").encode("utf-16")


def _random_bytes(rng, raw):
    return bytes(rng.randrange(256) for _ in range(rng.randint(1, 4096)))


def _many_digits(rng, raw):
    text = raw.decode("utf-8")
    spots = [i for i, ch in enumerate(text) if ch.isdigit()]
    i = rng.choice(spots)
    return (text[:i] + "9" * rng.choice((400, 5000, 20000)) + text[i:]).encode()


def _duplicate_key(rng, raw):
    lines = raw.decode("utf-8").splitlines(keepends=True)
    if raw.lstrip().startswith(b"{"):                     # JSON: repeat the first member
        text = raw.decode("utf-8")
        i = text.index("{") + 1
        j = text.index(",", i)
        return (text[:i] + text[i:j] + "," + text[i:]).encode()
    tops = [k for k, line in enumerate(lines) if line[:1].isalpha()]
    k = rng.choice(tops)
    return "".join(lines[:k + 1] + [lines[k].split(":")[0] + ": 1\n"] + lines[k + 1:]).encode()


def _empty(rng, raw):
    return rng.choice((b"", b"\n", b"# nothing\n", b"~\n", b"null"))


def alias_bomb(depth: int = 9) -> bytes:
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for k in range(1, depth):
        refs = ",".join([f"*a{k - 1}"] * 9)
        lines.append(f"a{k}: &a{k} [{refs}]")
    return ("\n".join(lines) + "\n").encode()


def _alias_bomb(rng, raw):
    return alias_bomb(rng.randint(3, 12))


def _alias_inside(rng, raw):
    """An ordinary-looking anchor and alias in an otherwise valid file."""
    text = raw.decode("utf-8")
    return ("x-defaults: &d {a: 1}\n" + text + "\nx-copy: *d\n").encode()


def _deep_nesting(rng, raw):
    n = rng.choice((100, 1000, 100000))
    if rng.random() < 0.5:
        return ("[" * n + "]" * n).encode()
    return ("{\"a\": " * n + "1" + "}" * n).encode()


BYTES: dict[str, Callable] = {
    "truncated": _truncate, "flipped bytes": _flip_bytes, "inserted bytes": _insert_bytes,
    "non-UTF-8": _non_utf8, "NUL byte": _nul, "UTF-16": _utf16, "random bytes": _random_bytes,
    "many digits": _many_digits, "duplicate key": _duplicate_key, "empty": _empty,
    "alias bomb": _alias_bomb, "alias": _alias_inside, "deep nesting": _deep_nesting,
}
HUGE = "over the size limit"
MUTATIONS = (*STRUCTURAL, *BYTES, HUGE)
# Mutations that can never leave a valid file (an empty fault file is valid: no faults).
MUST_FAIL = ("non-UTF-8", "NUL byte", "UTF-16", "alias bomb", "alias", "deep nesting",
             "duplicate key", "empty", HUGE, "NaN/inf")


def serialise(doc: Any, syntax: str) -> bytes:
    if syntax == "json":
        return (json.dumps(doc, indent=1, allow_nan=True) + "\n").encode()
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True).encode()


def make_case(ctx: Context, kind: str, seed: int) -> Case:
    """The seed-th malformed file of one kind (reproducible)."""
    rng = random.Random(f"{kind}/{seed}")
    base = ctx.bases[kind]
    syntax = base.syntax
    if kind == "plan" and rng.random() < 0.3:
        syntax = "yaml"                                      # plans may be YAML too
    name = MUTATIONS[seed % len(MUTATIONS)] if seed < len(MUTATIONS) else rng.choice(MUTATIONS)
    suffix = ".json" if syntax == "json" else ".yaml"
    if name in STRUCTURAL:
        doc = STRUCTURAL[name](rng, copy.deepcopy(base.document))
        data = serialise(doc, syntax)
    elif name == HUGE:
        data = b""                                           # written sparse by run_case
    else:
        raw = serialise(base.document, syntax)
        if name in ("alias bomb", "alias") and syntax == "json":
            suffix = ".yaml"                                 # aliases exist in YAML only
        data = BYTES[name](rng, raw)
    return Case(kind, seed, name, data, suffix)


# -- what the CLI does with each kind -------------------------------------------------------

def _load_plan(ctx: Context, path: Path) -> str:
    from executive.plan_safety import plan_safety_problems
    from planner.check import check_plan
    from planner.plan import read_plan

    plan = read_plan(path, ctx.mission)
    flagged = check_plan(ctx.mission, plan) + [
        str(p) for p in plan_safety_problems(plan, ctx.mission.arena, ctx.configs)]
    return "flagged" if flagged else "loaded"


def _load_agent(ctx: Context, path: Path) -> str:
    from executive.cli import load_agents

    load_agents(path.parent)
    return "loaded"


def _load_faults(ctx: Context, path: Path) -> str:
    from planner.fields import FILE_EXIT_CODE
    from sitl_mock.faults import Faults, team_problems

    problems = team_problems(Faults.from_yaml(path), ctx.mission)    # as `mortar sitl` does
    if problems:
        raise InputError(problems, FILE_EXIT_CODE)
    return "loaded"


def _load_mission(ctx: Context, path: Path) -> str:
    from planner.mission import load_mission
    from planner.problem import derive_problem

    derive_problem(load_mission(path))
    return "loaded"


LOADERS = {"plan": _load_plan, "agent config": _load_agent, "fault file": _load_faults,
           "mission": _load_mission}
LIMITS = {"plan": MAX_PLAN_BYTES}


def is_clear(problems: list[Problem]) -> str:
    """"" if every problem is clear (located, in words), else why not."""
    if not problems:
        return "an InputError without problems"
    for p in problems:
        text = str(p)
        if not p.message.strip():
            return f"empty message: {text}"
        if not p.path and not p.file:
            return f"neither a path nor the file: {text}"
        bad = next((w for w in PYTHONISMS if w in p.message), None)
        if bad:
            return f"Python's words ({bad!r}): {text}"
    return ""


def _anonymous(text: str, folder: Path) -> str:
    """Details without this machine's paths (the results are committed)."""
    return text.replace(str(folder) + os.sep, "").replace(str(ROOT), "<checkout>")


def run_case(ctx: Context, case: Case, workdir: Path) -> Result:
    """Write the case's file where its loader looks and classify what happens."""
    folder = Path(tempfile.mkdtemp(dir=workdir))
    path = folder / (f"uav1{case.suffix}" if case.kind == "agent config" else
                     f"{case.kind.replace(' ', '_')}{case.suffix}")
    if case.mutation == HUGE:
        with open(path, "wb") as fh:
            fh.truncate(LIMITS.get(case.kind, MAX_FILE_BYTES) + 1)   # sparse: instant
    else:
        path.write_bytes(case.data)
    try:
        outcome = LOADERS[case.kind](ctx, path)
        return Result(case, outcome)
    except InputError as exc:
        why = is_clear(exc.problems)
        detail = why or "; ".join(str(p) for p in exc.problems[:3])
        return Result(case, "unclear" if why else "clear", _anonymous(detail, folder))
    except Exception as exc:  # noqa: BLE001 - the point: count what would be a traceback
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        return Result(case, "crash", _anonymous(f"{type(exc).__name__}: {exc} "
                                                f"({Path(frame.filename).name}:{frame.lineno})",
                                                folder))
    finally:
        for f in folder.iterdir():
            f.unlink()
        folder.rmdir()


def fuzz(n: int, seed: int = 0, kinds: tuple[str, ...] = KINDS,
         ctx: Context | None = None) -> list[Result]:
    ctx = ctx or Context()
    out = []
    with tempfile.TemporaryDirectory(prefix="mortar-fuzz-") as tmp:
        for kind in kinds:
            for k in range(n):
                out.append(run_case(ctx, make_case(ctx, kind, seed + k), Path(tmp)))
    return out


# -- the benchmark --------------------------------------------------------------------------

def table(results: list[Result]) -> str:
    lines = ["| file kind | tried | clear error | still valid: loaded | still valid, "
             "flagged by check | unclear error | crash | clear error or valid |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for kind in KINDS:
        rs = [r for r in results if r.case.kind == kind]
        if not rs:
            continue
        c = Counter(r.outcome for r in rs)
        good = c["clear"] + c["loaded"] + c["flagged"]
        lines.append(f"| {kind} | {len(rs)} | {c['clear']} ({100 * c['clear'] / len(rs):.1f} %)"
                     f" | {c['loaded']} | {c['flagged']} | {c['unclear']} | {c['crash']} | "
                     f"{100 * good / len(rs):.1f} % |")
    return "\n".join(lines)


def by_mutation(results: list[Result]) -> str:
    lines = ["| mutation | tried | clear error | still valid | unclear | crash |",
             "|---|---:|---:|---:|---:|---:|"]
    for name in MUTATIONS:
        rs = [r for r in results if r.case.mutation == name]
        if not rs:
            continue
        c = Counter(r.outcome for r in rs)
        lines.append(f"| {name} | {len(rs)} | {c['clear']} | {c['loaded'] + c['flagged']} | "
                     f"{c['unclear']} | {c['crash']} |")
    return "\n".join(lines)


def write_csv(results: list[Result], path: Path) -> Path:
    import csv

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["kind", "seed", "mutation", "outcome", "detail"])
        for r in results:
            w.writerow([r.case.kind, r.case.seed, r.case.mutation, r.outcome, r.detail[:300]])
    return path


def main(n: int = 200, seed: int = 0, csv_path: Path = DEFAULT_CSV, out: str | None = None,
         command: str = "mortar bench fuzz-files") -> int:
    import time

    from bench.report import update_section

    t0, c0 = time.perf_counter(), time.process_time()
    results = fuzz(n, seed)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    write_csv(results, Path(csv_path))
    crashes = [r for r in results if r.outcome in ("crash", "unclear")]
    body = "\n".join([
        "## Malformed input files",
        "",
        f"Measured by `{command}` ({n} seeded mutations per kind from seed {seed}, "
        f"{len(results)} files, {wall:.1f} s wall / {cpu:.1f} s CPU; per-file outcomes in "
        f"`{Path(csv_path).relative_to(ROOT) if Path(csv_path).is_relative_to(ROOT) else csv_path}`"
        "). Each file goes through what the CLI does with it; see `bench/fuzz_files.py`. "
        "\"Clear error\": every problem names its path (or, for a file-level problem, the "
        "file) in words, not Python's; \"still valid\": the mutation left a valid file "
        "(e.g. an optional key dropped or a number changed); \"flagged by check\": a still "
        "well-formed plan that the plan checker or the safety check then rejects.",
        "",
        table(results),
        "",
        "By mutation (all kinds):",
        "",
        by_mutation(results),
    ] + ([ "", "Not clear:", ""] + [f"- {r.case.kind} #{r.case.seed} ({r.case.mutation}): "
                                     f"{r.outcome}: {r.detail[:300]}" for r in crashes[:20]]
         if crashes else []))
    print(body)
    if out:
        update_section("fuzz-files", body, out)
        print(f"\nwrote the fuzz-files section of {out}")
    return 1 if crashes else 0
