"""Shared pieces of the source generators: names, literals, line wrapping, the header.

Everything here is deterministic: the same spec text always yields the same bytes.
"""

from __future__ import annotations

import ast
import builtins
import keyword
import math
import re
import textwrap
from collections.abc import Iterable, Mapping
from pathlib import Path

from pss_spec.expr import Expr, Name, Type, walk
from pss_spec.model import Spec
from pss_spec.quoting import one_line, py_doc, py_str

__all__ = [
    "GENERATOR_VERSION",
    "LINE_LENGTH",
    "GeneratedCodeError",
    "Names",
    "Writer",
    "audit_module",
    "display_path",
    "docstring",
    "free_names",
    "literal",
    "py_str",
    "py_type",
]

GENERATOR_VERSION = "0.1.0"
LINE_LENGTH = 100

#: Names the generated code defines, imports, binds locally or reads as attributes of ``self``,
#: plus every Python builtin: a spec name equal to one of them is renamed (``name_``), so it never
#: shadows them. tests/pss_codegen/test_injection.py checks that every identifier a generated
#: module uses and no spec name produced is listed here.
_RESERVED = set(dir(builtins)) | {
    "MappingProxyType", "Mapping", "ThreadPoolExecutor", "pairwise", "os", "copysign", "isnan",
    "concurrent", "collections", "itertools", "types", "typing", "numpy", "__future__", "MODE_DTYPE", "args",
    "InputShapeError",
    "np", "math", "sqrt", "sin", "cos", "radians", "isfinite", "nan", "inf", "abs", "min", "max",
    "self", "inputs", "arrays", "mask", "snapshot", "mode", "n", "Any", "Shield",
    "BatchShield", "InputNameError", "INPUTS", "OUTPUTS", "PARAMETERS", "MODES", "VARIABLES",
    "COMMANDS", "SPEC_NAME", "SPEC_VERSION", "SPEC_SHA256", "SPEC_FILE", "GENERATOR", "TICK_S",
    "failsafe_command", "annotations", "float", "int", "bool", "len", "dict", "tuple", "isinstance",
    "print", "type", "object", "str", "range", "super", "property", "staticmethod", "bytes",
    "reset", "step", "restore", "ok", "bad", "failsafe", "copy", "json", "re",
}


class GeneratedCodeError(RuntimeError):
    """The generator's self-check rejected its own output (a bug, or text that escaped quoting)."""


class Names:
    """Python identifiers for spec names: the spec's own name unless it would clash."""

    def __init__(self, spec: Spec) -> None:
        self.map: dict[str, str] = {}
        taken: set[str] = set(_RESERVED)
        every = [p.name for p in spec.parameters] + [i.name for i in spec.inputs]
        every += [d.name for d in spec.derived] + [v.name for v in spec.variables]
        every += [g.name for g in spec.guards] + [o.name for o in spec.outputs]
        for name in every:
            if name in self.map:  # a command channel shares its input's name
                continue
            py = name
            if keyword.iskeyword(py) or keyword.issoftkeyword(py) or py in taken or py.startswith("_"):
                py = "s_" + name.lstrip("_") if name.startswith("_") else name + "_"
                while py in taken:
                    py += "_"
            taken.add(py)
            self.map[name] = py

    def __getitem__(self, name: str) -> str:
        return self.map[name]


