"""Every limit of the checker and its default, in one place.

Budgets (what a run may explore before it stops, truncated or inconclusive), the solver's
timeout, and the chunk sizes that bound the memory of one vectorised step. The functions of
:mod:`pss_check` take these as their defaults; the command lines take theirs from here too.

``max_states`` has different defaults at different entry points (unified here, but not
changed: each is what some output or test relies on):

=============================  ==========  =============================================================
constant                       value       where it is the default
=============================  ==========  =============================================================
``CLI_MAX_STATES``             200 000     ``pss-check --max-states`` and ``pss-check robustness
                                           --max-states`` (:func:`pss_check.robustness.analyse`): **the
                                           budget of the default pss-check**, the one its baselines and
                                           golden outputs are written with
``RUN_CHECK_MAX_STATES``       2 000 000   :func:`pss_check.check.run_check` called from Python without a
                                           budget (tests, notebooks)
``EXPLORE_MAX_STATES``         5 000 000   :func:`pss_check.engine.explore.explore` called without a budget
                                           (benchmarks, tests)
``COMPONENT_MAX_STATES``       2 000 000   one component graph of the compositional over-approximation
                                           (:func:`pss_check.compose.compositional`; run_check passes none)
``CONE_MAX_STATES``            200 000     one cone: :func:`pss_check.reach.closed_cone`,
                                           :func:`pss_check.reach.free_cone`, and
                                           :func:`pss_check.compose.response_check` (run_check passes its
                                           own ``max_states`` there)
``DIFF_MAX_STATES``            3 000 000   ``pss-check diff --max-states`` and
                                           :func:`pss_check.diff.diff_specs` (product states, ~1.4 GB)
``EXACT_MAX_STATES``           50 000 000  the exact fallback (:class:`pss_check.engine.exact.ExactGraph`): the
                                           whole graph (and a response's graph x monitor product) the
                                           packed engine explores when the fast path left a verdict
                                           unknown; every entry point (``--max-states`` bounds the fast
                                           path only)
=============================  ==========  =============================================================

The exact fallback's memory guard (:func:`pss_check.engine.exact.state_budget`): the state budget is
also at most ``min(EXACT_MAX_BYTES, EXACT_MEMORY_FRACTION x available memory) /
EXACT_BYTES_PER_STATE`` (available: MemAvailable and the address-space limit's headroom):

=============================  ==========  =============================================================
``EXACT_MAX_BYTES``            3 GiB       memory the exact graph may take
``EXACT_BYTES_PER_STATE``      64          peak bytes per state of the packed engine and its scan
                                           (measured: ~56 on pss.yaml's variants, 18-24 M states)
``EXACT_MEMORY_FRACTION``      0.75        share of the available memory the exact graph may take
=============================  ==========  =============================================================

The other limits:

=============================  ==========  =============================================================
``COMPOSITIONAL_MAX_PRODUCT``  200 000     product sigmas (state-predicate valuations of the components'
                                           product) above which the compositional product is not built
``FREE_MAX_ALTS``              4 096       free alternatives of a cone with free source components
                                           (reach.free_cone, compose.response_check)
``RESPONSE_CANDIDATES``        64          candidate triggers tried by props.response_search
``LIVENESS_MAX_CLASSES``       64          input classes tried to drive the components home
                                           (reach.calming_class, sources.CompositionalSource)
``COUNTER_CONE_MAX_COMPONENT`` 5 000       component states above which a counter's upstream-closed cone
                                           is not explored (sources.ConeSource)
``MAX_CAP``                    1 024       largest saturation bound tried for a counter (explore, the
                                           counter cones of reach)
``UNCAPPED_COUNTER_MAX``       65 535      a counter's domain top when no cap is given (explore)
``REPLAY_TICKS``               200         ticks an unbounded counter is replayed through the Shield
``TIMEOUT_MS``                 10 000      z3 timeout per query (ms): ``--timeout-ms`` of every command,
                                           :data:`pss_check.engine.solver.timeout_ms_default`
``ENUMERATE_MAX_CLASSES``      100 000     input classes enumerated at most (solver.enumerate_classes)
``MAX_ANGLE_COMBOS``           64          angle combinations tried for a class with sin/cos (abstract)
``MAX_FAILSAFE_ATOMS``         12          input atoms a property may read on a fail-safe tick (each free:
                                           2^n valuations; abstract, sigma)
``CHUNK_ROWS``                 1 000 000   (state, class) rows stepped at once by the exploration
``SIGMA_CHUNK_CELLS``          150 000     rows x classes of one state-predicate chunk (explore)
``PRODUCT_CHUNK_CELLS``        100 000     product rows x classes evaluated at once (compose.compositional)
``DIFF_MAX_DEPTH``             10 000      ticks ``pss-check diff`` searches (``--max-depth``)
``DIFF_MAX_CAP``               4 096       largest saturation bound pss-check diff tries for a counter
``DIFF_CHUNK_ROWS``            250 000     product rows (state x class group) diff steps at once
``DIFF_COUNTER_BITS``          24          bits of an unsaturated counter in diff's packed state
=============================  ==========  =============================================================
"""

