"""``pss-check robustness``: over which sub-range of each parameter does every verdict hold?

``pss-check robustness [SPEC] [--params NAME ...] [--format text|json] [--png FILE]
[--max-states N] [--timeout-ms MS] [--method auto|bisection] [--tol FRACTION] [--samples K] [--quiet]``.

For each numeric parameter with a declared admissible ``range:`` (all other parameters fixed at
their calibrated values) the tool looks for the sub-range around the calibrated value over which
**every** property keeps the verdict it has at the calibrated spec (the verdicts of
:func:`pss_check.check.run_check`, same ``--max-states`` default as ``pss-check``). Each variant
spec is made with :func:`pss_spec.with_parameters` (``{"T_stop": "30 ticks"}``).

**Exact (z3)**, for a real parameter that enters only affinely in comparisons that read no
discrete state (:func:`pss_check.breakpoints.linear_problems`, a visitor on the typed AST):
:func:`pss_check.breakpoints.breakpoints` cuts the range into pieces on which the set of
feasible input classes is constant, with exact rational ends; the verdicts are constant on a
piece, so the checker runs once per piece, walking outward from the calibrated piece (at the
piece's inner end when it contains it, else just inside it, ``INSIDE`` of the range width), until
a piece differs; the last agreeing piece is then confirmed just inside its outer end. The bound
is that end, exact (``exact`` "p/q", ``closed``: whether the end itself keeps every verdict),
tag ``exact (z3)``. A confirmation that contradicts the pieces makes that side fall back to
bisection (with a ``note``).

**Otherwise** (non-linear, mixed with the state, ``--method bisection``), per side (calibrated
value -> low end, calibrated value -> high end of the range):

1. sample ``--samples`` evenly spaced interior points between the calibrated value and the range
   end, then the range end itself, from the calibrated value outward, and stop at the first
   point whose verdicts differ;
2. no point differs: the bound is the range end, tagged ``range-end`` (constancy *between* the
   sample points is not proved: a verdict that flips and flips back between two samples is not
   seen);
3. otherwise bisect between the last agreeing point and the first differing one: real
   parameters to a tolerance of ``--tol`` times the width of the declared range (tag
   ``approximate (bisection to tolerance T UNIT)``), integer (tick) parameters until the two
   points are adjacent integers (tag ``exact (integer)``: the reported bound agrees with the
   calibrated verdicts and bound +- 1 does not).

The reported bisection bound is always a value that was checked and agrees; the first property
that differs beyond it (spec order) and its verdict there are reported with it (for exact
bounds: at the checked point of the first differing piece).

Exit codes: 0 success; 2 bad usage or invalid spec; 4 internal error.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from pss_spec import DEFAULT_SPEC, SpecError, load, with_parameters
from pss_spec.clitools import OneLineParser, UsageError, at_least, check_output_file, cli_main, exit_codes_epilog
from pss_spec.model import Parameter, Spec

from . import limits
from .breakpoints import Breakpoints, NotExact, Piece, breakpoints, exact_value
from .check import run_check

__all__ = ["Bound", "ParamResult", "Report", "analyse", "fraction_text", "main", "render_json", "render_text",
           "value_text"]

PNG_SUFFIXES = (".png", ".svg", ".pdf")
#: verdicts of a spec: property id -> verdict, in spec order
Verdicts = dict[str, str]


@dataclass
class Bound:
    """One side of a parameter's robust sub-range."""

    #: exact (z3): the end of the sub-range (``exact`` as "p/q"; ``closed``: the end itself keeps
    #: every verdict); otherwise the farthest checked value that keeps every calibrated verdict
    value: float | int
    tag: str  # exact (z3) | range-end | exact (integer) | approximate (bisection to tolerance T)
    beyond: float | int | None = None  # the nearest checked value beyond it that changes a verdict
    flips: list[dict[str, str]] = field(default_factory=list)  # [{property, from, to}] at ``beyond``
    exact: str | None = None  # exact (z3) only: the end as an exact rational "p/q"
    closed: bool | None = None  # exact (z3) only: whether the end belongs to the sub-range
    note: str = ""  # why this side fell back to bisection, when it did


