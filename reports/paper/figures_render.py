"""Drawing for ``make figures`` (reports/paper/figures.py): scenes, a plan over fine-tuning, training curves.

Everything here reads plain data (the scenes JSON that figures.py writes, or the runs' logged curves),
so it is tested on fixtures and re-renders without a model.
"""

from __future__ import annotations

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

PLAN_STYLE = {"backbone": ("tab:red", "Backbone"), "ours": ("tab:blue", "Backbone + Ours")}


def select_scenes(clear_backbone: np.ndarray, clear_ours: np.ndarray, threshold: float, k: int) -> list[int]:
    """The rule that picks Fig. 3's scenes: windows where the backbone's plan collides (clearance <
    ``threshold``) and Ours's does not, by Ours's clearance gain, largest first; where fewer than ``k``
    qualify, the largest gains among the rest follow. Ties go to the earlier window."""
    with np.errstate(invalid="ignore"):  # inf - inf where nobody is around: no gain to rank
        gain = np.nan_to_num(clear_ours - clear_backbone, nan=-np.inf, posinf=-np.inf, neginf=-np.inf)
    flipped = (clear_backbone < threshold) & (clear_ours >= threshold)
    order = sorted(range(len(gain)), key=lambda i: (not flipped[i], -gain[i], i))
    return [i for i in order if np.isfinite(gain[i])][:k]


def _closest(plan: np.ndarray, others: np.ndarray, mask: np.ndarray) -> tuple[int, int, float]:
    """(step, agent, distance) of a plan's closest approach to a present agent."""
    dist = np.linalg.norm(plan[None] - others, axis=-1)  # (N, T)
    dist = np.where(mask, dist, np.inf)
    if not np.isfinite(dist).any():
        return -1, -1, float("inf")
    agent, step = np.unravel_index(np.argmin(dist), dist.shape)
    return int(step), int(agent), float(dist[agent, step])


def draw_scene(ax, scene: dict, thresholds: dict[str, float], plans: dict[str, np.ndarray]) -> None:
    """One window in the ego frame: history, ground truth, the plans, the neighbours with F̂, and the
    evaluation's circles (collision ε around the nearest neighbour at each plan's closest approach,
    success ε around the true endpoint)."""
    hist, fut = np.asarray(scene["ego_hist"]), np.asarray(scene["ego_fut"])
    nbr_hist, nbr_fut = np.asarray(scene["nbr_hist"]), np.asarray(scene["nbr_fut"])
    forecast, mask = np.asarray(scene["forecast"]), np.asarray(scene["nbr_mask"], dtype=bool)
    t_obs = hist.shape[0]
    for j in range(nbr_hist.shape[0]):
        if not mask[j].any():
            continue
        seen = mask[j, :t_obs]
        ax.plot(*nbr_hist[j, seen].T, color="0.55", lw=1.2, label="neighbours (history)")
        if mask[j, t_obs - 1]:
            ax.plot(*forecast[j].T, color="tab:orange", ls="--", lw=1, label="F̂ (forecast)")
        ahead = mask[j, t_obs:]
        ax.plot(*nbr_fut[j, ahead].T, color="0.55", ls=":", lw=1, label="neighbours (true future)")
    ax.plot(*hist.T, color="black", lw=2, marker=".", label="ego history")
    ax.plot(*fut.T, color="tab:green", lw=2, ls="--", label="ego ground truth")
    ax.add_patch(Circle(fut[-1], thresholds["success"], fill=False, color="tab:green", lw=1))
    for name, plan in plans.items():
        color, label = PLAN_STYLE.get(name, ("tab:purple", name))
        ax.plot(*plan.T, color=color, lw=2, marker="o", ms=3, label=label)
        step, agent, dist = _closest(plan, nbr_fut, mask[:, t_obs:])
        if step >= 0:
            hit = dist < thresholds["collision"]
            ax.add_patch(
                Circle(nbr_fut[agent, step], thresholds["collision"], fill=hit, alpha=0.25 if hit else 1,
                       color=color, lw=1, ls="-" if hit else "--")
            )  # fmt: skip
            ax.plot(*plan[step], marker="x", color=color, ms=8)
    # frame the ego's own motion (history, truth, plans) with a margin; far neighbours are clipped, so a
    # wide scene does not shrink the part that decides a collision
    ego = np.concatenate([hist, fut, *plans.values()])
    low, high = ego.min(0), ego.max(0)
    half = max(float((high - low).max()) / 2 * 1.3, 3.0)
    centre = (low + high) / 2
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m, ego frame)")
    ax.set_ylabel("y (m)")
    legend(ax)


def legend(ax, **kwargs) -> None:
    """A legend with each label once (every neighbour draws the same three)."""
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), fontsize=7, loc="best", **kwargs)


