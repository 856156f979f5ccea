"""The study's configurations: the paper's comparisons, ablations, v_limit sweep, fault rows.

Every configuration runs the same protocol attempts, so any two are paired attempt by attempt.
Names (also accepted by ``--configs``, with the group names ``main``, ``ablations``, ``sweep``,
``faults`` and ``all``):

========================  ===================================================================
``policy``                the policy alone (no shield)
``pss``                   policy + PSS, ``pss.yaml`` (the released supervisor; also the sweep's 7.5 km/h point)
``pss_fixed``             policy + ``pss_fixed.yaml``
``no_target_alignment``   ``pss.yaml`` ablated: ``target_alignment`` (paper ablation i)
``no_speed_limit``        ``pss.yaml`` ablated: ``speed_limit`` (ii)
``no_geofencing``         ``pss.yaml`` ablated: ``geofencing`` (iii)
``vlimit_5.0`` ...        ``pss.yaml`` with v_limit = 5.0, 10.0, 12.5 km/h (the paper's sweep)
``fault_<F>``             the policy alone under perception fault F (``policy.faults.FAULT_NAMES``)
``pss_fault_<F>``         policy + PSS under fault F
========================  ===================================================================

The fault rows exist only for a policy factory that accepts ``faults``.
"""

from __future__ import annotations

import inspect
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from .engine import ShieldSpec

__all__ = ["GROUPS", "PAPER", "SWEEP_KMH", "Config", "fault_names", "select", "standard_configs"]

#: the paper's v_limit sweep (km/h); 7.5 is the released value, i.e. the ``pss`` configuration
SWEEP_KMH: tuple[float, ...] = (5.0, 7.5, 10.0, 12.5)
GROUPS = ("main", "ablations", "sweep", "faults")

#: numbers reported by the paper (journal.tex, results and ablation sections), for the report
PAPER: dict[str, dict[str, float]] = {
    "policy": {"TSR": 85.156, "TFR": 0.0, "TR": 7.552, "APE": 0.237, "AOE": 0.335, "APT": 22.080},
    "pss": {"TSR": 97.656, "TFR": 0.260, "NTSR": 0.260, "NTFR": 0.0, "CR": 1.042, "OR": 0.0, "TR": 0.781,
            "APE": 0.211, "AOE": 0.325, "APT": 21.341, "AIT": 0.077},
    "no_target_alignment": {"TSR": 93.49, "APT": 21.66},
    "no_speed_limit": {"TSR": 91.93, "APT": 18.07},
    "no_geofencing": {"TSR": 89.84, "APT": 21.54},
    "vlimit_5.0": {"TSR": 97.66, "APT": 25.54},
    "vlimit_12.5": {"TSR": 94.01, "APT": 18.37},
}


@dataclass(frozen=True)
class Config:
    name: str
    label: str
    group: str  # one of GROUPS
    shield: ShieldSpec | None
    faults: str | None = None
    v_limit_kmh: float | None = None  # the shield's v_limit (sweep and pss points)


def fault_names(factory: Callable[..., Any]) -> tuple[str, ...] | None:
    """The perception faults `factory` knows, or None when it takes no `faults` argument: the
    `FAULT_NAMES` of the factory's own module if it has one, else `policy.faults.FAULT_NAMES`
    (empty when neither exists)."""
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return None
    if "faults" not in params:
        return None
    own = getattr(sys.modules.get(getattr(factory, "__module__", "") or ""), "FAULT_NAMES", None)
    if own is not None:
        return tuple(own)
    try:
        from policy.faults import FAULT_NAMES
    except ImportError:
        return ()
    return tuple(FAULT_NAMES)


def _kmh(v: float) -> str:
    return f"{v:.1f}"


def standard_configs(faults: Sequence[str] = ()) -> list[Config]:
    """Every configuration of the study, in report order; fault rows for the given faults."""
    pss = ShieldSpec("default")
    out = [
        Config("policy", "policy alone", "main", None),
        Config("pss", "policy + PSS (pss.yaml)", "main", pss, v_limit_kmh=7.5),
        Config("pss_fixed", "policy + PSS fixed (pss_fixed.yaml)", "main", ShieldSpec("fixed"), v_limit_kmh=7.5),
        Config("no_target_alignment", "PSS w/o target alignment", "ablations",
               ShieldSpec("default", ablate=("target_alignment",)), v_limit_kmh=7.5),
        Config("no_speed_limit", "PSS w/o speed limit", "ablations", ShieldSpec("default", ablate=("speed_limit",))),
        Config("no_geofencing", "PSS w/o geofencing", "ablations",
               ShieldSpec("default", ablate=("geofencing",)), v_limit_kmh=7.5),
    ]
    for v in SWEEP_KMH:
        if v == 7.5:
            continue
        out.append(Config(f"vlimit_{_kmh(v)}", f"PSS, v_limit {_kmh(v)} km/h", "sweep",
                          ShieldSpec("default", params=(("v_limit", f"{_kmh(v)} km/h"),)), v_limit_kmh=v))
    for f in faults:
        out.append(Config(f"fault_{f}", f"policy alone, fault {f}", "faults", None, faults=f))
        out.append(Config(f"pss_fault_{f}", f"policy + PSS, fault {f}", "faults", pss, faults=f, v_limit_kmh=7.5))
    return out


def select(configs: Sequence[Config], names: Sequence[str]) -> list[Config]:
    """The configurations named (config names or group names, ``all``), in report order.

    Raises ValueError naming the unknown entries."""
    by_name = {c.name: c for c in configs}
    wanted: set[str] = set()
    unknown = []
    for raw in names:
        for n in (s.strip() for s in raw.split(",")):
            if not n:
                continue
            if n == "all":
                wanted.update(by_name)
            elif n in GROUPS:
                wanted.update(c.name for c in configs if c.group == n)
            elif n in by_name:
                wanted.add(n)
            elif n == "vlimit_7.5":
                wanted.add("pss")
            else:
                unknown.append(n)
    if unknown:
        raise ValueError(f"unknown configuration(s) {', '.join(map(repr, unknown))}; known: "
                         f"{', '.join(['all', *GROUPS, *by_name])}")
    if not wanted:
        raise ValueError("no configuration selected")
    return [c for c in configs if c.name in wanted]
