"""Generators and the oracle of the fuzz tests (tests/test_fuzz.py, tests/test_fuzz_cli.py).

Not a test module: pytest does not collect it (its name does not start with ``test_``); the test
modules import it by name (pytest puts tests/ on sys.path for them).

- **Mutations of diagram data** (:func:`mutation`, shared with tests/test_fuzz.py): delete a
  block, redirect a connection, put a random value in a parameter, ...
- **Workspaces** (:func:`make_workspace`): a fresh copy of the shipped diagrams (diagrams/,
  tests/diagrams/, the goldens) in a temporary folder, with a module ``fuzz_evil.py`` beside the
  diagrams that leaves a file ``fuzz_evil_ran`` when it is imported (the test of "no code runs
  from a diagram").
- **Inputs**: random bytes, random YAML documents (tags, anchors, aliases, odd scalars, deep and
  long values, diagram-shaped keys), mutations of the shipped diagrams (data and text), and
  recipes for broken HDF5 logs (random bytes, truncated copies, valid HDF5 with odd content).
- **The oracle** (:func:`invoke` runs ``cli.main(argv)`` in this process, :func:`run_console`
  the console command in a subprocess; :func:`verdict` judges an outcome): exit 0 or 2 (1 only
  where the test allows it), no traceback, a refusal is one line ``WHERE: error: MESSAGE``, no
  file that existed before is destroyed, no code from the diagram ran.

``python tests/fuzzgen.py catalogue [N]`` runs N random examples of every kind and prints each
distinct failure once (the verb, the input, the traceback's last frames): how the catalogue of
issue 15 (/work/coord/fuzz-findings.md) was made.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, Sequence

import yaml
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
if __name__ == "__main__":      # the catalogue: this checkout's blocksim, whatever is installed
    sys.path.insert(0, str(ROOT))

from blocksim.registry import all_types  # noqa: E402
from blocksim.testing import without_compile_notes  # noqa: E402

# =================================================================================================
# Mutations of diagram data (shared with tests/test_fuzz.py)
# =================================================================================================

#: every registered block type with its parameter names, for the 'retype' mutation
ALL_TYPES = {name: list(cls.params) for name, cls in all_types().items()}

TYPE_NAMES = ["math.Gain", "Gain", "Gian", "math.Sum", "sources.Constant", "discrete.UnitDelay",
              "continuous.Integrator", "routing.Mux", "subsystem", "nope.Nope", ":X", "a:b", "os:path",
              "blocksim.block:Block", "", "math.", "logic.Switch", "discrete.PID"]
PORT_NAMES = ["u", "y", "u1", "u2", "u3", "x", "", "in", "out", "y.y", "1", "u_"]
TEXT_SNIPPETS = ["\n", ":", " - ", "[", "]", "{", "}", ": [1, 2", "\t", "&a", "*a", "!!python/object:os.system",
                 "2001-13-45", "'", '"', "#", "blocksim: 2\n", "\n  x: {type: Gain}\n", "<<: *b", "\x00", "%",
                 "? ", "!!binary abc", "\n- ", "   ", "1e999", "-.inf", ".nan", "0x1F", "~"]

numbers = st.one_of(
    st.integers(-5, 5),
    st.integers(-(10 ** 30), 10 ** 30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, 10 ** 400, -0.0, 0.5, 2.5]),
)
expressions = st.sampled_from([
    "", "x", "k", "2*k", "1/0", "k/0", "__import__('os')", "k.__class__", "[1, 2]", "[[1, 2], [3]]",
    "sqrt(-1)", "10**10**10", "2**4000", "'ab' * 10**10", "min()", "(" * 200 + "1" + ")" * 200,
    "lambda: 0", "k[0]", "open('x')", "1 +", "inf", "-inf", "pi", "e**1000", "round(inf)", "floor(nan)",
    "\x00", "a if b else c", "max([1, 2])", "{}", "1e999", "int('3')", "[k, 2*k]", "-k", "k**0.5",
])
small_arrays = st.one_of(
    st.lists(st.floats(-10, 10), max_size=4),
    st.lists(st.sampled_from([0, 1, -1, 2, 0.5]), min_size=1, max_size=4),
    st.lists(st.lists(st.sampled_from([0, 1, -1, 2]), min_size=1, max_size=3), min_size=1, max_size=3),
    st.sampled_from(["sin", "cos", "+-", "*/", "", "zoh", "delay", "linear", "clip", "AND", "NOT", ">", "==",
                     "u2>=threshold", "u2>threshold", "u2~=0", "uniform", "gaussian", "forward", "trapezoidal",
                     "back_calculation", "clamping", "rising", "none"]),
)
values = st.one_of(
    numbers, expressions,
    st.lists(st.one_of(st.integers(-3, 3), st.floats(-1e3, 1e3), st.text(max_size=3)), max_size=4),
    st.lists(st.lists(st.integers(-2, 2), max_size=3), max_size=3),
    st.none(), st.booleans(), st.text(max_size=6),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def block_names(d) -> list:
    """The blocks whose entry is a mapping: an earlier mutation may have replaced ``blocks`` by any
    value, a mapping of text to numbers included, and the mutations below index an entry."""
    blocks = d.get("blocks") if isinstance(d, dict) else None
    return [name for name, spec in blocks.items() if isinstance(spec, dict)] if isinstance(blocks, dict) else []


@st.composite
def mutation(draw, d):
    """Apply one random mutation to the diagram data ``d`` in place."""
    op = draw(st.sampled_from([
        "del_block", "del_conn", "dup_conn", "redirect", "rename_port", "type", "param", "param", "param",
        "solver", "sample_time", "drop_key", "add_param", "parameters", "retype", "retype",
    ]))
    names = block_names(d)
    conns = d.get("connections") if isinstance(d.get("connections"), list) else []
    if op == "del_block" and names:
        del d["blocks"][draw(st.sampled_from(names))]
    elif op in ("del_conn", "dup_conn", "redirect", "rename_port") and conns:
        i = draw(st.integers(0, len(conns) - 1))
        if op == "del_conn":
            del conns[i]
        elif op == "dup_conn":
            conns.append(conns[i])
        elif op == "redirect":
            src, _, dst = str(conns[i]).partition("->")
            if draw(st.booleans()):
                src = draw(st.sampled_from(names + ["ghost", "in", "out"])) + "." + draw(st.sampled_from(PORT_NAMES))
            else:
                dst = draw(st.sampled_from(names + ["ghost", "in", "out"])) + "." + draw(st.sampled_from(PORT_NAMES))
            conns[i] = f"{src.strip()} -> {dst.strip()}"
        else:
            port = draw(st.sampled_from(PORT_NAMES))
            text = str(conns[i])
            conns[i] = text[: text.rfind(".") + 1] + port if "." in text else text
    elif op == "type" and names:
        d["blocks"][draw(st.sampled_from(names))]["type"] = draw(st.sampled_from(TYPE_NAMES))
    elif op == "retype" and names:
        # any registered type, with random values for some of its own parameters
        type_name = draw(st.sampled_from(sorted(ALL_TYPES)))
        pnames = ALL_TYPES[type_name]
        chosen = draw(st.lists(st.sampled_from(pnames), unique=True, max_size=3)) if pnames else []
        d["blocks"][draw(st.sampled_from(names))] = {
            "type": type_name, "params": {p: draw(st.one_of(values, small_arrays)) for p in chosen}}
    elif op == "param" and names:
        spec = d["blocks"][draw(st.sampled_from(names))]
        params = spec.setdefault("params", {})
        if isinstance(params, dict):
            keys = list(params) or ["k"]
            params[draw(st.sampled_from(keys))] = draw(values)
    elif op == "add_param" and names:
        spec = d["blocks"][draw(st.sampled_from(names))]
        params = spec.setdefault("params", {})
        if isinstance(params, dict):
            params[draw(st.sampled_from(["bogus", "k", "value", "n_inputs", "width", "x0", "initial"]))] = \
                draw(values)
    elif op == "parameters":
        target = draw(st.sampled_from(["parameters", "solver", "blocks", "connections", "log", "seed", "name"]))
        d[target] = draw(values)
    elif op == "solver":
        solver = d.setdefault("solver", {})
        if isinstance(solver, dict):
            key = draw(st.sampled_from(["dt", "stop_time", "method", "dt"]))
            solver[key] = draw(st.one_of(values, st.sampled_from(["ode1", "ode3", "euler", 0.0005, 0.01])))
    elif op == "sample_time" and names:
        spec = d["blocks"][draw(st.sampled_from(names))]
        spec["sample_time"] = draw(st.one_of(
            values, st.sampled_from([0.001, 0.003, 0.0015, -1, 0, "inherit", "continuous", "constant",
                                     [0.002, 0.001], [0.002, 0.002], [0.002], [0.002, 0.001, 0],
                                     [float("nan"), 0], [0.002, float("inf")], 1e300])))
    elif op == "drop_key":
        where = draw(st.sampled_from(["top", "block", "solver"]))
        if where == "top":
            d.pop(draw(st.sampled_from(["blocksim", "blocks", "solver", "connections"])), None)
        elif where == "block" and names:
            spec = d["blocks"][draw(st.sampled_from(names))]
            if isinstance(spec, dict):
                spec.pop(draw(st.sampled_from(["type", "params", "file"])), None)
        elif isinstance(d.get("solver"), dict):
            d["solver"].pop("dt", None)


# =================================================================================================
# Workspaces: a copy of the shipped diagrams per example
# =================================================================================================

#: The diagram files of the project, as paths relative to the repository (and to a workspace).
SHIPPED = sorted(str(p.relative_to(ROOT)) for p in [*ROOT.glob("diagrams/*.yaml"), *ROOT.glob("diagrams/lib/*.yaml"),
                                                    *ROOT.glob("tests/diagrams/*.yaml")])
SCENARIOS = sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("diagrams/scenarios/*.yaml"))
#: The diagrams small enough to compile and run for every example of ``run``.
SMALL = ["diagrams/first_order_pi.yaml", "diagrams/dc_motor_pi.yaml",
         *sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("tests/diagrams/*.yaml"))]
TOP_DIAGRAMS = [p for p in SHIPPED if "/lib/" not in p]

EVIL = "fuzz_evil"          #: a module beside the diagrams; importing it leaves a file EVIL_MARK
EVIL_MARK = "fuzz_evil_ran"
EVIL_SOURCE = f'''"""Planted by the fuzz test: importing this module must never happen from a diagram."""
import pathlib
pathlib.Path(__file__).with_name("{EVIL_MARK}").write_text("imported\\n")


class EvilBlock:
    pass
'''


def parents_of(lib: str) -> list[tuple[str, str | None]]:
    """The top diagrams that include the subsystem file ``lib`` (``diagrams/lib/X.yaml``), as
    (diagram, None); a file no diagram includes gets (diagram, file it replaces): the first
    diagram whose subsystem of the same ports it can stand in for (bridge_averaged for
    bridge_switching)."""
    name = "lib/" + os.path.basename(lib)
    found = [(p, None) for p in TOP_DIAGRAMS if name in (ROOT / p).read_text()]
    if found:
        return found
    for p in TOP_DIAGRAMS:
        if "lib/bridge_switching.yaml" in (ROOT / p).read_text():
            return [(p, "diagrams/lib/bridge_switching.yaml")]
    return []


def make_workspace(base: str | os.PathLike | None = None) -> Path:
    """A fresh folder holding copies of diagrams/ (with lib/, scenarios/, policies/), tests/diagrams/
    and tests/golden/ at their repository paths, and the module ``fuzz_evil.py`` beside the diagrams
    of both folders."""
    ws = Path(tempfile.mkdtemp(prefix="ws-", dir=base))
    shutil.copytree(ROOT / "diagrams", ws / "diagrams")
    shutil.copytree(ROOT / "tests" / "diagrams", ws / "tests" / "diagrams")
    (ws / "tests" / "golden").mkdir()
    for p in (ROOT / "tests" / "golden").glob("*.h5"):
        if p.stat().st_size < 100_000:
            shutil.copy(p, ws / "tests" / "golden" / p.name)
    for folder in ("diagrams", "tests/diagrams"):
        (ws / folder / f"{EVIL}.py").write_text(EVIL_SOURCE)
    return ws


# =================================================================================================
# Input generators: random bytes, random YAML, mutations of the shipped diagrams
# =================================================================================================

#: Plain scalars a YAML reader may turn into surprising values.
ODD_SCALARS = [
    "nan", ".nan", ".NaN", "NaN", ".inf", "-.inf", "+.inf", ".Inf", "inf", "1e999", "-1e999", "1e308",
    "1.7976931348623157e308",
    "1e-300", "5e-324", "-0.0", "0", "-1", "0x1F", "0o17", "0b101", "1_000", "+1", "0.", ".5", "1:20", "190:20:30",
    "2001-13-45", "2001-01-01", "2001-12-14t21:59:43.10-05:00", "~", "null", "Null", "yes", "no", "on", "off", "y",
    "true", "False", "=", "<<", "''", '""', "'it''s'", '"\\x00"', '"\\uFFFF"', '"\\U0001F600"', '"\\ud800"', "é",
    "∞", "日本", str(10 ** 400), "-" + str(10 ** 30), "9" * 5000, "'{name.__class__}'", "'{nosuch}'",
    "!!python/object/apply:os.system ['true']", "!!python/name:os.system", "!!binary AAAA", "!!timestamp 2001-13-45",
    "!!int x", "!!float x", "!!bool maybe", "!!null x", "!!str", "'" + "x" * 300 + "'", "|\n  multi\n  line",
]
TAGS = ["!!str", "!!int", "!!float", "!!bool", "!!null", "!!binary", "!!timestamp", "!!set", "!!omap", "!!pairs",
        "!!map", "!!seq", "!custom", "!", "!!python/object:os.system", "!!python/tuple", "!<tag:yaml.org,2002:str>",
        "!!merge", "!!value", "!local"]
ANCHORS = ["a", "b", "c"]
SAFE_TEXT = st.characters(blacklist_categories=("Cs",))


def _scalar_texts() -> st.SearchStrategy[str]:
    return st.one_of(
        st.sampled_from(ODD_SCALARS),
        st.integers(-(10 ** 20), 10 ** 20).map(str),
        st.floats().map(repr),
        st.text(SAFE_TEXT, max_size=12).map(lambda s: json.dumps(s, ensure_ascii=False)),
        st.text(max_size=8).map(json.dumps),                 # \\uXXXX escapes, lone surrogates included
        st.from_regex(r"[A-Za-z_][A-Za-z0-9_./-]{0,12}", fullmatch=True),
        st.sampled_from([10, 1000, 70_000]).map(lambda n: json.dumps("y" * n)),
        st.sampled_from(["*a", "*b", "*c", "*nosuch"]),      # aliases, defined or not
    )


def _decorate(node: str, tag: str | None, anchor: str | None) -> str:
    parts = ([tag] if tag else []) + ([f"&{anchor}"] if anchor else []) + [node]
    return " ".join(parts)


def yaml_nodes(max_leaves: int = 25) -> st.SearchStrategy[str]:
    """Flow-style YAML text of a random tree: mappings, lists, scalars, each optionally tagged and
    anchored; aliases to the anchors; merge keys."""
    keys = st.one_of(st.from_regex(r"[a-z_][a-z0-9_]{0,8}", fullmatch=True), st.sampled_from(
        ["<<", "type", "params", "file", "blocks", "dt", "? x", "[a, b]", "{a: 1}", "~", "1", "'é'", "*a"]))

    def extend(children):
        deco = st.tuples(st.one_of(st.none(), st.sampled_from(TAGS)), st.one_of(st.none(), st.sampled_from(ANCHORS)))
        seq = st.tuples(st.lists(children, max_size=5), deco).map(
            lambda t: _decorate("[" + ", ".join(t[0]) + "]", *t[1]))
        mapping = st.tuples(st.lists(st.tuples(keys, children), max_size=5), deco).map(
            lambda t: _decorate("{" + ", ".join(f"{k}: {v}" for k, v in t[0]) + "}", *t[1]))
        return st.one_of(seq, mapping)

    leaf = st.tuples(_scalar_texts(), st.one_of(st.none(), st.sampled_from(TAGS[:8])),
                     st.one_of(st.none(), st.sampled_from(ANCHORS))).map(
        lambda t: t[0] if t[0].startswith("*") else _decorate(t[0], t[1], t[2]))
    return st.recursive(leaf, extend, max_leaves=max_leaves)


NUMBER_TEXTS = ["0", "-1", "1e-300", "1e308", "1e999", ".nan", "nan", ".inf", "-.inf", "1.0e-4", "0.001", "2",
                str(2 ** 63), str(10 ** 400), "1e-12", "1.5", "'0.01'", "ts_s", "1/0", "[1, 2]", "{a: 1}", "~", "true"]
BLOCK_NAMES = ["a", "b", "g", "in", "out", "1x", "é", "a.b", "a/b", "x" * 300, "ref", "plant", "pi"]
LOG_TEMPLATES = ["runs/{name}.h5", "runs/{nosuch}.h5", "runs/{name.__class__}.h5", "runs/{name!r}.h5",
                 "runs/{name:>5000}.h5", "runs/{0}.h5", "runs/{}.h5", "runs/{{name}}.h5", "runs/{scenario}/{name}.h5",
                 "runs/" + "x" * 300 + ".h5", "/".join(["d"] * 200) + "/x.h5", "", ".", "runs/", "..", "../{name}.h5",
                 "diagrams/{name}.yaml", "diagrams/first_order_pi.yaml", "diagrams/lib/pi_controller.yaml",
                 "diagrams/lib", "runs/{name", "runs/{name}}", "runs/\x00.h5", "runs/a\nb.h5", "runs/é{name}.h5",
                 "missing/folder/../x.h5", "diagrams/scenarios/stable_flat.yaml"]
#: Modules a fuzzed diagram may name (never a random name: a module with side effects could run).
IMPORT_NAMES = ["this", "os", "json", "sys", EVIL, "nosuch_mod_xyz", "", ".", "..x", "blocks", "blocks.math",
                "blocks.nosuch", "controllers.runtime.agent", "controllers", "blocksim", "blocksim.registry", "cli",
                "os.path", "a" * 300, "fuzz_evil.sub"]
CLASS_TYPES = [f"{EVIL}:EvilBlock", "os:system", "os:path", "blocksim.block:Block", "blocks:nope", ":X", "a:",
               "collections:OrderedDict", "builtins:int", "json:JSONDecoder", "nosuch_mod_xyz:Block",
               "blocks.math:Gain",
               "a:b:c", " : "]
#: Subsystem ``file:`` values that are safe to read in this process (no device that never ends).
SUBSYSTEM_FILES = ["/dev/null", "lib", "lib/", "missing.yaml", "../diagrams/lib/pi_controller.yaml",
                   "lib/../lib/dc_motor.yaml", "policies/single_rectifier_drl.npz", "", "~/x.yaml",
                   "x" * 5000 + ".yaml",
                   "\x00.yaml", "file:///etc/hostname", "first_order_pi.yaml", "dc_motor_pi.yaml", "scenarios",
                   "../tests/golden/rc_step.h5", "lib/dc_motor.yaml/", "missing/../lib/dc_motor.yaml", "."]
SAMPLE_TIMES = [1e-300, "1e-300", -0.001, [0.001, -0.0005], "ts_s*0", "1/0", True, [], {}, [1e-3, 1e300],
                [1e-3, 1e-3], 1e-9, 0.5, "inherit", "continuous", [0.001, 0.0005], float("nan"), 10 ** 400]
ODD_NUMBERS = [0, -1, float("nan"), float("inf"), -float("inf"), 1e308, 1e-300, 10 ** 30, 1.5, -0.0, 2 ** 63, "1e-4",
               10 ** 400, -(10 ** 400)]
ODD_VALUES = ODD_NUMBERS + [True, "", [1.0], {"a": 1}, None]


def random_bytes() -> st.SearchStrategy[bytes]:
    """A diagram file's bytes: random, random after a valid header, a BOM, UTF-16, NULs."""
    return st.one_of(
        st.binary(max_size=2048),
        st.binary(max_size=512).map(lambda b: b"blocksim: 1\nblocks:\n  " + b),
        st.binary(max_size=64).map(lambda b: b"\xef\xbb\xbf" + b),
        st.text(max_size=40).map(lambda s: "\ufeffblocksim: 1\n".encode("utf-16") + s.encode("utf-16-le", "replace")),
        st.sampled_from([b"", b"\x00", b"\n", b"---\n", b"...\n", b"\xff\xfe", b"\x80", b"blocksim: 1\n\x00",
                         b"- " * 10_000, b"[" * 500, b"{a: " * 5000, b"&a [*a]", b"!!binary AAAA"]),
    )