def panel_title(p: dict) -> str:
    """A Fig. 3 panel's title: the window, both closest approaches, and a mark where it is not a flip
    (fewer windows flipped than panels, so :func:`select_scenes` fell back to the largest gains)."""
    clear = ", ".join(f"{k} {v:.2f} m" for k, v in p["clearance"].items())
    eps = p["thresholds"]["collision"]
    flip = p["clearance"]["backbone"] < eps <= p["clearance"]["ours"]
    note = "" if flip else f"\nnot a flip: only {p.get('flips', '?')} windows flip at {eps:g} m"
    return f"{p['dataset']}: test window {p['window']}\nclosest approach: {clear}{note}"


def scenes_figure(panels: list[dict], path, title: str) -> None:
    """Fig. 3: one column per chosen scene, one row per data set (``panels``: scene dicts with plans)."""
    rows = sorted({p["dataset"] for p in panels})
    cols = max(sum(p["dataset"] == r for p in panels) for r in rows)
    fig, axes = plt.subplots(len(rows), cols, figsize=(5.2 * cols, 5 * len(rows)), squeeze=False)
    for r, dataset in enumerate(rows):
        mine = [p for p in panels if p["dataset"] == dataset]
        for c in range(cols):
            ax = axes[r, c]
            if c >= len(mine):
                ax.axis("off")
                continue
            p = mine[c]
            draw_scene(ax, p["scene"], p["thresholds"], {k: np.asarray(v) for k, v in p["plans"].items()})
            ax.set_title(panel_title(p), fontsize=9)
    fig.suptitle(textwrap.fill(title, 30 * cols + 20), fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def evolution_figure(
    scene: dict, thresholds: dict, plans: list[tuple[int, np.ndarray]], path, title: str
) -> None:
    """Fig. 4: one scene's plan at successive fine-tuning iterations (0 = the backbone), with the
    closest approach and the endpoint error per iteration beside it."""
    fig, (ax, side) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1.4, 1]})
    cmap = plt.get_cmap("viridis")
    top = max(it for it, _ in plans) or 1
    draw_scene(ax, scene, thresholds, {})
    fut, others = np.asarray(scene["ego_fut"]), np.asarray(scene["nbr_fut"])
    mask = np.asarray(scene["nbr_mask"], dtype=bool)[:, np.asarray(scene["ego_hist"]).shape[0] :]
    clear, err = [], []
    for it, plan in plans:
        ax.plot(*plan.T, color=cmap(it / top), lw=1.8, marker="o", ms=2.5, label=f"iteration {it}")
        clear.append(_closest(plan, others, mask)[2])
        err.append(float(np.linalg.norm(plan[-1] - fut[-1])))
    legend(ax)
    its = [it for it, _ in plans]
    side.plot(its, clear, marker="o", color="tab:red", label="closest approach (m)")
    side.axhline(thresholds["collision"], color="tab:red", ls=":", lw=1, label="collision ε (eval)")
    side.plot(its, err, marker="s", color="tab:green", label="endpoint error (m)")
    side.axhline(thresholds["success"], color="tab:green", ls=":", lw=1, label="success ε (eval)")
    side.set_xlabel("DDPO iteration")
    side.set_ylabel("metres")
    side.legend(fontsize=8)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


CURVE_PANELS = (
    ("train/reward_mean", "R = Σ λ r per plan (train)", "reward"),
    ("thresholds/collision", "collision ε under DT", "ε (m)"),
    ("thresholds/success", "success ε under DT", "ε (m)"),
)


def curves_figure(runs: dict[str, dict[str, pd.DataFrame]], path, smooth: int = 10) -> pd.DataFrame:
    """Reward and DT thresholds over DDPO iterations, mean ± std over seeds, one line per data set.
    ``runs``: dataset -> seed -> the run's logged frame. Returns the plotted values (long format)."""
    fig, axes = plt.subplots(1, len(CURVE_PANELS), figsize=(5.2 * len(CURVE_PANELS), 4))
    rows = []
    for ax, (key, label, unit) in zip(axes, CURVE_PANELS, strict=True):
        for dataset, seeds in runs.items():
            series = [
                df.dropna(subset=[key]).set_index("epoch")[key].rolling(smooth, min_periods=1).mean()
                for df in seeds.values()
                if key in df
            ]
            if not series:
                continue
            frame = pd.concat(series, axis=1)
            mean, std = frame.mean(axis=1), frame.std(axis=1).fillna(0.0)
            ax.plot(mean.index + 1, mean, label=f"{dataset} (n={frame.shape[1]})")
            ax.fill_between(mean.index + 1, mean - std, mean + std, alpha=0.2)
            rows += [
                {
                    "dataset": dataset,
                    "key": key,
                    "iteration": int(i) + 1,
                    "mean": m,
                    "std": s,
                    "n": frame.shape[1],
                }
                for i, m, s in zip(mean.index, mean, std, strict=True)
            ]
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("DDPO iteration")
        ax.set_ylabel(unit)
        if ax.get_lines():
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, f"{key}: not logged by these runs", ha="center", transform=ax.transAxes)
    fig.suptitle(
        f"Backbone + Ours: training reward and dynamic thresholds ({smooth}-iteration mean; band ±1 std)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return pd.DataFrame(rows)
