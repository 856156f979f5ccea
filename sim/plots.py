"""Pictures: top-down lot with trajectories by outcome, control signals with shield overrides
and modes, and an animated GIF of one attempt. Matplotlib (Agg) only."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sim.evaluate import EvalConfig, EvalRun, evaluate
from sim.geometry import rect_corners
from sim.judge import OUTCOMES
from sim.vehicle import VehicleParams
from sim.world import LotMap, Obstacles, load_lot

__all__ = ["plot_command", "plot_controls", "plot_lot", "save_gif", "save_run"]

COLORS = {"TSR": "tab:green", "TFR": "tab:olive", "NTSR": "tab:cyan", "NTFR": "tab:blue",
          "CR": "tab:red", "OR": "tab:purple", "TR": "tab:orange", "running": "grey"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_run(path: Path, run: EvalRun) -> None:
    """Trajectories (attempt, tick, [x, y, yaw]) padded with NaN, outcomes and slots."""
    trajs = []
    for res in run.results:
        assert res.traj is not None, "evaluate(..., record_traj=True) first"
        trajs.extend(res.traj[:, i] for i in range(res.world.n))
    t = max(len(tr) for tr in trajs)
    arr = np.full((len(trajs), t, 3), np.nan, dtype=np.float32)
    for i, tr in enumerate(trajs):
        arr[i, : len(tr)] = tr
    np.savez_compressed(path, traj=arr, outcome=np.array([r.outcome for r in run.records]),
                        slot=np.array([r.slot for r in run.records]))


def _draw_lot(ax, lot: LotMap, obs: Obstacles | None = None) -> None:
    from matplotlib.patches import Polygon as Poly

    for x, y in lot.slot_xy_m:
        c = rect_corners(x, y, 0.0, lot.slot_along_x_m / 2, lot.slot_across_y_m / 2)
        ax.add_patch(Poly(c, closed=True, fill=False, ec="0.75", lw=0.5))
    if obs is not None:
        colors = {0: "0.55", 1: "black", 2: "saddlebrown"}
        for i in range(len(obs)):
            c = rect_corners(obs.cx[i], obs.cy[i], obs.yaw[i], obs.hl[i], obs.hw[i])
            ax.add_patch(Poly(c, closed=True, color=colors[int(obs.kind[i])], alpha=0.8))
    else:
        if lot.lamp_posts_enabled:
            for x, y in lot.lamp_xy_m:
                ax.plot(x, y, "ks", ms=4)
        if lot.curbs_enabled:
            for x0, x1 in lot.curb_segments_x_m:
                ax.plot([x0, x1], [lot.curb_y_edge_m] * 2, color="saddlebrown", lw=2)
    ax.add_patch(Poly([(lot.x_min_m, lot.y_min_m), (lot.x_max_m, lot.y_min_m),
                       (lot.x_max_m, lot.y_max_m), (lot.x_min_m, lot.y_max_m)],
                      closed=True, fill=False, ec="k", ls="--", lw=0.8))
    ax.set_aspect("equal")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("world y [m]")


def plot_lot(traj: np.ndarray, outcome: np.ndarray, out: Path, lot: LotMap | None = None,
             title: str = "") -> Path:
    plt = _plt()
    lot = lot or load_lot()
    fig, ax = plt.subplots(figsize=(7, 10))
    _draw_lot(ax, lot)
    seen = set()
    for tr, oc in zip(traj, outcome, strict=True):
        name = OUTCOMES[int(oc)]
        ax.plot(tr[:, 0], tr[:, 1], color=COLORS[name], lw=0.6, alpha=0.7,
                label=None if name in seen else name)
        seen.add(name)
    ax.legend(loc="upper right")
    ax.set_title(title or f"{len(traj)} attempts")
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def _single(policy: str, shield: str, slot: str, pose: int, lot: LotMap) -> EvalRun:
    from sim.cli import load_policy_factory

    task = [lot.slot_ids[i] for i in range(lot.num_slots)].index(slot)
    tasks = (task - lot.eval.first_target_index) // lot.eval.target_step + 1
    run = evaluate(load_policy_factory(policy), EvalConfig(
        rounds=1, tasks=tasks, poses=(pose,), shield=None if shield == "none" else shield,
        reset_shield_per_attempt=True, progress=False), lot,
        record_traj=True, record_decisions=True)
    return run


def plot_controls(run: EvalRun, lane: int, out: Path, modes: tuple[str, ...] | None = None) -> Path:
    """Throttle/brake, steer and reverse over time: nominal dashed, applied solid; shield
    overrides shaded, modes as a band (named as the spec names them: `modes`, by default the
    default spec's)."""
    from sim.shield import spec_modes

    modes = modes if modes is not None else spec_modes("default")
    plt = _plt()
    res = run.results[0]
    assert res.decisions is not None
    rows = [(d["step"][k], d["nominal"][k], d["command"][k], d["mode"][k])
            for d in res.decisions for k in np.nonzero(d["lane"] == lane)[0]]
    t = np.array([r[0] for r in rows]) / 30.0
    nom = np.array([r[1] for r in rows])
    cmd = np.array([r[2] for r in rows])
    mode = np.array([r[3] for r in rows])
    over = ((nom["throttle"] != cmd["throttle"]) | (nom["brake"] != cmd["brake"])
            | (nom["steer"] != cmd["steer"]) | (nom["reverse"] != cmd["reverse"]))
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 1.5, 2]})
    series = [("throttle", "brake"), ("steer",), ("reverse",)]
    for ax, names in zip(axes[:3], series, strict=True):
        for nm in names:
            ax.step(t, cmd[nm].astype(float), where="post", label=f"{nm} (applied)")
            ax.step(t, nom[nm].astype(float), where="post", ls="--", alpha=0.7,
                    label=f"{nm} (policy)")
        for ti in t[over]:
            ax.axvspan(ti, ti + 0.1, color="red", alpha=0.12, lw=0)
        ax.legend(loc="upper right", fontsize=7)
        ax.grid(alpha=0.3)
    # the shield's operational state per decision, named as in the spec (z1..z6, failsafe)
    axes[3].step(t, mode, where="post", color="black", lw=1.2)
    axes[3].scatter(t, mode, c=mode, cmap="tab10", vmin=0, vmax=9, s=6, zorder=3)
    axes[3].set_yticks(range(len(modes)), modes, fontsize=7)
    axes[3].set_ylim(-0.5, len(modes) - 0.5)
    axes[3].grid(alpha=0.3)
    axes[3].set_ylabel("mode")
    axes[3].set_xlabel("time in attempt [s] (red: shield override)")
    a = run.records[lane]
    fig.suptitle(f"slot {a.slot} pose {a.pose}: {OUTCOMES[a.outcome]}, {a.overrides} override "
                 "ticks")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def save_gif(run: EvalRun, lane: int, out: Path, every_ticks: int = 6) -> Path:
    """Animated top-down GIF of one attempt (5 frames per second of sim time by default)."""
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Polygon as Poly

    res = run.results[0]
    assert res.traj is not None
    tr = res.traj[:, lane]
    p = VehicleParams()
    world = res.world
    fig, ax = plt.subplots(figsize=(5, 6))
    _draw_lot(ax, world.lot, world.obstacles[lane])
    tx, ty = world.target_xy[lane]
    ax.set_xlim(tx - 14 if tx > world.lot.aisle_x_m else tx - 6,
                tx + 6 if tx > world.lot.aisle_x_m else tx + 14)
    ax.set_ylim(ty - 11, ty + 11)
    ego = Poly(np.zeros((4, 2)), closed=True, color="tab:blue")
    ax.add_patch(ego)
    (path_line,) = ax.plot([], [], "b-", lw=0.8)
    frames = [*range(0, len(tr), every_ticks), len(tr) - 1]

    def draw(k: int):
        x, y, yaw = tr[k]
        ego.set_xy(rect_corners(x + p.box_offset_x_m * np.cos(yaw),
                                y + p.box_offset_x_m * np.sin(yaw), yaw,
                                p.half_length_m, p.half_width_m))
        path_line.set_data(tr[: k + 1, 0], tr[: k + 1, 1])
        ax.set_title(f"t = {(k + 1) / 30:.1f} s")
        return ego, path_line

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(out, writer=PillowWriter(fps=30 // every_ticks))
    plt.close(fig)
    return out


def plot_command(args: argparse.Namespace) -> list[Path]:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lot = load_lot()
    written: list[Path] = []
    if args.what in ("lot", "all"):
        if args.run:
            data = np.load(args.run)
            traj, oc = data["traj"], data["outcome"]
        else:
            from sim.cli import load_policy_factory

            run = evaluate(load_policy_factory(args.policy),
                           EvalConfig(rounds=1, shield=None if args.shield == "none"
                                      else args.shield, reset_shield_per_attempt=True,
                                      progress=False), lot, record_traj=True)
            traj = np.concatenate([r.traj.transpose(1, 0, 2) for r in run.results
                                   if r.traj is not None])
            oc = np.array([r.outcome for r in run.records])
        written.append(plot_lot(traj, oc, out / "lot_trajectories.png", lot))
    if args.what in ("controls", "gif", "all"):
        run = _single(args.policy, args.shield, args.slot, args.pose, lot)
        lane = len(run.records) - 1
        if args.what in ("controls", "all"):
            from sim.shield import spec_modes

            modes = spec_modes("default" if args.shield == "none" else args.shield)
            written.append(plot_controls(run, lane, out / f"controls_{args.slot}_{args.pose}.png", modes))
        if args.what in ("gif", "all"):
            written.append(save_gif(run, lane, out / f"attempt_{args.slot}_{args.pose}.gif"))
    return written