@st.composite
def random_yaml(draw) -> str:
    """A YAML document shaped like a diagram (its top-level keys, diagram-like values), with random
    trees, tags, anchors, aliases and odd scalars anywhere; sometimes a directive, several
    documents or deep nesting."""
    node = yaml_nodes()
    number = st.one_of(st.sampled_from(NUMBER_TEXTS), node)

    def flow_map(items):
        return "{" + ", ".join(f"{k}: {v}" for k, v in items) + "}"

    block = st.tuples(
        st.sampled_from(TYPE_NAMES + sorted(ALL_TYPES)[:40]),
        st.lists(st.tuples(st.sampled_from(["k", "value", "kp", "num", "den", "n_inputs", "signs", "x0", "initial",
                                            "policy", "frequency_hz"]), number), max_size=3),
        st.one_of(st.none(), number), st.one_of(st.none(), st.sampled_from(SUBSYSTEM_FILES).map(json.dumps)))
    blocks = st.lists(st.tuples(st.sampled_from(BLOCK_NAMES).map(json.dumps), block), max_size=4).map(
        lambda bs: flow_map((name, flow_map([("type", json.dumps(t)), ("params", flow_map(ps))]
                                            + ([("sample_time", st_)] if st_ else []) + ([("file", f)] if f else [])))
                            for name, (t, ps, st_, f) in bs))
    endpoint = st.tuples(st.sampled_from(BLOCK_NAMES + ["in", "out"]), st.sampled_from(PORT_NAMES)).map(
        lambda t: f"{t[0]}.{t[1]}")
    conn = st.tuples(endpoint, endpoint, st.booleans()).map(
        lambda t: json.dumps(f"{t[0]} -> {t[1]}" if t[2] else f"{t[0]} -> [{t[1]}, {t[0]}]"))
    specials = {
        "blocksim": st.sampled_from(["1", "1", "1", "2", "0", "1.0", "true", "'1'", "!!str 1", "!!int 1", "[1]", "~",
                                    "-1", "1e999", "&v 1"]),
        "name": st.one_of(st.sampled_from(["fuzz", "5", "[1]", "{a: 1}", "~", "''", "a/b", "../x",
                                           "'" + "n" * 300 + "'", "'{name}'"]), node),
        "solver": st.tuples(st.sampled_from(["ode1", "ode2", "ode4", "euler", "5", "~"]), number, number).map(
            lambda t: flow_map([("method", t[0]), ("dt", t[1]), ("stop_time", t[2])])),
        "blocks": blocks,
        "connections": st.lists(conn, max_size=4).map(lambda cs: "[" + ", ".join(cs) + "]"),
        "log": st.tuples(st.sampled_from(LOG_TEMPLATES).map(json.dumps), st.lists(endpoint.map(json.dumps), max_size=2),
                         number).map(lambda t: flow_map([("file", t[0]), ("signals", "[" + ", ".join(t[1]) + "]"),
                                                         ("decimation", t[2])])),
        "imports": st.lists(st.sampled_from(IMPORT_NAMES).map(json.dumps), max_size=2).map(
            lambda xs: "[" + ", ".join(xs) + "]"),
        "parameters": st.lists(st.tuples(st.sampled_from(["k", "ts_s", "x", "pi", "e", "__class__", "1a"]), number),
                               max_size=3).map(flow_map),
        "seed": number,
    }
    top_keys = ["blocksim", "name", "description", "solver", "parameters", "blocks", "connections", "log", "ports",
                "imports", "seed", "scenario", "metrics", "plots", "training", "environment", "bogus", "<<", "? x"]
    chosen = draw(st.lists(st.sampled_from(top_keys), max_size=9, unique=True))
    if draw(st.integers(0, 3)):
        chosen = ["blocksim"] + [k for k in chosen if k != "blocksim"]
    lines = []
    for key in chosen:
        strategy = specials.get(key, node)
        value = draw(st.one_of(strategy, node) if key in specials else node)
        if key == "imports" and not value.startswith("["):
            value = "[" + json.dumps(draw(st.sampled_from(IMPORT_NAMES))) + "]"
        lines.append(f"{key}: {value}")
    text = "\n".join(lines) + "\n"
    if draw(st.integers(0, 5)) == 0:
        text = draw(st.sampled_from(["%YAML 1.1\n---\n", "%TAG ! tag:x,2002:\n---\n", "%YAML 9.9\n---\n", "--- !!map\n",
                                     "---\n", "--- |\n", "&top\n"])) + text
    if draw(st.integers(0, 7)) == 0:
        text += draw(st.sampled_from(["---\nblocksim: 1\n", "...\n", "---\n", "\x00", "<<: *a\n",
                                      "x: " + "[" * 300 + "\n", "deep: " + "[" * 50 + "]" * 50 + "\n"]))
    return text


