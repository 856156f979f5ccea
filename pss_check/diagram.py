"""The operational-state diagram: which mode follows which, as seen in the exploration.

``mode_transitions(g)`` counts, for every pair of modes (a, b), the discrete states reached by
a tick in mode a from which a tick in mode b leaves (plus the reset state's first ticks);
``draw(...)`` renders it with networkx and matplotlib (Agg) as SVG or PNG.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .engine.explore import Graph

__all__ = ["draw", "mode_transitions"]

RESET = "reset"


def mode_transitions(g: Graph) -> dict[str, dict[str, int]]:
    """{from mode: {to mode: number of states where a tick in `from` is followed by `to`}}."""
    modes = list(g.spec.modes)
    m = len(modes)
    n = g.n_states
    inc = np.zeros((n, m), dtype=bool)
    out = np.zeros((n, m), dtype=bool)
    inc[g.dst, g.mode] = True
    out[g.src, g.mode] = True
    pairs = inc.T.astype(np.int64) @ out.astype(np.int64)
    table: dict[str, dict[str, int]] = {}
    for i, a in enumerate(modes):
        row = {modes[j]: int(pairs[i, j]) for j in range(m) if pairs[i, j]}
        if row:
            table[a] = row
    first = {modes[j]: 1 for j in np.nonzero(out[0])[0]}  # node 0 is the reset state
    if first:
        table[RESET] = first
    return table


def draw(table: dict[str, dict[str, int]], titles: dict[str, str], path: Path, caption: str) -> Path:
    """Draw the diagram to ``path`` (the suffix picks SVG or PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import networkx as nx

    dg: Any = nx.DiGraph()
    for a, row in table.items():
        for b, count in row.items():
            dg.add_edge(a, b, count=count)
    states = [s for s in titles if s in dg]
    pos = nx.circular_layout(states)
    if RESET in dg:
        pos[RESET] = np.array([-1.55, 1.1])
    fig, ax = plt.subplots(figsize=(9, 8))
    nx.draw_networkx_nodes(dg, pos, nodelist=states, node_size=3800, node_color="#dce9f7",
                           edgecolors="#2b5d8a", ax=ax)
    if RESET in dg:
        nx.draw_networkx_nodes(dg, pos, nodelist=[RESET], node_size=900, node_color="#eeeeee",
                               edgecolors="#777777", ax=ax)
    # spec text as plain text: matplotlib would read "$...$" as mathtext (and fail on bad TeX)
    labels = {s: f"{s}\n{titles.get(s, '')}".replace(" (", "\n(").replace("$", r"\$") for s in dg}
    labels[RESET] = RESET
    nx.draw_networkx_labels(dg, pos, labels=labels, font_size=7, ax=ax)
    loops = [(a, b) for a, b in dg.edges if a == b]
    others = [(a, b) for a, b in dg.edges if a != b]
    nx.draw_networkx_edges(dg, pos, edgelist=others, node_size=3800, arrowsize=14,
                           connectionstyle="arc3,rad=0.12", edge_color="#444444", ax=ax)
    nx.draw_networkx_edges(dg, pos, edgelist=loops, node_size=3800, arrowsize=10, edge_color="#999999", ax=ax)
    ax.set_title(caption.replace("$", r"\$"), fontsize=9)
    ax.set_axis_off()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