def literal(value: object) -> str:
    """Python source for a constant (bool, int, float incl. inf/nan, mode name)."""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, int):
        return repr(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return py_str(value)
    raise TypeError(f"no literal for {value!r}")  # pragma: no cover


def py_type(ty: Type | None) -> str:
    if ty is None:  # pragma: no cover - resolved specs type every node
        return "Any"
    return {"real": "float", "int": "int", "bool": "bool", "mode": "str"}[ty.base]


def free_names(exprs: list[Expr], spec: Spec,
               kinds: tuple[str, ...] = ("input", "derived", "var", "channel")) -> list[str]:
    """Names of the given kinds an expression reads, guards followed transitively, in first-use order."""
    out: list[str] = []
    seen_guards: set[str] = set()
    stack = list(reversed(exprs))
    while stack:
        e = stack.pop()
        for n in walk(e):
            if isinstance(n, Name):
                if n.kind == "guard":
                    if n.name not in seen_guards:
                        seen_guards.add(n.name)
                        stack.append(spec.guard_by_name[n.name].expr)
                elif n.kind in kinds and n.name not in out:
                    out.append(n.name)
    return out


def display_path(file: str) -> str:
    """A deterministic spec path for headers: relative to the project root or cwd, else the name."""
    if file.startswith("<"):
        return file
    p = Path(file).resolve()
    import pss_spec

    for root in (Path(pss_spec.__file__).resolve().parents[1], Path.cwd().resolve()):
        try:
            return p.relative_to(root).as_posix()
        except ValueError:
            continue
    return p.name


def clean(text: str) -> str:
    """One line of printable prose for a comment (:func:`pss_spec.quoting.one_line`)."""
    return one_line(text)


def doc_text(text: str) -> str:
    """Prose for inside a docstring (:func:`pss_spec.quoting.py_doc`)."""
    return py_doc(text)


def docstring(text: str, indent: str) -> list[str]:
    """A triple-quoted docstring, wrapped, with quotes and backslashes escaped."""
    text = doc_text(text) or "(no description)"
    width = LINE_LENGTH - len(indent) - 6
    lines = textwrap.wrap(text, width) or [""]
    if len(lines) == 1:
        return [f'{indent}"""{lines[0]}"""']
    return [f'{indent}"""{lines[0]}', *(f"{indent}{ln}" for ln in lines[1:]), f'{indent}"""']


class Writer:
    """Collects source lines; wraps over-long code lines inside parentheses."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def __call__(self, line: str = "", indent: int = 0, at: str = "") -> None:
        pad = "    " * indent
        if not line:
            self.lines.append("")
            return
        if at:
            if len(pad + line) + 2 + len(at) <= LINE_LENGTH:
                self.lines.append(f"{pad}{line}  {at}")
                return
            self.lines.append(pad + at)
        full = pad + line
        if len(full) <= LINE_LENGTH or line.lstrip().startswith("#"):
            if line.lstrip().startswith("#") and len(full) > LINE_LENGTH:
                self.comment(line.lstrip()[1:].strip(), indent)
                return
            self.lines.append(full)
            return
        self.lines.extend(_wrap_code(pad, line))

    def comment(self, text: str, indent: int = 0) -> None:
        pad = "    " * indent
        for ln in textwrap.wrap(clean(text), LINE_LENGTH - len(pad) - 2) or [""]:
            self.lines.append(f"{pad}# {ln}")

    def section(self, title: str) -> None:
        self.lines.append(f"# ---- {title} ".ljust(LINE_LENGTH, "-"))

    def seq(self, head: str, items: list[str], indent: int = 0, brackets: str = "()") -> None:
        """``head(items)``: on one line when it fits, else one item per line."""
        pad = "    " * indent
        o, c = brackets[0], brackets[1]
        inner = ", ".join(items) + ("," if len(items) == 1 and brackets == "()" else "")
        one = f"{pad}{head}{o}{inner}{c}"
        if len(one) <= LINE_LENGTH:
            self.lines.append(one)
            return
        self.lines.append(f"{pad}{head}{o}")
        for it in items:
            self.lines.append(f"{pad}    {it},")
        self.lines.append(f"{pad}{c}")

    def blank(self, count: int = 1) -> None:
        while self.lines and self.lines[-1] == "":
            self.lines.pop()
        self.lines.extend([""] * count)

    def text(self) -> str:
        while self.lines and self.lines[-1] == "":
            self.lines.pop()
        return "\n".join(self.lines) + "\n"


def _wrap_code(pad: str, line: str) -> list[str]:
    """Break ``head = expr`` / ``if expr:`` / ``return expr`` across lines inside parentheses.

    Generated expressions contain no string literals with spaces, so any space is a token
    boundary and a line break inside parentheses is always legal Python.
    """
    if re.search(r'"[^"]* [^"]*"', line):  # a literal holding a space: breaking there would change it
        return [pad + line]
    trailer = ""
    for head in ("if ", "elif ", "return ", "while "):
        if line.startswith(head):
            body = line[len(head):]
            if body.endswith(":"):
                body, trailer = body[:-1], ":"
            break
    else:
        if " = " in line:
            head, body = line.split(" = ", 1)
            head += " = "
        else:  # pragma: no cover - every long generated line has one of the shapes above
            return [pad + line]
    inner = pad + "    "
    out = [f"{pad}{head}("]
    cur = ""
    for word in body.split(" "):
        cand = f"{cur} {word}" if cur else word
        if cur and len(inner) + len(cand) > LINE_LENGTH:
            out.append(inner + cur)
            cur = word
        else:
            cur = cand
    out.append(inner + cur)
    out.append(f"{pad}){trailer}")
    return out


def provenance(w: Writer, spec: Spec, path: str, title: str) -> None:
    """The opening of a generated module's docstring: what it is, where it comes from (spec
    path and sha256, generator version; no timestamp) and the spec's description."""
    w('"""' + doc_text(f"{title} of the PSS spec '{spec.name}' {spec.version}."))
    w()
    w("generated: edit the spec, not this file")
    w(f"source:    {doc_text(path)}")
    w(f"sha256:    {spec.sha256}")
    w(f"generator: pss_codegen {GENERATOR_VERSION}")
    w()
    desc = doc_text(spec.description.replace("\\", "/").replace('"', "'"))
    if desc:
        w.lines.extend(textwrap.wrap(desc, LINE_LENGTH - 4))
        w()