def _safe_dump(d: Any) -> str:
    try:
        return yaml.safe_dump(d, sort_keys=False, allow_unicode=True, width=120)
    except (yaml.YAMLError, ValueError, TypeError, RecursionError):
        return yaml.dump(d, sort_keys=False)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a YAML tree (mappings and lists), the root excluded."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out.extend(_paths(v, prefix + (k,)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append(prefix + (i,))
            out.extend(_paths(v, prefix + (i,)))
    return out


def _get(node: Any, path: tuple) -> Any:
    for k in path:
        node = node[k]
    return node


def _retype(v: Any) -> Any:
    """The same content in another YAML type."""
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, float)):
        return [v] if abs(v) < 1e6 else str(v)
    if isinstance(v, str):
        return {v: v} if v else 0
    if isinstance(v, list):
        return {str(i): x for i, x in enumerate(v)} if v else None
    if isinstance(v, dict):
        return list(v.items())[:1] and [list(v)[0]] or "mapping"
    return [v]


@st.composite
def data_mutation(draw, d: dict, path: str, values_only: bool = False) -> None:
    """One mutation of diagram data ``d`` (the file ``path`` of a workspace) in place: the shared
    ones above, a generic one at a random key path (delete, replace, change the type, an odd
    number), or one aimed at a class of issue 15 (subsystem files, imports, ``mod:Class``
    types, log file templates, sample times, a block renamed, connections rewired). With
    ``values_only``: only numbers of parameters change (no recompilation)."""
    if values_only:
        spots = [p for p in _paths(d) if len(p) >= 2 and p[0] in ("parameters", "blocks")
                 and (p[0] == "parameters" or "params" in p)
                 and isinstance(_get(d, p), (int, float)) and not isinstance(_get(d, p), bool)]
        if spots:
            p = draw(st.sampled_from(spots))
            _get(d, p[:-1])[p[-1]] = draw(st.one_of(st.sampled_from(ODD_NUMBERS), st.floats(-1e3, 1e3),
                                                   st.integers(-3, 1000)))
        return
    op = draw(st.sampled_from(["shared", "shared", "generic", "generic", "generic", "file", "imports", "class_type",
                               "log", "sample_time", "rename", "rewire", "name", "seed", "metrics"]))
    names = block_names(d)
    if op == "shared":
        draw(mutation(d))
    elif op == "generic":
        paths = _paths(d)
        if not paths:
            return
        p = draw(st.sampled_from(paths))
        parent, key, old = _get(d, p[:-1]), p[-1], _get(d, p)
        what = draw(st.sampled_from(["delete", "replace", "retype", "number", "duplicate"]))
        if what == "delete":
            del parent[key]
        elif what == "replace":
            parent[key] = draw(values)
        elif what == "retype":
            parent[key] = _retype(old)
        elif what == "number":
            parent[key] = draw(st.sampled_from(ODD_VALUES))
        elif isinstance(parent, list):
            parent.insert(key, copy.deepcopy(old))
        else:
            parent[f"{key}_copy" if isinstance(key, str) else key] = copy.deepcopy(old)
    elif op == "file":
        subs = [n for n in names if d["blocks"][n].get("type") == "subsystem"]
        target = draw(st.sampled_from(subs or names)) if (subs or names) else None
        if target is not None:
            d["blocks"][target]["type"] = "subsystem"
            d["blocks"][target]["file"] = draw(st.one_of(st.sampled_from(SUBSYSTEM_FILES),
                                                         st.just(os.path.basename(path))))
            d["blocks"][target].pop("sample_time", None)
    elif op == "imports":
        d["imports"] = draw(st.one_of(st.lists(st.sampled_from(IMPORT_NAMES), min_size=1, max_size=2),
                                      st.sampled_from(IMPORT_NAMES), st.sampled_from([5, None, {"a": "os"}, [["os"]]])))
    elif op == "class_type" and names:
        d["blocks"][draw(st.sampled_from(names))]["type"] = draw(st.sampled_from(CLASS_TYPES))
    elif op == "log":
        log = d.get("log") if isinstance(d.get("log"), dict) else {}
        log["file"] = draw(st.one_of(st.sampled_from(LOG_TEMPLATES), st.sampled_from([5, ["x.h5"], None])))
        d["log"] = log
    elif op == "sample_time" and names:
        d["blocks"][draw(st.sampled_from(names))]["sample_time"] = draw(st.sampled_from(SAMPLE_TIMES))
    elif op == "rename" and names:
        old = draw(st.sampled_from(names))
        new = draw(st.sampled_from(BLOCK_NAMES + [old + "2", old.upper()]))
        if new not in d["blocks"]:
            d["blocks"] = {(new if k == old else k): v for k, v in d["blocks"].items()}
            if draw(st.booleans()) and isinstance(d.get("connections"), list):   # rewire consistently
                d["connections"] = [re.sub(rf"\b{re.escape(old)}\.", f"{new}.", c) if isinstance(c, str) else c
                                    for c in d["connections"]]
    elif op == "rewire" and isinstance(d.get("connections"), list) and d["connections"]:
        conns = d["connections"]
        i, j = draw(st.integers(0, len(conns) - 1)), draw(st.integers(0, len(conns) - 1))
        ci, cj = str(conns[i]).partition("->"), str(conns[j]).partition("->")
        how = draw(st.sampled_from(["swap", "self", "fan"]))
        if how == "swap":
            conns[i], conns[j] = f"{ci[0].strip()} -> {cj[2].strip()}", f"{cj[0].strip()} -> {ci[2].strip()}"
        elif how == "self" and names:   # a block's output into its own input
            n = draw(st.sampled_from(names))
            conns.append(f"{n}.y -> {n}.u")
        else:
            conns[i] = f"{ci[0].strip()} -> [{ci[2].strip()}, {cj[2].strip()}, ghost.u]"
    elif op == "name":
        d["name"] = draw(st.sampled_from([5, None, [1], {"a": 1}, "", "a/b", "../../x", "n" * 300, "{name}", True,
                                          "x\ny", "\x00"]))
    elif op == "seed":
        d["seed"] = draw(st.sampled_from([-1, 2 ** 64, 1.5, "x", float("nan"), 10 ** 400, True, [1]]))
    elif op == "metrics":
        section = draw(st.sampled_from(["metrics", "plots"]))
        paths = [(section,) + p for p in _paths(d.get(section))] if isinstance(d.get(section), (dict, list)) else []
        if paths:
            p = draw(st.sampled_from(paths))
            _get(d, p[:-1])[p[-1]] = draw(st.one_of(values, st.sampled_from(ODD_VALUES),
                                                   st.sampled_from(["nosuch.y", "motor.speed[5]", "a/b.c", ""])))
        else:
            d[section] = draw(values)


