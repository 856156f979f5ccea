"""Safe YAML -> a tree of :class:`YNode` with source marks. Nothing is constructed but
strings, numbers, bools, nulls, lists and string-keyed maps.

PyYAML composes the node graph (C parser when available, safe resolver); this module walks
it iteratively with limits, so that no YAML tag constructs an object, duplicate keys are
errors, alias expansion is bounded, and deep nesting is refused before any recursion. An
explicitly tagged scalar must be valid for its tag (``!!bool banana`` is an error, not false),
and a number is bounded as text before it is converted (:mod:`pss_spec.limits`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import yaml

from .errors import Diagnostic, SpecLimitError, SpecSyntaxError
from .limits import MAX_FILE_BYTES, MAX_NUMBER_CHARS, MAX_YAML_DEPTH, MAX_YAML_NODES
from .parser import check_number_text

__all__ = ["MAX_DEPTH", "MAX_FILE_BYTES", "MAX_NODES", "YNode", "parse_yaml"]

MAX_DEPTH = MAX_YAML_DEPTH  # the names this module always had (values: pss_spec.limits)
MAX_NODES = MAX_YAML_NODES

# What a scalar of each tag may be written as (YAML 1.1, ASCII digits only). An implicitly
# resolved scalar always matches; an explicitly tagged one (``!!bool banana``) must too.
_BOOL_TEXT = {"yes", "Yes", "YES", "no", "No", "NO", "true", "True", "TRUE", "false", "False", "FALSE",
              "on", "On", "ON", "off", "Off", "OFF"}
_NULL_TEXT = {"", "~", "null", "Null", "NULL"}
_INT_RE = re.compile(r"[-+]?(?:0[xX][0-9a-fA-F_]+|0[oObB][0-9_]+|[0-9][0-9_]*(?::[0-5]?[0-9])*)")
_FLOAT_RE = re.compile(
    r"[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)"
)

_SCALAR_TAGS = {
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:null",
}
_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"

try:  # pragma: no cover - depends on the PyYAML build
    _Loader: Any = yaml.CSafeLoader
except AttributeError:  # pragma: no cover
    _Loader = yaml.SafeLoader


@dataclass(frozen=True)
class YNode:
    """A YAML value with its 1-based position. ``value``: dict[str, YNode], list[YNode] or a
    scalar (str, int, float, bool, None). ``quoted`` is True for quoted scalars."""

    value: Any
    line: int
    col: int
    quoted: bool = False
    style: str = ""  # the scalar style: '', "'", '"', '|' or '>'
    key_pos: dict[str, tuple[int, int]] | None = None  # for maps: each key's own position
    end: tuple[int, int] | None = None  # for scalars: 1-based line/col just past the scalar

    def get(self, key: str) -> YNode | None:
        return self.value.get(key) if isinstance(self.value, dict) else None


def _depth_check(text: str, file: str) -> None:
    """Refuse nesting deeper than MAX_DEPTH using the (iterative) scanner only."""
    depth = 0
    starts = (
        yaml.BlockMappingStartToken,
        yaml.BlockSequenceStartToken,
        yaml.FlowMappingStartToken,
        yaml.FlowSequenceStartToken,
    )
    ends = (yaml.BlockEndToken, yaml.FlowMappingEndToken, yaml.FlowSequenceEndToken)
    for tok in yaml.scan(text, Loader=_Loader):
        if isinstance(tok, starts):
            depth += 1
            if depth > MAX_DEPTH:
                m = tok.start_mark
                raise SpecLimitError(
                    [
                        Diagnostic(
                            file, m.line + 1, m.column + 1, "limit", f"YAML nested deeper than {MAX_DEPTH} levels"
                        )
                    ],
                    text,
                )
        elif isinstance(tok, ends):
            depth -= 1


def _scalar(node: yaml.ScalarNode, file: str, text: str) -> Any:
    tag = node.tag
    v = node.value
    if tag == "tag:yaml.org,2002:str":
        return v

    def bad(what: str) -> SpecSyntaxError:
        m = node.start_mark
        shown = v if len(v) <= 24 else v[:21] + "..."
        return SpecSyntaxError(
            [Diagnostic(file, m.line + 1, m.column + 1, "yaml-tag", f"{shown!r} is not a valid YAML {what}")], text
        )

    if tag == "tag:yaml.org,2002:null":
        if v not in _NULL_TEXT:
            raise bad("null (~, null)")
        return None
    if tag == "tag:yaml.org,2002:bool":
        if v not in _BOOL_TEXT:
            raise bad("bool (true/false, yes/no, on/off)")
        return v.lower() in ("true", "yes", "on")
    if len(v) > MAX_NUMBER_CHARS:  # bounded before any conversion (int(), float())
        m = node.start_mark
        raise SpecLimitError(
            [Diagnostic(file, m.line + 1, m.column + 1, "limit", f"number longer than {MAX_NUMBER_CHARS} characters")],
            text,
        )
    if tag == "tag:yaml.org,2002:int":
        if not _INT_RE.fullmatch(v):
            raise bad("integer")
        s = v.replace("_", "")
        try:
            if s.lower().startswith(("0x", "-0x", "+0x")):
                return int(s, 16)
            if s.lower().startswith(("0o", "-0o", "+0o")):
                return int(s, 8)
            if ":" in s:  # YAML 1.1 sexagesimal: refuse, it is never intended in a spec
                raise ValueError
            return int(s)
        except ValueError:
            m = node.start_mark
            raise SpecSyntaxError(
                [Diagnostic(file, m.line + 1, m.column + 1, "yaml", f"unreadable integer {v!r}")], text
            ) from None
    # float
    if not _FLOAT_RE.fullmatch(v):
        raise bad("number")
    s = v.replace("_", "").lower()
    if s in (".inf", "+.inf"):
        return float("inf")
    if s == "-.inf":
        return float("-inf")
    if s == ".nan":
        return float("nan")
    problem = check_number_text(s)
    if problem:
        m = node.start_mark
        raise SpecLimitError([Diagnostic(file, m.line + 1, m.column + 1, "limit", problem)], text)
    try:
        if ":" in s:
            raise ValueError
        return float(s)
    except ValueError:
        m = node.start_mark
        raise SpecSyntaxError(
            [Diagnostic(file, m.line + 1, m.column + 1, "yaml", f"unreadable number {v!r}")], text
        ) from None


def _yaml_diagnostic(exc: yaml.MarkedYAMLError, file: str) -> Diagnostic:
    """Where the mistake is. For an unclosed flow collection (``{``/``[`` without its closing
    bracket) PyYAML notices only where the text stops fitting — possibly many lines later — so
    the diagnostic points at the opening bracket (the context mark), with a hint naming the line
    where the parser gave up; other errors point at the problem mark."""
    pm, cm = exc.problem_mark, exc.context_mark
    msg = " ".join(x for x in (exc.context, exc.problem) if x) or "malformed YAML"
    if cm is not None and pm is not None and "flow" in (exc.context or "") and pm.line > cm.line:
        opener = {"mapping": "{", "sequence": "["}.get((exc.context or "").split()[-1], "bracket")
        closer = {"{": "}", "[": "]"}.get(opener, "bracket")
        return Diagnostic(file, cm.line + 1, cm.column + 1, "yaml",
                          f"this '{opener}' is not closed: {msg}",
                          hint=f"add the missing '{closer}' on this line; the parser stopped at line {pm.line + 1}, "
                          f"column {pm.column + 1}")
    m = pm or cm
    line, col = (m.line + 1, m.column + 1) if m is not None else (1, 1)
    return Diagnostic(file, line, col, "yaml", msg)


def parse_yaml(text: str, file: str) -> YNode:
    """Parse spec text safely. Raises only :class:`SpecError` subclasses."""
    if len(text.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        raise SpecLimitError([Diagnostic(file, 1, 1, "limit", f"spec larger than {MAX_FILE_BYTES} bytes")])
    try:
        _depth_check(text, file)
        root = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        raise SpecSyntaxError([_yaml_diagnostic(exc, file)], text) from None
    except yaml.YAMLError as exc:
        raise SpecSyntaxError(
            [Diagnostic(file, 1, 1, "yaml", str(exc).splitlines()[0] if str(exc) else "malformed YAML")], text
        ) from None
    except (UnicodeError, ValueError) as exc:
        raise SpecSyntaxError([Diagnostic(file, 1, 1, "yaml", f"unreadable text: {exc}")], text) from None
    if root is None:
        raise SpecSyntaxError([Diagnostic(file, 1, 1, "empty", "the spec is empty")], text)
    return _convert(root, file, text)


def _convert(root: yaml.Node, file: str, text: str) -> YNode:
    """Iterative walk with node budget and depth bound (covers alias bombs and cycles)."""
    count = 0

    def diag(node: yaml.Node, code: str, msg: str) -> Diagnostic:
        m = node.start_mark
        return Diagnostic(file, m.line + 1, m.column + 1, code, msg)

    # Build bottom-up with an explicit stack: (node, depth, parent_container, key)
    result: dict[str, YNode] = {}
    stack: list[tuple[yaml.Node, int, Any, Any]] = [(root, 0, result, "root")]
    while stack:
        node, depth, parent, key = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise SpecLimitError([diag(node, "limit", f"more than {MAX_NODES} YAML nodes (alias expansion?)")], text)
        if depth > MAX_DEPTH:
            raise SpecLimitError(
                [diag(node, "limit", f"YAML nested deeper than {MAX_DEPTH} levels (recursive alias?)")], text
            )
        m = node.start_mark
        line, col = m.line + 1, m.column + 1
        if isinstance(node, yaml.ScalarNode):
            if node.tag not in _SCALAR_TAGS:
                raise SpecSyntaxError([diag(node, "yaml-tag", f"YAML tag {node.tag!r} is not allowed in a spec")], text)
            e = node.end_mark
            value = _scalar(node, file, text)
            yn = YNode(value, line, col, node.style in ("'", '"'), node.style or "", end=(e.line + 1, e.column + 1))
        elif isinstance(node, yaml.SequenceNode):
            if node.tag != _SEQ_TAG:
                raise SpecSyntaxError([diag(node, "yaml-tag", f"YAML tag {node.tag!r} is not allowed in a spec")], text)
            items: list[Any] = [None] * len(node.value)
            yn = YNode(items, line, col)
            for i in range(len(node.value) - 1, -1, -1):
                stack.append((node.value[i], depth + 1, items, i))
        elif isinstance(node, yaml.MappingNode):
            if node.tag != _MAP_TAG:
                raise SpecSyntaxError([diag(node, "yaml-tag", f"YAML tag {node.tag!r} is not allowed in a spec")], text)
            mapping: dict[str, Any] = {}
            key_pos: dict[str, tuple[int, int]] = {}
            yn = YNode(mapping, line, col, key_pos=key_pos)
            seen: dict[str, int] = {}
            pending = []
            for knode, vnode in node.value:
                if not isinstance(knode, yaml.ScalarNode) or knode.tag == "tag:yaml.org,2002:merge":
                    raise SpecSyntaxError(
                        [diag(knode, "yaml-key", "keys must be plain names (no merge keys, lists or maps as keys)")],
                        text,
                    )
                if knode.tag not in _SCALAR_TAGS:
                    raise SpecSyntaxError(
                        [diag(knode, "yaml-tag", f"YAML tag {knode.tag!r} is not allowed in a spec")], text
                    )
                k = knode.value if knode.tag == "tag:yaml.org,2002:str" else str(_scalar(knode, file, text))
                if k in seen:
                    raise SpecSyntaxError(
                        [diag(knode, "duplicate-key", f"duplicate key '{k}' (first at line {seen[k]})")], text
                    )
                seen[k] = knode.start_mark.line + 1
                key_pos[k] = (knode.start_mark.line + 1, knode.start_mark.column + 1)
                mapping[k] = None
                pending.append((vnode, k))
            for vnode, k in reversed(pending):
                stack.append((vnode, depth + 1, mapping, k))
        else:  # pragma: no cover
            raise SpecSyntaxError([diag(node, "yaml", "unsupported YAML node")], text)
        parent[key] = yn
    return result["root"]
