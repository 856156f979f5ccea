"""Hypothesis profiles: `ci` (set when CI=true) is derandomized, so a CI run is reproducible;
`dev` explores new examples each run. Neither has a deadline: timing is for benchmarks.
Select one explicitly with HYPOTHESIS_PROFILE=ci|dev."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))