@dataclass
class ParamResult:
    name: str
    unit: str
    integer: bool
    calibrated: float | int
    range: tuple[float, float]
    low: Bound
    high: Bound
    checks: int = 0
    seconds: float = 0.0
    #: z3 (exact breakpoints) | bisection | integer
    method: str = "bisection"
    #: why the exact method does not apply (bisection), or "" (z3, integer)
    why: str = ""
    #: z3 only: the candidate breakpoints strictly inside the declared range, "p/q", ascending
    breakpoints: list[str] = field(default_factory=list)
    #: z3 only: the range cut into pieces of constant feasible input classes, e.g. "(0, 9/250]"
    pieces: list[str] = field(default_factory=list)
    z3_seconds: float = 0.0


@dataclass
class Report:
    spec: str
    file: str
    max_states: int
    tol: float
    samples: int
    calibrated_verdicts: Verdicts
    parameters: list[ParamResult]
    skipped: dict[str, str]
    checker_runs: int = 0
    seconds: float = 0.0
    method: str = "auto"


def value_text(p: Parameter, value: float | int) -> str:
    """The text :func:`pss_spec.with_parameters` takes for ``value`` in ``p``'s declared unit."""
    num = str(int(value)) if p.type.base == "int" else repr(float(value))
    return num if p.unit.dimensionless else f"{num} {p.unit}"


def eligible(p: Parameter) -> str | None:
    """Why ``p`` cannot be analysed (None when it can)."""
    if p.type.base == "bool":
        return "a bool parameter"
    if p.range is None:
        return "no declared range:"
    lo, hi = p.range
    if not lo <= float(p.value) <= hi:
        return f"its calibrated value {p.value:g} lies outside its range [{lo:g}, {hi:g}]"
    return None


def _verdicts(spec: Spec, max_states: int, timeout_ms: int) -> Verdicts:
    return {v.prop.id: v.verdict for v in run_check(spec, max_states=max_states, timeout_ms=timeout_ms).verdicts}


def _flips(base: Verdicts, got: Verdicts) -> list[dict[str, str]]:
    out = [{"property": k, "from": v, "to": got.get(k, "missing")} for k, v in base.items() if got.get(k) != v]
    out += [{"property": k, "from": "missing", "to": v} for k, v in got.items() if k not in base]
    return out


def _side(p: Parameter, end: float, evaluate: Callable[[float | int], Verdicts], base: Verdicts,
          tol: float, samples: int) -> Bound:
    integer = p.type.base == "int"
    cal: float | int = int(p.value) if integer else float(p.value)
    end_v: float | int = (math.floor(end) if end >= cal else math.ceil(end)) if integer else float(end)
    if end_v == cal:
        return Bound(cal, "range-end")
    pts: list[float | int] = []
    for k in range(1, samples + 1):
        x = cal + (end_v - cal) * k / (samples + 1)
        pts.append(round(x) if integer else x)
    pts.append(end_v)
    good: float | int = cal
    bad: float | int | None = None
    for x in dict.fromkeys(pts):  # dedupe, keep order
        if x == cal:
            continue
        if evaluate(x) == base:
            good = x
        else:
            bad = x
            break
    if bad is None:
        return Bound(good, "range-end")
    while (abs(bad - good) > 1) if integer else (abs(bad - good) > tol):
        mid: float | int = (good + bad) // 2 if integer else (good + bad) / 2
        if integer and mid == good:  # floor division toward -inf on the low side
            mid = good - 1 if bad < good else good + 1
        if mid in (good, bad):  # float resolution reached
            break
        if evaluate(mid) == base:
            good = mid
        else:
            bad = mid
    u = "" if p.unit.dimensionless else f" {p.unit}"
    tag = "exact (integer)" if integer else f"approximate (bisection to tolerance {tol:g}{u})"
    return Bound(good, tag, bad, _flips(base, evaluate(bad)))


def fraction_text(f: Fraction) -> str:
    """An exact rational as "p/q" (also for integers: "30/1")."""
    return f"{f.numerator}/{f.denominator}"


#: how far "just inside" a piece a check is made, as a fraction of the declared range width
INSIDE = Fraction(1, 10**6)


def _inner(pc: Piece, up: bool, step: Fraction) -> Fraction:
    """The point of ``pc`` checked on entering it walking up (from its low end) or down: the end
    itself when the piece contains it, else just inside."""
    d = min(step, (pc.hi - pc.lo) / 2)
    if up:
        return pc.lo if pc.lo_closed else pc.lo + d
    return pc.hi if pc.hi_closed else pc.hi - d