def module_constants(w: Writer, spec: Spec, path: str) -> None:
    """SPEC_NAME .. GENERATOR: the provenance of a generated module as constants."""
    # spec text as literals, never wrapped (a line break inside a literal would change it)
    w.lines.append(f"SPEC_NAME = {py_str(spec.name)}")
    w.lines.append(f"SPEC_VERSION = {py_str(spec.version)}")
    w.lines.append(f"SPEC_FILE = {py_str(path)}")
    w(f'SPEC_SHA256 = "{spec.sha256}"')
    w(f'GENERATOR = "pss_codegen {GENERATOR_VERSION}"')


def parameters_and_names(w: Writer, spec: Spec, names: Names, base: str) -> None:
    """The parameters as named constants (units in comments, spec line), then the INPUTS,
    OUTPUTS, COMMANDS, MODES and VARIABLES tuples shared by both runtimes."""
    w.blank()
    w.section("parameters")
    for p in spec.parameters:
        unit = "" if p.unit.dimensionless else f" [{p.unit}]"
        w.comment(f"{p.description}{unit} ({base}:{p.loc.line})")
        w(f"{names[p.name]} = {literal(p.value)}" + (f"  # {p.unit}" if unit else ""))
    w.blank()
    w.seq("INPUTS: tuple[str, ...] = ", [literal(i.name) for i in spec.inputs])
    w.seq("OUTPUTS: tuple[str, ...] = ", [literal(o) for o in [*spec.commands, "mode", "failsafe"]])
    w.seq("COMMANDS: tuple[str, ...] = ", [literal(c) for c in spec.commands])
    w.seq("MODES: tuple[str, ...] = ", [literal(m) for m in spec.modes])
    w.seq("VARIABLES: tuple[str, ...] = ", [literal(v.name) for v in spec.variables])


#: Modules a generated runtime may import (the scalar one: the standard library only).
_ALLOWED_IMPORTS = frozenset({"__future__", "collections.abc", "concurrent.futures", "itertools", "math",
                              "numpy", "os", "types", "typing"})