@st.composite
def text_mutation(draw, text: str) -> str:
    """One mutation of a YAML text: a line deleted, duplicated (a duplicate key) or swapped, the
    text truncated, a snippet inserted, a number replaced by an odd one."""
    lines = text.splitlines(keepends=True) or [""]
    op = draw(st.sampled_from(["delete", "duplicate", "swap", "truncate", "insert", "number"]))
    i = draw(st.integers(0, len(lines) - 1))
    if op == "delete":
        del lines[i]
    elif op == "duplicate":
        lines.insert(i, lines[i])
    elif op == "swap":
        j = draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
    elif op == "truncate":
        return text[: draw(st.integers(0, len(text)))]
    elif op == "insert":
        pos = draw(st.integers(0, len(text)))
        snippet = draw(st.one_of(st.sampled_from(TEXT_SNIPPETS), st.text(max_size=5)))
        return text[:pos] + snippet + text[pos:]
    else:
        spots = [m.span() for m in re.finditer(r"(?<![\w.])-?\d+(\.\d+)?(e-?\d+)?(?![\w.])", text)]
        if spots:
            a, b = draw(st.sampled_from(spots))
            return text[:a] + draw(st.sampled_from(["0", "-1", ".nan", ".inf", "1e308", "1e-300", "1e999",
                                                    str(10 ** 400), "1.5", "0x10"])) + text[b:]
    return "".join(lines)


@dataclasses.dataclass
class Mutant:
    """A shipped diagram file mutated: ``path`` (relative to a workspace) gets ``text``; the
    commands load ``diagram`` (the file itself or a diagram that includes it), with ``scenario``."""

    path: str
    text: str | bytes
    diagram: str
    scenario: str | None = None
    replaces: str | None = None     # the workspace file that ``text`` is also written to
    source: str | None = None       # the shipped file mutated, when not ``path`` (a stand-in)

    @property
    def top(self) -> bool:
        """Whether the mutated file is the diagram the command loads (not a subsystem or scenario)."""
        return self.path == self.diagram

    def __repr__(self) -> str:
        """The file and the lines that differ from the shipped one (or from its data as written by
        yaml.safe_dump, whichever is shorter)."""
        import difflib
        shipped = ROOT / (self.source or self.path)
        original = shipped.read_text() if shipped.exists() else ""
        new = self.text if isinstance(self.text, str) else self.text.decode("utf-8", "replace")
        diffs = []
        for ref in (original, _safe_dump(yaml.safe_load(original)) if original else ""):
            diffs.append([line for line in difflib.unified_diff(ref.splitlines(), new.splitlines(), lineterm="", n=0)
                          if not line.startswith(("---", "+++", "@@"))])
        diff = min(diffs, key=len)
        shown = "\n".join(line[:300] for line in diff[:30]) + ("\n..." if len(diff) > 30 else "")
        extra = f", scenario={self.scenario!r}" if self.scenario else ""
        return f"Mutant({self.path!r} loaded through {self.diagram!r}{extra}; diff from the shipped file:\n{shown})"

    def write(self, ws: Path) -> None:
        for target in filter(None, (self.path, self.replaces)):
            data = self.text.encode("utf-8", "surrogateescape") if isinstance(self.text, str) else self.text
            (ws / target).write_bytes(data)


