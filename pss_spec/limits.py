"""Every safety limit of the spec loader, in one place.

A spec past any of these limits raises :class:`~pss_spec.errors.SpecLimitError` (code
``limit``) at the offending position. The limits keep loading linear in the file size and
keep every accepted spec within what the runtimes (float64 reals, int64 batch integers, the
Python recursion limit) and ``pss-check`` (explicit state graphs, response monitors) handle.
The packaged specs use a small fraction of each (largest values in brackets).

================================  ==============  =========================================================
constant                          value           meaning (unit)
================================  ==============  =========================================================
``MAX_FILE_BYTES``                1 MiB           spec text, UTF-8 (bytes) [pss.yaml: 15 KB]
``MAX_YAML_DEPTH``                40              YAML nesting levels (maps/lists) [4]
``MAX_YAML_NODES``                50 000          YAML nodes after alias expansion
``MAX_EXPR_CHARS``                4 000           characters of one expression [~150]
``MAX_EXPR_DEPTH``                60              parser nesting of one expression: parentheses, unary ops, if, calls
``MAX_EXPR_TREE_DEPTH``           100             depth of an expression tree, guards and derived signals inlined [~8]
``MAX_EXPR_NODES``                20 000          nodes of one expression, guards and derived signals inlined [~40]
``MAX_TICK_NODES``                200 000         nodes of all expressions one tick evaluates, inlined [~700]
``MAX_CASE_NESTING``              8               nesting of min/max/abs/if-then-else in one expression, inlined [1]
``MAX_NUMBER_CHARS``              64              characters of one numeric literal, YAML or expression [7]
``MAX_DECIMAL_EXPONENT``          400             absolute decimal exponent written in a literal (``1e-400``)
``MAX_INT``                       2**53           absolute value of an integer (exact in float64, within int64)
``MAX_REAL``                      ~1.8e308        absolute value of a real literal or folded constant (float64 max)
``MAX_UNIT_ATOMS``                8               unit names in one unit (``km/h``: 2) [2]
``MAX_UNIT_EXPONENT``             8               absolute exponent of a unit name and of each dimension of a unit [2]
``MAX_UNIT_SCALE_EXP10``          100             a unit's scale to SI lies in [1e-100, 1e100] [3.6]
``MIN_TICK_S`` / ``MAX_TICK_S``   1e-6 / 3600     tick period (seconds) [0.1]
``MAX_TICK_COUNT``                10 000          durations and counter bounds (ticks) [21; ranges 1000]
``MAX_WITHIN_TICKS``              1 000           horizon of a response property (ticks) [27]
``MAX_DIAGNOSTICS``               100             errors collected before loading stops
``MAX_SUGGEST_CANDIDATES``        500             names compared for one "did you mean" hint
================================  ==============  =========================================================

``MAX_TICK_COUNT`` bounds every number of ticks the spec writes down: a parameter in ticks,
a tick literal (``21 ticks``), a counter's ``init`` and a constant assigned to a counter.
``pss-check`` explores a counter exactly up to the largest constant it is compared with, so
this is also the largest counter bound it is asked to explore (10 000 ticks = 1000 s at 10 Hz).
``MAX_WITHIN_TICKS`` bounds a response monitor: ``pss-check`` tracks states x (within + 1)
monitor values. Both are far above the packaged specs (T_* <= 21 ticks, declared ranges up to
1000 ticks; ``within`` <= 27 ticks).
"""

from __future__ import annotations

import sys
from fractions import Fraction

__all__ = [
    "MAX_CASE_NESTING",
    "MAX_DECIMAL_EXPONENT",
    "MAX_DIAGNOSTICS",
    "MAX_EXPR_CHARS",
    "MAX_EXPR_DEPTH",
    "MAX_EXPR_NODES",
    "MAX_EXPR_TREE_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_INT",
    "MAX_NUMBER_CHARS",
    "MAX_REAL",
    "MAX_SUGGEST_CANDIDATES",
    "MAX_TICK_COUNT",
    "MAX_TICK_NODES",
    "MAX_TICK_S",
    "MAX_UNIT_ATOMS",
    "MAX_UNIT_EXPONENT",
    "MAX_UNIT_SCALE_EXP10",
    "MAX_WITHIN_TICKS",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "MIN_TICK_S",
]

# ---- text and YAML structure --------------------------------------------------------------
MAX_FILE_BYTES = 1 << 20  # bytes of spec text (UTF-8)
MAX_YAML_DEPTH = 40  # nesting levels of YAML maps and lists
MAX_YAML_NODES = 50_000  # YAML nodes after alias expansion (alias bombs)
MAX_DIAGNOSTICS = 100  # errors collected before the loader stops (each may compute a hint)
MAX_SUGGEST_CANDIDATES = 500  # names one "did you mean ...?" hint compares (similar ones first)

# ---- expressions ----------------------------------------------------------------------------
MAX_EXPR_CHARS = 4000  # characters of one expression string
MAX_EXPR_DEPTH = 60  # parser recursion: nested parentheses, unary operators, if, call arguments
MAX_EXPR_TREE_DEPTH = 100  # tree depth of one expression, named guards/derived signals inlined
MAX_EXPR_NODES = 20_000  # tree nodes of one expression, named guards/derived signals inlined
MAX_TICK_NODES = 200_000  # tree nodes, inlined, of all expressions a tick evaluates (derived,
#                           rule conditions, assignments, outputs, fail-safe)
MAX_CASE_NESTING = 8  # nesting of case splits (min, max, abs, if-then-else) in one expression,
#                       inlined: pss-check splits its input classes at each, so its cost grows
#                       exponentially with the nesting (min(x, min(x, ...)) 20 deep: 160 s, 7 GB)

# ---- numbers ----------------------------------------------------------------------------------
MAX_NUMBER_CHARS = 64  # characters of one numeric literal (YAML scalar or expression number)
MAX_DECIMAL_EXPONENT = 400  # |n| of the exponent written in a literal (1e-400); exact rationals stay small
MAX_INT = 2**53  # |integer| of every integer (literal, int parameter, int range, folded constant):
#                  exactly representable as float64 and well within the int64 batch runtime
MAX_REAL = sys.float_info.max  # |real| of a literal or folded constant: finite as float64

# ---- units and time ---------------------------------------------------------------------------
MAX_UNIT_ATOMS = 8  # unit names in one unit string (km/h has 2)
MAX_UNIT_EXPONENT = 8  # |exponent| of one unit name (m^8) and of each dimension of any unit
MAX_UNIT_SCALE_EXP10 = 100  # every unit's exact scale lies in [10^-100, 10^100] (h^8 is 2.8e28)
MIN_TICK_S = Fraction(1, 1_000_000)  # seconds: the shortest tick period (1 microsecond)
MAX_TICK_S = Fraction(3600)  # seconds: the longest tick period (1 hour)
MAX_TICK_COUNT = 10_000  # ticks: durations in ticks and counter bounds (1000 s at 10 Hz)
MAX_WITHIN_TICKS = 1_000  # ticks: the horizon of a response property (100 s at 10 Hz)