def _exact_side(bp: Breakpoints, i0: int, up: bool, evaluate: Callable[[float | int], Verdicts], base: Verdicts,
                step: Fraction) -> Bound | None:
    """Walk the pieces outward from the calibrated one (``i0``), checking one point of each (on
    entering it), until one differs; then confirm the last agreeing piece just inside its outer
    end. None when a confirmation contradicts the pieces (the caller bisects instead)."""
    pieces = bp.pieces
    order = range(i0 + 1, len(pieces)) if up else range(i0 - 1, -1, -1)
    last = i0
    bad: tuple[Fraction, Verdicts] | None = None
    for j in order:
        q = _inner(pieces[j], up, step)
        got = evaluate(float(q))
        if got != base:
            bad = (q, got)
            break
        last = j
    a = pieces[last]
    confirm = _inner(a, not up, step)
    if evaluate(float(confirm)) != base:
        return None
    end, closed = (a.hi, a.hi_closed) if up else (a.lo, a.lo_closed)
    if bad is None:
        return Bound(float(end), "exact (z3)", exact=fraction_text(end), closed=closed)
    return Bound(float(end), "exact (z3)", float(bad[0]), _flips(base, bad[1]), fraction_text(end), closed)


def _choose(spec: Spec, names: Sequence[str] | None) -> tuple[list[Parameter], dict[str, str]]:
    """The parameters to analyse, and the ineligible ones skipped with their reason (names given:
    an unknown or ineligible name is a UsageError)."""
    by_name = spec.param_by_name
    skipped: dict[str, str] = {}
    chosen: list[Parameter] = []
    if names:
        for n in dict.fromkeys(names):
            if n not in by_name:
                raise UsageError(f"spec '{spec.name}' has no parameter '{n}' (it has: {', '.join(by_name)})")
            why = eligible(by_name[n])
            if why:
                raise UsageError(f"parameter '{n}' cannot be analysed: {why}")
            chosen.append(by_name[n])
    else:
        for p in spec.parameters:
            why = eligible(p)
            if why:
                skipped[p.name] = why
            else:
                chosen.append(p)
    return chosen, skipped


class _Runs:
    """Checker runs, counted and shown on the progress bar."""

    def __init__(self, max_states: int, timeout_ms: int, bar: Any) -> None:
        self.max_states, self.timeout_ms, self.bar, self.count = max_states, timeout_ms, bar, 0

    def __call__(self, s: Spec) -> Verdicts:
        self.count += 1
        v = _verdicts(s, self.max_states, self.timeout_ms)
        self.bar.update(1)
        return v

    def evaluator(self, spec: Spec, p: Parameter, cache: dict[float | int, Verdicts]) -> Any:
        """The verdicts of ``spec`` with ``p`` set to a value, cached per value."""
        def evaluate(x: float | int) -> Verdicts:
            if x not in cache:
                try:
                    variant = with_parameters(spec, {p.name: value_text(p, x)}, origin="<robustness>")
                except SpecError as exc:  # e.g. a value the spec language rejects at this point
                    cache[x] = {"<spec>": f"invalid ({exc.first.message})"}
                else:
                    cache[x] = self(variant)
            return cache[x]
        return evaluate


def _analyse_param(spec: Spec, p: Parameter, runs: _Runs, base: Verdicts, *, timeout_ms: int, tol: float,
                   samples: int, method: str) -> ParamResult:
    """One parameter's robust sub-range: exact (z3) sides where it enters linearly, else sampled."""
    cal: float | int = int(p.value) if p.type.base == "int" else float(p.value)
    evaluate = runs.evaluator(spec, p, {cal: base})
    t, before = time.perf_counter(), runs.count
    assert p.range is not None
    lo, hi = p.range
    width = hi - lo
    step = tol * width if width > 0 else 0.0
    res = ParamResult(p.name, "" if p.unit.dimensionless else str(p.unit), p.type.base == "int",
                      cal, (lo, hi), Bound(cal, ""), Bound(cal, ""))
    exact_low: Bound | None = None
    exact_high: Bound | None = None
    if res.integer:
        res.method = "integer"
    elif method == "bisection":
        res.why = "--method bisection"
    else:
        try:
            bp = breakpoints(spec, p.name, timeout_ms)
        except NotExact as exc:
            res.why = str(exc)
        else:
            res.method = "z3"
            res.z3_seconds = bp.seconds
            res.breakpoints = [fraction_text(b) for b in bp.points]
            res.pieces = [pc.text() for pc in bp.pieces]
            c = exact_value(cal)
            i0 = next(i for i, pc in enumerate(bp.pieces) if pc.contains(c))
            inside = INSIDE * (exact_value(hi) - exact_value(lo))
            exact_low = _exact_side(bp, i0, False, evaluate, base, inside)
            exact_high = _exact_side(bp, i0, True, evaluate, base, inside)
    note = "the checker contradicted the z3 pieces next to this end: bisection instead"
    res.low = exact_low or _side(p, lo, evaluate, base, step, samples)
    res.high = exact_high or _side(p, hi, evaluate, base, step, samples)
    if res.method == "z3":
        for b, ex in ((res.low, exact_low), (res.high, exact_high)):
            if ex is None:
                b.note = note
    res.checks, res.seconds = runs.count - before, time.perf_counter() - t
    return res