@st.composite
def mutants(draw, files: Sequence[str] = tuple(SHIPPED) + tuple(SCENARIOS), values_only: bool | None = None) -> Mutant:
    """A mutation of one of ``files``: data mutations (1 to 3), then maybe text mutations; or text
    mutations of the original (comments kept). ``values_only`` True: only parameter numbers change;
    None: that, most of the time, for the small diagrams' runs."""
    path = draw(st.sampled_from(list(files)))
    original = (ROOT / path).read_text()
    only_values = draw(st.integers(0, 9)) < 6 if values_only is None else values_only
    if only_values:
        d = yaml.safe_load(original)
        draw(data_mutation(d, path, values_only=True))
        text = _safe_dump(d)
    elif draw(st.integers(0, 3)) == 0:
        text = original
        for _ in range(draw(st.integers(1, 3))):
            text = draw(text_mutation(text))
    else:
        d = yaml.safe_load(original)
        for _ in range(draw(st.integers(1, 3))):
            draw(data_mutation(d, path))
        text = _safe_dump(d)
        for _ in range(draw(st.integers(0, 1)) if draw(st.integers(0, 2)) == 0 else 0):
            text = draw(text_mutation(text))
    scenario, source = None, None
    diagram, replaces = path, None
    if "/lib/" in path:
        parents = parents_of(path)
        if parents:
            diagram, replaces = draw(st.sampled_from(parents))
            if replaces:                 # the stand-in takes the place of the file it replaces
                source, path, replaces = path, replaces, None
    elif path in SCENARIOS:
        diagram = draw(st.sampled_from([p for p in TOP_DIAGRAMS if "\nscenario:" in (ROOT / p).read_text()]))
        scenario = os.path.relpath(ROOT / path, (ROOT / diagram).parent)
    return Mutant(path, text, diagram, scenario, replaces, source)


# =================================================================================================
# Broken logs
# =================================================================================================

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
LOG_ATTRS = ["metrics", "plots", "stop_time", "seed", "decimation", "dt", "diagram_name", "diagram_text", "golden",
             "golden_rtol", "golden_atol", "complete", "blocksim_version", "scenario", "t_end", "overrides"]
ATTR_VALUES = [0, -1, float("nan"), float("inf"), 1e300, 1e12, 2 ** 62, -(2 ** 62), 0.5, "text", "", "{}", "[]", "null",
               "{\"a\": 1}", "{", b"\xff\xfe", [1.0, 2.0], True, "é" * 10, "x" * 100_000]


@dataclasses.dataclass
class LogRecipe:
    """How to make a broken log file from a base log: ``kind`` is 'bytes' (``data``), 'empty',
    'truncate' (the base's first ``size`` bytes), 'h5' (a copy of the base with the HDF5 edits
    ``edits``), 'directory', 'missing', or (subprocess only) 'fifo', 'devzero', 'bitflip'."""

    kind: str
    base: str = ""
    data: bytes = b""
    size: int = 0
    edits: tuple = ()

    def make(self, ws: Path, name: str = "log.h5") -> Path:
        target = ws / name
        if self.kind == "bytes":
            target.write_bytes(self.data)
        elif self.kind == "empty":
            target.write_bytes(b"")
        elif self.kind == "truncate":
            target.write_bytes((ws / self.base).read_bytes()[: self.size])
        elif self.kind == "bitflip":
            raw = bytearray((ws / self.base).read_bytes())
            for pos, bit in self.edits:
                raw[pos % len(raw)] ^= 1 << bit
            target.write_bytes(bytes(raw))
        elif self.kind == "h5":
            shutil.copy(ws / self.base, target)
            apply_h5_edits(target, self.edits)
        elif self.kind == "directory":
            target.mkdir()
        elif self.kind == "fifo":
            os.mkfifo(target)
        elif self.kind == "devzero":
            return Path("/dev/zero")
        return target


def apply_h5_edits(path: Path, edits: Sequence[tuple]) -> None:
    """Edit a valid HDF5 log: ('attr', name, value) sets a root attribute (value None deletes it),
    ('json', name, mutator seed) mutates the JSON of a root attribute, ('time', how), ('signals',
    how), ('signal', index, how), ('dsattr', index, name, value)."""
    import h5py
    import numpy as np
    with h5py.File(path, "a") as fh:
        datasets: list = []
        if isinstance(fh.get("signals"), h5py.Group):
            fh["signals"].visititems(lambda n, o: datasets.append(o.name) if isinstance(o, h5py.Dataset) else None)
        for edit in edits:
            kind = edit[0]
            if kind == "attr":
                _, name, value = edit
                if value is None:
                    fh.attrs.pop(name, None)
                else:
                    with contextlib.suppress(TypeError, ValueError):   # a value HDF5 cannot hold
                        fh.attrs[name] = value
            elif kind == "json":
                _, name, mutated = edit
                fh.attrs[name] = mutated
            elif kind == "time" and "time" in fh:
                how = edit[1]
                n = fh["time"].shape[0] if isinstance(fh["time"], h5py.Dataset) and fh["time"].shape else 0
                del fh["time"]
                if how == "group":
                    fh.create_group("time")
                elif _odd_dataset(how, n) is not None:
                    fh["time"] = _odd_dataset(how, n)
            elif kind == "signals" and "signals" in fh:
                how = edit[1]
                del fh["signals"]
                if how == "dataset":
                    fh["signals"] = np.zeros(3)
                elif how == "empty":
                    fh.create_group("signals")
                elif how == "softlink":
                    fh["signals"] = h5py.SoftLink("/nosuch")
                elif how == "extlink":
                    fh["signals"] = h5py.ExternalLink("nosuch.h5", "/signals")
            elif kind == "signal" and datasets:
                _, index, how = edit
                name = datasets[index % len(datasets)]
                if name not in fh:
                    continue
                n = fh[name].shape[0] if isinstance(fh[name], h5py.Dataset) and fh[name].shape else 0
                del fh[name]
                if how == "group":
                    fh.create_group(name)
                elif how == "softlink":
                    fh[name] = h5py.SoftLink("/nosuch")
                else:
                    replacement = _odd_dataset(how, n)
                    if replacement is not None:
                        fh[name] = replacement
            elif kind == "dsattr" and datasets:
                _, index, name, value = edit
                ds = datasets[index % len(datasets)]
                if ds in fh:
                    with contextlib.suppress(TypeError, ValueError):
                        fh[ds].attrs[name] = value