def _bound(stmt: ast.stmt) -> list[str]:
    if isinstance(stmt, ast.Assign):
        return [t.id for t in stmt.targets if isinstance(t, ast.Name)]
    if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
        return [stmt.target.id]
    if isinstance(stmt, (ast.FunctionDef, ast.ClassDef)):
        return [stmt.name]
    if isinstance(stmt, (ast.Import, ast.ImportFrom)):
        return [(a.asname or a.name).split(".")[0] for a in stmt.names]
    return []


def _is_doc(stmt: ast.stmt) -> bool:
    return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str)


def _check_body(body: Iterable[ast.stmt], where: str, allowed: tuple[type, ...]) -> list[str]:
    names: list[str] = []
    for k, stmt in enumerate(body):
        if k == 0 and _is_doc(stmt):
            continue
        if not isinstance(stmt, allowed):
            raise GeneratedCodeError(f"{where}: unexpected {type(stmt).__name__} statement on line {stmt.lineno}")
        if isinstance(stmt, ast.Assign) and not all(isinstance(t, ast.Name) for t in stmt.targets):
            raise GeneratedCodeError(f"{where}: assignment to a non-name on line {stmt.lineno}")
        if isinstance(stmt, ast.ImportFrom) and stmt.module not in _ALLOWED_IMPORTS:
            raise GeneratedCodeError(f"{where}: import from {stmt.module!r} on line {stmt.lineno}")
        if isinstance(stmt, ast.Import) and any(a.name not in _ALLOWED_IMPORTS for a in stmt.names):
            raise GeneratedCodeError(f"{where}: import on line {stmt.lineno}")
        names.extend(_bound(stmt))
    return names


def audit_module(source: str, constants: Mapping[str, str], spec_names: Iterable[str]) -> None:
    """The generator's check of its own output, before anyone imports it.

    The source must parse; the module is a docstring followed only by imports of the allowed
    modules, assignments to plain names, functions and classes (class bodies: a docstring,
    assignments and methods); no module-level name is bound twice (a spec name never shadows an
    import or a helper); each name in ``constants`` (``SPEC_NAME``...) is bound to exactly that
    string; and every module-level name is either one the generator writes itself (reserved) or
    the Python name of a spec element. Text that escaped its quoting would add or change a
    statement and is reported here as :class:`GeneratedCodeError`."""
    try:
        tree = ast.parse(source)
    except SyntaxError as exc:
        raise GeneratedCodeError(f"generated source does not parse: {exc}") from None
    if not tree.body or not _is_doc(tree.body[0]):
        raise GeneratedCodeError("generated module does not start with its docstring")
    top = _check_body(tree.body, "module", (ast.ImportFrom, ast.Import, ast.Assign, ast.AnnAssign,
                                            ast.FunctionDef, ast.ClassDef))
    dup = sorted({n for n in top if top.count(n) > 1})
    if dup:
        raise GeneratedCodeError(f"module-level names bound twice: {', '.join(dup)}")
    known = set(_RESERVED) | set(spec_names)
    stray = sorted(set(top) - known - {"__all__"} - {n for n in top if n.startswith("_")})
    if stray:
        raise GeneratedCodeError(f"unexpected module-level names: {', '.join(stray)}")
    for stmt in tree.body:
        if isinstance(stmt, ast.ClassDef):
            _check_body(stmt.body, f"class {stmt.name}", (ast.Assign, ast.AnnAssign, ast.FunctionDef))
    values = {t.id: s.value for s in tree.body if isinstance(s, ast.Assign) for t in s.targets
              if isinstance(t, ast.Name)}
    for name, want in constants.items():
        got = values.get(name)
        if not (isinstance(got, ast.Constant) and got.value == want):
            raise GeneratedCodeError(f"{name} is not the string {want!r} in the generated source")