def analyse(spec: Spec, names: Sequence[str] | None = None, *, max_states: int = limits.CLI_MAX_STATES,
            timeout_ms: int = limits.TIMEOUT_MS, tol: float = 0.01, samples: int = 4, progress: bool = True,
            method: str = "auto") -> Report:
    """The robust sub-range of each named parameter (default: every eligible one) of ``spec``.

    ``method`` ``auto``: exact breakpoints with z3 for a real parameter that enters linearly
    (:mod:`pss_check.breakpoints`), sampling and bisection otherwise; ``bisection``: sampling and
    bisection for every parameter. ``tol`` is a fraction of each real parameter's declared
    range width. Raises UsageError for an unknown or ineligible name."""
    from tqdm import tqdm

    chosen, skipped = _choose(spec, names)
    t0 = time.perf_counter()
    bar = tqdm(desc="robustness", unit="check", file=sys.stderr, disable=not progress, dynamic_ncols=True)
    runs = _Runs(max_states, timeout_ms, bar)
    base = runs(spec)
    results: list[ParamResult] = []
    try:
        for p in chosen:
            bar.set_postfix_str(p.name)
            results.append(_analyse_param(spec, p, runs, base, timeout_ms=timeout_ms, tol=tol, samples=samples,
                                          method=method))
    finally:
        bar.close()
    return Report(spec.name, str(spec.file), max_states, tol, samples, base, results, skipped, runs.count,
                  time.perf_counter() - t0, method)


# ---- rendering -------------------------------------------------------------------------------
def _num(x: float | int | None) -> str:
    if x is None:
        return "-"
    return str(x) if isinstance(x, int) else f"{x:.6g}"


def _bound_text(b: Bound) -> str:
    if b.exact is None:
        return _num(b.value)
    num, _, den = b.exact.partition("/")
    exact = num if den == "1" else b.exact
    approx = "" if den == "1" else f" = {b.value:.6g}"
    return f"{exact}{approx}{'' if b.closed else ' (excluded)'}"


def _flip_text(b: Bound) -> str:
    if not b.flips:
        return "-"
    f = b.flips[0]
    more = f" (+{len(b.flips) - 1})" if len(b.flips) > 1 else ""
    return f"at {_num(b.beyond)}: {f['property']} {f['from']}->{f['to']}{more}"


def render_text(r: Report) -> str:
    head = ["parameter", "unit", "calibrated", "declared range", "robust low", "robust high", "tags",
            "first flip below", "first flip above"]
    rows = [head]
    for p in r.parameters:
        tags = p.low.tag if p.low.tag == p.high.tag else f"low: {p.low.tag}; high: {p.high.tag}"
        rows.append([p.name, p.unit or "-", _num(p.calibrated), f"[{p.range[0]:g}, {p.range[1]:g}]",
                     _bound_text(p.low), _bound_text(p.high), tags, _flip_text(p.low), _flip_text(p.high)])
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    lines = [f"robustness of {r.spec} ({r.file}): every verdict as calibrated "
             f"({', '.join(f'{k} {v}' for k, v in r.calibrated_verdicts.items()) or 'no properties'})"]
    for i, row in enumerate(rows):
        lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    for p in r.parameters:
        if p.method == "z3":
            bps = ", ".join(b.removesuffix("/1") for b in p.breakpoints) or "none"
            lines.append(f"{p.name}: z3 breakpoints {bps}; pieces {' '.join(p.pieces)}; {p.checks} checker runs, "
                         f"z3 {p.z3_seconds:.1f} s")
        elif p.method == "bisection":
            lines.append(f"{p.name}: bisection ({p.why}); {p.checks} checker runs")
        for side, b in (("low", p.low), ("high", p.high)):
            if b.note:
                lines.append(f"{p.name} {side}: {b.note}")
    for name, why in r.skipped.items():
        lines.append(f"skipped {name}: {why}")
    lines.append(f"{r.checker_runs} checker runs (--max-states {r.max_states}, --method {r.method}; bisection: "
                 f"{r.samples} interior samples per side, tolerance {r.tol:g} of each real range), {r.seconds:.1f} s")
    return "\n".join(lines) + "\n"