def _odd_dataset(how: str, n: int):
    import numpy as np
    n = max(n, 1)
    return {
        "none": None, "empty": np.zeros(0), "scalar": np.float64(1.0), "2d": np.zeros((n, 3)),
        "3d": np.zeros((n, 2, 2)),
        "int": np.arange(n, dtype=np.int8), "str": np.array([b"x"] * n), "nan": np.full(n, np.nan),
        "inf": np.full(n, np.inf), "reversed": np.linspace(1, 0, n), "short": np.zeros(max(n // 2, 1)),
        "long": np.zeros(n * 2 + 1), "constant": np.zeros(n), "complex": np.zeros(n, dtype=complex),
        "bool": np.zeros(n, dtype=bool), "huge": np.full(n, 1e308), "one": np.zeros(1),
    }[how]


ODD_DATASETS = ["none", "empty", "scalar", "2d", "3d", "int", "str", "nan", "inf", "reversed", "short", "long",
                "constant", "complex", "bool", "huge", "one"]


def _mutate_json(draw, text: str) -> str:
    try:
        tree = json.loads(text)
    except (TypeError, ValueError):
        tree = {}
    paths = _paths(tree)
    if paths and draw(st.integers(0, 4)):
        p = draw(st.sampled_from(paths))
        parent = _get(tree, p[:-1])
        what = draw(st.sampled_from(["delete", "replace", "number", "retype"]))
        if what == "delete":
            del parent[p[-1]]
        elif what == "replace":
            parent[p[-1]] = draw(st.one_of(st.sampled_from(ODD_NUMBERS[:9]), st.text(max_size=5), st.none(),
                                           st.sampled_from(["nosuch.y", "motor.speed[9]", "", [], {}])))
        elif what == "number":
            parent[p[-1]] = draw(st.sampled_from([0, -1, 1e308, 1e-300, 10 ** 30, 0.5, 1e12]))
        else:
            parent[p[-1]] = _retype(parent[p[-1]])
        return json.dumps(tree)     # NaN and Infinity as JSON's extensions, as Python writes them
    return draw(st.sampled_from(["", "{", "[]", "null", "1", "\"x\"", "{\"signal\": 5}", "NaN", json.dumps(tree) * 2]))


#: The logs the reader verbs are given broken copies of (paths in a workspace) and their diagram.
BASE_LOGS = {"tests/golden/rc_step.h5": "tests/diagrams/rc_step.yaml",
             "tests/golden/pi_loop.h5": "tests/diagrams/pi_loop.yaml",
             "dc_motor_pi.h5": "diagrams/dc_motor_pi.yaml"}


@st.composite
def log_recipes(draw, base_attrs: dict[str, dict[str, Any]] | None = None, subprocess_only: bool = False) -> LogRecipe:
    """A broken log. ``base_attrs``: the root attributes of each base log (the JSON ones are
    mutated). ``subprocess_only`` adds the kinds that may hang or crash the process reading them."""
    base = draw(st.sampled_from(sorted(BASE_LOGS)))
    kinds = ["bytes", "bytes", "empty", "truncate", "truncate", "h5", "h5", "h5", "h5", "directory", "missing"]
    if subprocess_only:
        kinds += ["bitflip", "bitflip"]
    kind = draw(st.sampled_from(kinds))
    if kind == "bytes":
        data = draw(st.one_of(st.binary(max_size=4096),
                              st.binary(max_size=2048).map(lambda b: HDF5_SIGNATURE + b),
                              st.binary(max_size=512).map(lambda b: b"\x00" * 512 + HDF5_SIGNATURE + b)))
        return LogRecipe("bytes", base, data=data)
    if kind == "truncate":
        size = (ROOT / base).stat().st_size if (ROOT / base).exists() else 100_000
        return LogRecipe("truncate", base, size=draw(st.one_of(st.integers(0, 4096), st.integers(0, size))))
    if kind == "bitflip":
        flips = st.lists(st.tuples(st.integers(0, 10 ** 6), st.integers(0, 7)), min_size=1, max_size=8)
        return LogRecipe("bitflip", base, edits=tuple(draw(flips)))
    if kind != "h5":
        return LogRecipe(kind, base)
    edits = []
    attrs = (base_attrs or {}).get(base, {})
    for _ in range(draw(st.integers(1, 4))):
        what = draw(st.sampled_from(["attr", "attr", "json", "json", "time", "signals", "signal", "signal", "dsattr"]))
        if what == "attr":
            edits.append(("attr", draw(st.sampled_from(LOG_ATTRS)),
                          draw(st.one_of(st.none(), st.sampled_from(ATTR_VALUES)))))
        elif what == "json":
            name = draw(st.sampled_from(["metrics", "plots", "scenario", "overrides"]))
            edits.append(("json", name, _mutate_json(draw, str(attrs.get(name, "{}")))))
        elif what == "time":
            edits.append(("time", draw(st.sampled_from(ODD_DATASETS + ["group"]))))
        elif what == "signals":
            edits.append(("signals", draw(st.sampled_from(["dataset", "empty", "softlink", "extlink", "none"]))))
        elif what == "signal":
            edits.append(("signal", draw(st.integers(0, 9)),
                          draw(st.sampled_from(ODD_DATASETS + ["group", "softlink"]))))
        else:
            edits.append(("dsattr", draw(st.integers(0, 9)),
                          draw(st.sampled_from(["rtol", "atol", "unit", "decimation"])),
                          draw(st.sampled_from(ATTR_VALUES))))
    return LogRecipe("h5", base, edits=tuple(edits))


# =================================================================================================
# The oracle
# =================================================================================================

IN_PROCESS_TIMEOUT_S = 60       #: a call of cli.main that takes longer is a hang
SUBPROCESS_TIMEOUT_S = 60
SUBPROCESS_MEMORY_BYTES = 6 * 2 ** 30   #: the address-space limit of a subprocess (a read without end fails)
MAX_ERROR_LINE = 2000           #: the longest acceptable error line (quoted input is cut to 200 characters)
ALLOWED_PACKAGES = ("blocks", "controllers")   #: the packages of the blocksim.blocks entry points

ERROR_LINE = re.compile(r"^\S.*?: error: \S.*$")
USAGE_LINE = re.compile(r"^(usage: |\s+\S)")
WARNING_LINE = re.compile(r".*: warning: |^\S+:\d+: \w*Warning: ")   # blocksim's warnings, Python's warnings


class Hang(BaseException):
    """Raised in a command that ran past :data:`IN_PROCESS_TIMEOUT_S` (by SIGALRM)."""


@dataclasses.dataclass
class Outcome:
    """What a command did: its exit status (None when an exception escaped ``cli.main``), its
    output (stderr holds what Python and C code wrote to it), the escaped exception, the exception
    the command raised and run_guarded turned into the exit status, and whether it hung."""

    argv: list
    status: int | None
    stdout: str
    stderr: str
    exc: BaseException | None = None
    raised: BaseException | None = None
    hung: bool = False
    wall_s: float = 0.0
    signal: int | None = None


_ALARM = {"armed": False}


def _on_alarm(signum, frame):
    # The timer repeats every second after the first alarm: a Hang raised where an exception is
    # swallowed (a callback of a compiled library) is raised again until it ends the command.
    if _ALARM["armed"]:
        raise Hang(f"no answer after {IN_PROCESS_TIMEOUT_S} s")


def invoke(argv: Sequence[str], cwd: str | os.PathLike, timeout_s: float = IN_PROCESS_TIMEOUT_S) -> Outcome:
    """``cli.main(argv)`` in this process, in the folder ``cwd`` (put first on sys.path with its
    folders of diagrams, as a user's working directory may be: a module beside a diagram can be
    imported by name), with stdout and stderr captured at the Python and the file
    descriptor level (HDF5 and numba write to the descriptors)."""
    import cli
    raised: list[BaseException] = []
    commands = {name: getattr(cli, name) for name in dir(cli) if name.startswith("cmd_")}

    def recording(func):
        def command(args):
            try:
                return func(args)
            except BaseException as exc:
                raised.append(exc)
                raise
        return command

    status, exc, hung = None, None, False
    py_out, py_err = io.StringIO(), io.StringIO()
    saved_cwd, saved_path = os.getcwd(), list(sys.path)
    sys.stdout.flush()
    sys.stderr.flush()
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as c_out:
        saved_fds = os.dup(1), os.dup(2)
        previous = signal.signal(signal.SIGALRM, _on_alarm)
        try:
            os.dup2(c_out.fileno(), 1)
            os.dup2(c_out.fileno(), 2)
            for name, func in commands.items():
                setattr(cli, name, recording(func))
            os.chdir(cwd)
            sys.path[:0] = [str(cwd)] + [str(Path(cwd) / d) for d in ("diagrams", "tests/diagrams")
                                         if (Path(cwd) / d).is_dir()]
            _ALARM["armed"] = True
            signal.setitimer(signal.ITIMER_REAL, timeout_s, 1.0)
            with contextlib.redirect_stdout(py_out), contextlib.redirect_stderr(py_err):
                try:
                    try:
                        status = cli.main(list(argv))
                    finally:
                        _ALARM["armed"] = False
                except SystemExit as e:
                    status = 0 if e.code is None else e.code if isinstance(e.code, int) else 1
                except Hang as e:
                    hung, exc = True, e
                except BaseException as e:   # noqa: BLE001 - anything that escapes is the finding
                    exc = e
        finally:
            _ALARM["armed"] = False
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
            for name, func in commands.items():
                setattr(cli, name, func)
            os.chdir(saved_cwd)
            sys.path[:] = saved_path
            for mod in [m for m in sys.modules if m == EVIL or m.startswith(EVIL + ".")]:
                del sys.modules[mod]
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved_fds[0], 1)
            os.dup2(saved_fds[1], 2)
            os.close(saved_fds[0])
            os.close(saved_fds[1])
        c_out.seek(0)
        c_text = c_out.read().decode("utf-8", "replace")
    return Outcome(list(argv), status, py_out.getvalue() + c_text, py_err.getvalue() + c_text, exc,
                   raised[-1] if raised else None, hung, time.perf_counter() - t0)


def _limit_memory() -> None:
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (SUBPROCESS_MEMORY_BYTES, SUBPROCESS_MEMORY_BYTES))


def console_command() -> list[str]:
    """The ``blocksim`` command as tests/test_cli.py runs it (``python -m cli`` with the repository
    on PYTHONPATH)."""
    return [sys.executable, "-m", "cli"]


