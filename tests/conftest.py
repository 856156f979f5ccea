"""Hypothesis profiles and the suite's independence of test order.

Profiles: `ci` (set when CI=true) is derandomized, so a CI run is reproducible; `dev` explores
new examples each run. Neither has a deadline: timing is for benchmarks. Select one explicitly
with HYPOTHESIS_PROFILE=ci|dev.

Order independence. Hypothesis mixes constants taken from every *local* module loaded so far into
its draws, so a derandomized test still draws differently depending on which modules other tests
imported before it. This conftest imports every module of the project's packages before any test
is collected, so the constant pool is the same whichever tests run and in whatever order (modules
generated in memory by ``pss_codegen.build`` carry no constants). ``PSS_TEST_ORDER=reverse``
runs the collected tests in reverse order; CI runs the suite both ways.
"""

from __future__ import annotations

import importlib
import os
import pkgutil

import pytest
from hypothesis import settings

settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))

PROJECT_PACKAGES = ("pss_spec", "pss_codegen", "pss_check", "sim", "policy", "pss_eval")
# modules that need an optional extra; skipped (not an error) when it is missing
OPTIONAL_ROOTS = ("torch", "safetensors", "efficientnet_pytorch", "ray")


def _import_project_modules() -> list[str]:
    """Import every module of the project's packages; returns the names imported."""
    done: list[str] = []
    for pkg_name in PROJECT_PACKAGES:
        pkg = importlib.import_module(pkg_name)
        done.append(pkg_name)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=pkg_name + "."):
            try:
                importlib.import_module(info.name)
            except ImportError as exc:  # an optional extra is not installed
                if (exc.name or "").split(".")[0] not in OPTIONAL_ROOTS:
                    raise
                continue
            done.append(info.name)
    return done


PROJECT_MODULES = _import_project_modules()


def _no_local_constants() -> None:
    """Hypothesis (6.1xx) also draws, with a small probability, constants it mines from every
    *local* module loaded (numbers and strings in the project's own source). Even derandomized,
    a run then depends on the project's code: adding a module or a constant anywhere changes
    what a machine draws, and a search that found a violation in 30 examples may stop finding
    it (seen: a new CLI helper module made the released spec's stop_hold search miss). The
    suite's strategies already aim at the spec's thresholds, so the pool is switched off here:
    draws depend on the test and its strategies only. Private API, pinned Hypothesis version;
    tests/test_order_independence.py fails if the patch stops taking effect."""
    from hypothesis.internal.conjecture import providers

    empty = providers.Constants()
    providers._get_local_constants = lambda: empty
    providers.CONSTANTS_CACHE.cache.clear()


_no_local_constants()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("PSS_TEST_ORDER", "") == "reverse":
        items.reverse()