def to_json(r: Report) -> dict[str, Any]:
    doc = asdict(r)
    for p in doc["parameters"]:
        p["range"] = list(p["range"])
    return doc


def render_json(r: Report) -> str:
    return json.dumps(to_json(r), indent=2) + "\n"


def draw_png(r: Report, path: Path) -> None:
    """Horizontal bars: each parameter's robust sub-range inside its declared range (scaled to
    [0, 1]), the calibrated value marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(len(r.parameters), 1)
    fig, ax = plt.subplots(figsize=(8, 0.5 * n + 1.2))
    for i, p in enumerate(r.parameters):
        lo, hi = p.range
        w = (hi - lo) or 1.0

        def norm(x: float, lo: float = lo, w: float = w) -> float:
            return (x - lo) / w

        ax.barh(i, 1.0, left=0.0, color="#dddddd", edgecolor="#999999", height=0.6)
        a, b = norm(p.low.value), norm(p.high.value)
        ax.barh(i, max(b - a, 0.004), left=a, color="#4c9a2a", height=0.6)
        ax.plot([norm(p.calibrated)], [i], marker="|", markersize=16, color="black", mew=2)
    ax.set_yticks(range(len(r.parameters)))
    ax.set_yticklabels([f"{p.name} [{p.range[0]:g}, {p.range[1]:g}] {p.unit}".rstrip() for p in r.parameters])
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("position in the declared range (0 = low end, 1 = high end)")
    ax.set_title(f"{r.spec}: sub-range keeping every verdict (green), calibrated value |")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


@cli_main("pss-check robustness")
def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(prog="pss-check robustness",
                       description="For each parameter with a declared range, find the sub-range (others at "
                       "their calibrated values) over which every property keeps its verdict: exact breakpoints "
                       "with z3 where the parameter enters linearly, else sampling, then bisection on the checker.",
                       epilog=exit_codes_epilog())
    ap.add_argument("spec", nargs="?", default=str(DEFAULT_SPEC), help="spec file (default: the packaged pss.yaml)")
    ap.add_argument("--params", nargs="+", metavar="NAME", help="only these parameters (default: every one "
                    "with a numeric value and a declared range)")
    ap.add_argument("--format", choices=("text", "json"), default="text")
    ap.add_argument("--png", type=Path, metavar="FILE", help="draw the sub-ranges as a bar chart (.png, .svg, .pdf)")
    ap.add_argument("--max-states", type=int, default=limits.CLI_MAX_STATES,
                    help=f"exact-exploration budget of each checker run (default {limits.CLI_MAX_STATES}, as "
                    "pss-check)")
    ap.add_argument("--timeout-ms", type=int, default=limits.TIMEOUT_MS,
                    help=f"z3 timeout per query (default {limits.TIMEOUT_MS})")
    ap.add_argument("--tol", type=float, default=0.01,
                    help="bisection tolerance of a real parameter, as a fraction of its declared range "
                    "(default 0.01)")
    ap.add_argument("--samples", type=int, default=4,
                    help="evenly spaced interior points sampled on each side before bisecting (default 4)")
    ap.add_argument("--method", choices=("auto", "bisection"), default="auto",
                    help="auto: exact breakpoints with z3 for a real parameter that enters only affinely in "
                    "comparisons with inputs, sampling and bisection otherwise; bisection: sampling and bisection "
                    "for every parameter (default auto)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    args = ap.parse_args(argv)
    at_least("--max-states", args.max_states, 1)
    at_least("--timeout-ms", args.timeout_ms, 1)
    at_least("--samples", args.samples, 0)
    if not (0 < args.tol <= 0.5):
        raise UsageError(f"--tol must lie in (0, 0.5], not {args.tol:g}")
    if args.png:
        check_output_file(args.png, "--png", PNG_SUFFIXES)
    try:
        spec = load(Path(args.spec))
    except SpecError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"pss-check robustness: error: {exc}", file=sys.stderr)
        return 2
    r = analyse(spec, args.params, max_states=args.max_states, timeout_ms=args.timeout_ms, tol=args.tol,
                samples=args.samples, progress=not args.quiet, method=args.method)
    sys.stdout.write(render_json(r) if args.format == "json" else render_text(r))
    if args.png:
        draw_png(r, args.png)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