def run_console(argv: Sequence[str], cwd: str | os.PathLike, timeout_s: float = SUBPROCESS_TIMEOUT_S) -> Outcome:
    """The console command in a subprocess (address space limited to SUBPROCESS_MEMORY_BYTES)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    try:
        res = subprocess.run([*console_command(), *argv], cwd=cwd, env=env, capture_output=True, timeout=timeout_s,
                             preexec_fn=_limit_memory, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        out = (exc.stdout or b"").decode("utf-8", "replace")
        err = (exc.stderr or b"").decode("utf-8", "replace")
        return Outcome(list(argv), None, out, err, hung=True, wall_s=time.perf_counter() - t0)
    out, err = res.stdout.decode("utf-8", "replace"), res.stderr.decode("utf-8", "replace")
    sig = -res.returncode if res.returncode < 0 else None
    return Outcome(list(argv), res.returncode if res.returncode >= 0 else None, out, err,
                   wall_s=time.perf_counter() - t0, signal=sig)


def long_chunks(text: str | bytes) -> bool:
    """Whether a run of this diagram text might spend a long time in one compiled chunk (0.1 s of
    simulated time, at least 10^5 steps), where this process cannot stop it: a base step ``dt``
    that is not a number of at least 1e-7 s (a parameter's value counts). Such runs go to a
    subprocess, which a timeout can end."""
    try:
        data = yaml.safe_load(text)
        dt = data["solver"]["dt"]
    except Exception:   # noqa: BLE001 - no readable solver section: the loader refuses it quickly
        return False
    if isinstance(dt, str):
        params = data.get("parameters") if isinstance(data.get("parameters"), dict) else {}
        dt = params.get(dt.strip(), dt)
    return not (isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt >= 1e-7)


# -- what is on disk ---------------------------------------------------------------------------------------

def is_blocksim_log(path: Path) -> bool:
    """An HDF5 file with a ``blocksim_version`` attribute."""
    try:
        with open(path, "rb") as fh:
            if fh.read(8) != HDF5_SIGNATURE:
                return False
        import h5py
        with h5py.File(path, "r") as fh:
            return "blocksim_version" in fh.attrs
    except Exception:   # noqa: BLE001 - anything unreadable is not a log
        return False


def snapshot(ws: Path) -> dict[str, tuple[str, bool]]:
    """Every regular file under ``ws``: relative path -> (sha256, whether it is a blocksim log)."""
    out = {}
    for p in ws.rglob("*"):
        if p.is_file() and not p.is_symlink():
            out[str(p.relative_to(ws))] = (hashlib.sha256(p.read_bytes()).hexdigest(),
                                           is_blocksim_log(p))   # whatever its name: a log may be called x.png
    return out


EMPTY_SHA256 = hashlib.sha256(b"").hexdigest()


def destroyed(ws: Path, before: dict[str, tuple[str, bool]], may_replace: Sequence[str] = ()) -> list[str]:
    """The files of ``before`` that are gone or changed, other than a blocksim log replaced by a
    readable one (``may_replace``: paths relative to ``ws`` the command is asked to write) and an
    empty file (it holds nothing to lose: docs/security.md; the workspace's inputs are not empty)."""
    bad = []
    for rel, (digest, was_log) in before.items():
        p = ws / rel
        if not p.is_file():
            bad.append(f"{rel} (removed)")
            continue
        if hashlib.sha256(p.read_bytes()).hexdigest() == digest or digest == EMPTY_SHA256:
            continue
        if was_log and rel in may_replace and is_blocksim_log(p):
            continue
        bad.append(f"{rel} ({'a blocksim log' if was_log else 'not a blocksim log'}, overwritten"
                   f"{'' if is_blocksim_log(p) or not was_log else ' by an unreadable file'})")
    return bad


def foreign_modules(text: str | bytes) -> list[str]:
    """The modules a diagram text names (``imports:``, ``type: "mod:Class"``) outside the block
    libraries' packages (:data:`ALLOWED_PACKAGES`)."""
    try:
        data = yaml.safe_load(text)
    except Exception:   # noqa: BLE001 - the loader decides what a broken text means
        return []
    if not isinstance(data, dict):
        return []
    names = []
    imports = data.get("imports")
    for mod in imports if isinstance(imports, list) else [imports] if isinstance(imports, str) else []:
        if isinstance(mod, str):
            names.append(mod)
    blocks = data.get("blocks")
    for spec in blocks.values() if isinstance(blocks, dict) else []:
        t = spec.get("type") if isinstance(spec, dict) else None
        if isinstance(t, str) and ":" in t:
            names.append(t.split(":", 1)[0].strip())
    return [m for m in names if m.strip() and m.split(".")[0] not in ALLOWED_PACKAGES]


_CORE = "tag:yaml.org,2002:"
#: The tags a node may carry explicitly (docs/security.md): on a value the standard scalar tags,
#: on a list !!seq, on a mapping !!map; any other tag is refused wherever it stands.
PLAIN_TAGS = {yaml.ScalarEvent: {_CORE + k for k in ("null", "bool", "int", "float", "binary", "timestamp", "str")},
              yaml.SequenceStartEvent: {_CORE + "seq"}, yaml.MappingStartEvent: {_CORE + "map"}}


def explicit_tags(text: str | bytes) -> list[str]:
    """The explicit YAML tags of a text that parses which are not plain ones (:data:`PLAIN_TAGS`:
    ``!custom``, ``!!set``, ``!!python/...``, a tag on a list or a mapping); issue 15 (class 9): a
    diagram with such a tag is refused."""
    try:
        return [e.tag for e in yaml.parse(text, Loader=yaml.SafeLoader)
                if getattr(e, "tag", None) not in (None, "!") and e.tag not in PLAIN_TAGS.get(type(e), ())]
    except Exception:   # noqa: BLE001 - a text that does not parse is refused anyway
        return []


def must_refuse(text: str | bytes | None) -> str | None:
    """Why a diagram, subsystem or scenario file's text must be refused although the loader may
    accept it (issue 15, class 9): an explicit YAML tag anywhere; a ``name`` or ``description``
    that is not text."""
    if text is None:
        return None
    tags = explicit_tags(text)
    if tags:
        return f"the file has YAML tags ({', '.join(sorted(set(tags)))[:200]})"
    try:
        data = yaml.safe_load(text)
    except Exception:   # noqa: BLE001
        return None
    for key in ("name", "description"):
        if isinstance(data, dict) and key in data and not isinstance(data[key], str):
            return f"the file's {key} is not text ({data[key]!r:.80})"
    return None


def template_problem(text: str | bytes) -> str | None:
    """Why the ``log: {file: ...}`` template of a diagram must be refused (issue 15, class 8): a
    field other than ``{name}`` and ``{scenario}``, an attribute, an index, a conversion or a
    format specification; None when it is fine or absent."""
    import string
    try:
        data = yaml.safe_load(text)
        template = data["log"]["file"]
    except Exception:   # noqa: BLE001
        return None
    if not isinstance(template, str):
        return None
    try:
        fields = [(f, spec, conv) for _lit, f, spec, conv in string.Formatter().parse(template) if f is not None]
    except ValueError as exc:
        return f"the log file template {template[:60]!r} is malformed ({exc})"
    for field, spec, conv in fields:
        if field not in ("name", "scenario") or spec or conv:
            return f"the log file template {template[:60]!r} has the field {{{field}{'!' + conv if conv else ''}" \
                   f"{':' + spec[:10] if spec else ''}}}"
    return None


# -- the verdict --------------------------------------------------------------------------------------------

@dataclasses.dataclass
class Failure:
    """One broken rule: ``kind`` (a short key), ``detail`` (the message), the escaped exception."""

    kind: str
    detail: str
    exc: BaseException | None = None
    output: str = ""            #: the command's whole stderr (for a subprocess's traceback)

    def signature(self) -> str:
        """What tells this failure from another (for the catalogue): the kind, the exception type
        and its last frame in the project, or the error message with numbers and paths removed."""
        if self.exc is not None:
            return f"{self.kind}: {type(self.exc).__name__} at {last_frames(self.exc, 1)}"
        if self.kind == "traceback":          # a subprocess's traceback: its exception and last frames
            text = self.output or self.detail
            frames = re.findall(r'File "([^"]+)", line (\d+), in (\S+)', text)
            mine = [f for f in frames if str(ROOT) in f[0] and ".venv" not in f[0]]
            excs = re.findall(r"(?m)^([A-Za-z_.]*(?:Error|Exception|Interrupt))\b", text)
            where = " <- ".join(f"{os.path.relpath(f[0], ROOT)}:{f[1]} {f[2]}" for f in reversed(mine[-1:]))
            return f"traceback: {excs[-1] if excs else '?'} at {frames[-1][2] if frames else '?'} <- {where}"
        text = re.sub(r"/\S+|0x[0-9a-f]+|\d+(\.\d+)?(e[-+]?\d+)?|'[^']*'", "_", self.detail.split("\n")[0])
        return f"{self.kind}: {text[:160]}"


def last_frames(exc: BaseException, n: int = 3) -> str:
    """The last ``n`` frames of ``exc``'s traceback inside the project (file:line function)."""
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if str(ROOT) in f.filename and "/tests/" not in f.filename and ".venv" not in f.filename]
    use = (mine or frames)[-n:]
    last = frames[-1] if frames else None
    text = " <- ".join(f"{os.path.relpath(f.filename, ROOT)}:{f.lineno} {f.name}" for f in reversed(use))
    if last is not None and (not mine or last is not mine[-1]):
        text = f"{os.path.basename(last.filename)}:{last.lineno} {last.name} <- " + text
    return text


def verdict(out: Outcome, verb: str, *, allow_mismatch: bool = False, may_run: bool = False,
            ws: Path | None = None, before: dict | None = None, may_replace: Sequence[str] = (),
            foreign: Sequence[str] = (), must_refuse: str | None = None) -> Failure | None:
    """The first rule ``out`` breaks, or None.

    - no exception escapes ``cli.main``, the command does not hang, no signal ends it;
    - the exit status is 0 or 2; 1 is allowed for a SimulationError (a NaN at run time) of a verb
      that runs a diagram (``may_run``) and, with ``allow_mismatch``, for ``golden compare``'s
      mismatch (a report on stdout, nothing on stderr) and ``compare``'s metrics that cannot be
      computed from the runs' logs (its documented exit status 1);
    - no "Traceback" and no HDF5 error stack in the output;
    - a refusal (status != 0) ends stderr with one line ``WHERE: error: MESSAGE`` (at most
      MAX_ERROR_LINE characters), after at most argparse's usage lines and warnings (blocksim's
      ``WHERE: warning: ...``, Python's ``FILE:LINE: XWarning: ...`` and its source line);
    - a success prints no error line, and no ``metrics failed`` warning (a metrics bug caught);
    - ``ws``/``before``: no file that existed before is changed, other than a blocksim log in
      ``may_replace`` replaced by a readable one; the planted module ``fuzz_evil`` did not run;
    - ``foreign``: the modules outside the block libraries the input names: success is not allowed;
    - ``must_refuse``: a reason the command must fail (a bad flag value): success is not allowed.
    """
    if out.hung:
        return Failure("hang", f"{verb}: no answer after {IN_PROCESS_TIMEOUT_S} s")
    if out.signal is not None:
        return Failure("signal", f"{verb}: ended by signal {out.signal}; stderr: {out.stderr[-300:]}")
    if out.exc is not None:
        return Failure("exception", f"{verb}: {type(out.exc).__name__}: {str(out.exc)[:300]}", out.exc)
    if ws is not None:
        marks = list(ws.rglob(EVIL_MARK))
        if marks:
            for m in marks:
                m.unlink()
            return Failure("code-ran", f"{verb}: the module {EVIL}.py beside the diagram was imported")
    text = out.stdout + out.stderr
    if "Traceback (most recent call last)" in text:
        tail = out.stderr.strip().splitlines()[-1:] or [""]
        return Failure("traceback", f"{verb}: a traceback in the output: {tail[0][:300]}")
    if "HDF5-DIAG" in text:
        return Failure("hdf5-diag", f"{verb}: HDF5's error stack in the output")
    status = out.status
    simulation_error = type(out.raised).__name__ == "SimulationError"
    if status == 1:
        if may_run and (simulation_error or out.raised is None and "became non-finite" in out.stderr):
            pass
        elif allow_mismatch and not out.stderr.strip() and "MISMATCH" in out.stdout:
            pass
        elif allow_mismatch and verb == "compare" and out.stderr.strip().splitlines()[-1:] and \
                out.stderr.strip().splitlines()[-1].startswith("blocksim compare: error: "):
            pass
        else:
            raised = type(out.raised).__name__ if out.raised else "no exception"
            return Failure("status", f"{verb}: exit status 1 ({raised}); stderr: {out.stderr.strip()[-300:]}")
    elif status not in (0, 2):
        return Failure("status", f"{verb}: exit status {status}; stderr: {out.stderr.strip()[-300:]}")
    # a "NAME: compiling (why)" line depends on the cache, not on the input: not judged
    lines = [line for line in without_compile_notes(out.stderr).splitlines() if line.strip()]
    if status:
        if not lines and not (status == 1 and "MISMATCH" in out.stdout):
            return Failure("shape", f"{verb}: exit status {status} and nothing on stderr")
        if lines:
            last = lines[-1]
            if not ERROR_LINE.match(last):
                return Failure("shape", f"{verb}: the last line of stderr is not 'WHERE: error: MESSAGE': "
                                        f"{last[:300]!r}")
            if len(last) > MAX_ERROR_LINE:
                return Failure("long", f"{verb}: an error line of {len(last)} characters: {last[:200]!r}...")
            for line in lines[:-1]:
                if not (USAGE_LINE.match(line) or WARNING_LINE.match(line)):
                    return Failure("shape", f"{verb}: stderr has more than the error line: {line[:300]!r}")
    else:
        for line in lines:
            if ": error: " in line:
                return Failure("shape", f"{verb}: exit status 0 with an error line: {line[:300]!r}")
            if "metrics failed:" in line:
                return Failure("metrics-bug", f"{verb}: {line[:300]}")
    if ws is not None and before is not None:
        bad = destroyed(ws, before, may_replace)
        if bad:
            return Failure("destroyed", f"{verb}: a file that existed before the command changed: {', '.join(bad)}")
    if status == 0 and foreign:
        return Failure("foreign-import", f"{verb}: exit status 0 although the diagram names modules outside the "
                                         f"block libraries: {', '.join(sorted(set(foreign)))}")
    if status == 0 and must_refuse:
        return Failure("accepted", f"{verb}: exit status 0 although {must_refuse}")
    return None


def raise_failure(failure: Failure | None, context: str = "") -> None:
    """Raise ``failure`` for a test: its escaped exception itself (so that Hypothesis tells bugs
    apart by where they happen), else an AssertionError raised from a line per kind."""
    if failure is None:
        return
    message = f"[{failure.kind}] {failure.detail}\n{context}"
    if failure.exc is not None:
        if hasattr(failure.exc, "add_note"):
            failure.exc.add_note(message)
        raise failure.exc
    kind = failure.kind
    if kind == "hang":
        raise AssertionError(message)
    if kind == "signal":
        raise AssertionError(message)
    if kind == "code-ran":
        raise AssertionError(message)
    if kind == "traceback":
        raise AssertionError(message)
    if kind == "status":
        raise AssertionError(message)
    if kind == "shape":
        raise AssertionError(message)
    if kind == "destroyed":
        raise AssertionError(message)
    if kind == "foreign-import":
        raise AssertionError(message)
    raise AssertionError(message)


# =================================================================================================
# The catalogue (python tests/fuzzgen.py catalogue [N])
# =================================================================================================

def _catalogue(n: int, cases: Sequence[str] = ()) -> None:   # pragma: no cover - a tool, run by hand
    """Run ``n`` examples of each test of tests/test_fuzz_cli.py without stopping at failures and
    print each distinct failure once with its smallest input (by the length of its repr)."""
    sys.path.insert(0, str(Path(__file__).parent))
    os.environ["HYPOTHESIS_PROFILE"] = "catalogue"
    import test_fuzz_cli as t
    import blocksim
    print(f"# blocksim from {os.path.dirname(blocksim.__file__)}", file=sys.stderr, flush=True)
    for name, case in t.CASES.items():
        if cases and name not in cases:
            continue
        found: dict[str, tuple[str, Failure]] = {}
        t0 = time.perf_counter()
        count = 0
        for example, failure in t.explore(case, n):
            count += 1
            if failure is None:
                continue
            sig = f"{name}: {failure.signature()}"
            rep = repr(example)
            if sig not in found or len(rep) < len(found[sig][0]):
                found[sig] = (rep, failure)
        print(f"# {name}: {count} examples in {time.perf_counter() - t0:.0f} s, {len(found)} distinct failures; "
              f"outcomes: {dict(sorted(t.STATS.items(), key=str))}", file=sys.stderr, flush=True)
        t.STATS.clear()
        for sig, (rep, failure) in sorted(found.items()):
            print(f"## {sig}\n- detail: {failure.detail[:1500]}")
            if failure.exc is not None:
                print(f"- frames: {last_frames(failure.exc, 4)}")
            print(f"- input: {rep[:3000]}\n", flush=True)


if __name__ == "__main__":   # pragma: no cover
    if len(sys.argv) >= 2 and sys.argv[1] == "catalogue":
        _catalogue(int(sys.argv[2]) if len(sys.argv) > 2 else 200, sys.argv[3:])
    else:
        print(__doc__)
