"""Hypothesis strategies for PSS specs and input traces, shared by the test suites.

Public API (stable; the checker's tests may import it):

* :func:`spec_texts` — random small **valid** spec texts (YAML strings for ``pss_spec.load``):
  real/int/bool/angle inputs with units, derived signals, counters/flags/values, guards
  (``and or not implies``, comparisons across units, ``min max abs sqrt sin cos``, ``/``,
  ``if then else``), outputs and rules with nested ``if``/``else``.
* :func:`interesting_values` — per input, the values near every threshold of a loaded spec
  (derived from its parameters and literals, through its unit-conversion factors).
* :func:`input_traces` — random traces (lists of input dicts) that dwell on such values long
  enough for every tick counter to pass its limits; optionally with invalid values.
* :func:`discrete_states` — arbitrary discrete states (for ``restore``).
"""

from __future__ import annotations

from .specs import discrete_states, input_traces, interesting_values, spec_texts

__all__ = ["discrete_states", "input_traces", "interesting_values", "spec_texts"]