from __future__ import annotations

__all__ = [
    "CHUNK_ROWS",
    "CLI_MAX_STATES",
    "COMPONENT_MAX_STATES",
    "COMPOSITIONAL_MAX_PRODUCT",
    "CONE_MAX_STATES",
    "COUNTER_CONE_MAX_COMPONENT",
    "DIFF_CHUNK_ROWS",
    "DIFF_COUNTER_BITS",
    "DIFF_MAX_CAP",
    "DIFF_MAX_DEPTH",
    "DIFF_MAX_STATES",
    "ENUMERATE_MAX_CLASSES",
    "EXACT_BYTES_PER_STATE",
    "EXACT_MAX_BYTES",
    "EXACT_MAX_STATES",
    "EXACT_MEMORY_FRACTION",
    "EXPLORE_MAX_STATES",
    "FREE_MAX_ALTS",
    "LIVENESS_MAX_CLASSES",
    "MAX_ANGLE_COMBOS",
    "MAX_CAP",
    "MAX_FAILSAFE_ATOMS",
    "PRODUCT_CHUNK_CELLS",
    "REPLAY_TICKS",
    "RESPONSE_CANDIDATES",
    "RUN_CHECK_MAX_STATES",
    "SIGMA_CHUNK_CELLS",
    "TIMEOUT_MS",
    "UNCAPPED_COUNTER_MAX",
]

# ---- state budgets (see the first table) ------------------------------------------------------
CLI_MAX_STATES = 200_000
RUN_CHECK_MAX_STATES = 2_000_000
EXPLORE_MAX_STATES = 5_000_000
COMPONENT_MAX_STATES = 2_000_000
CONE_MAX_STATES = 200_000
DIFF_MAX_STATES = 3_000_000
EXACT_MAX_STATES = 50_000_000
EXACT_MAX_BYTES = 3 * 2**30
EXACT_BYTES_PER_STATE = 64
EXACT_MEMORY_FRACTION = 0.75

# ---- the other limits ---------------------------------------------------------------------------
COMPOSITIONAL_MAX_PRODUCT = 200_000
FREE_MAX_ALTS = 4_096
RESPONSE_CANDIDATES = 64
LIVENESS_MAX_CLASSES = 64
COUNTER_CONE_MAX_COMPONENT = 5_000
MAX_CAP = 1024
UNCAPPED_COUNTER_MAX = 65_535
REPLAY_TICKS = 200
TIMEOUT_MS = 10_000
ENUMERATE_MAX_CLASSES = 100_000
MAX_ANGLE_COMBOS = 64
MAX_FAILSAFE_ATOMS = 12
CHUNK_ROWS = 1_000_000
SIGMA_CHUNK_CELLS = 150_000
PRODUCT_CHUNK_CELLS = 100_000
DIFF_MAX_DEPTH = 10_000
DIFF_MAX_CAP = 4096
DIFF_CHUNK_ROWS = 250_000
DIFF_COUNTER_BITS = 24
