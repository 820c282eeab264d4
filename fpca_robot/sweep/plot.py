"""The sweep figure: where in the coefficient plane motions pass which checks.

Left: the plane of the first two coefficients in standard deviations, the training clips'
scores coloured by family, the grid points numbered and coloured by the number of failed
hard checks, each labelled with the letters of the hard checks it fails (the key is in the
legend). Right: every check (rows) at every point (columns): passed, failed hard check,
failed soft check. A sweep over more than two coefficients shows, at each location of
the plane, the worst point there.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from fpca_robot.fileio import atomic_path
from fpca_robot.sweep.run import SweepResult

__all__ = ["check_letters", "plot_sweep"]

_LETTERS = {"position_limit": "P", "velocity_limit": "V", "acceleration_limit": "A",
            "self_collision": "C", "floor_penetration": "F", "foot_skating": "S",
            "zmp_support": "Z", "zmp_outside": "O", "joint_torque": "T",
            "physics_upright": "U", "physics_tracking_rmse": "R", "physics_max_tilt": "L"}


def check_letters(names: list[str]) -> dict[str, str]:
    """A distinct one-letter code per check name (known checks keep theirs)."""
    out: dict[str, str] = {}
    spare = iter("BDEGHIJKMNQWXY0123456789")
    for name in names:
        code = _LETTERS.get(name)
        if code is None or code in out.values():
            code = next(c for c in spare if c not in out.values())
        out[name] = code
    return out


def _family(name: str) -> str:
    stem = Path(name).stem
    return re.sub(r"[_-]?\d+$", "", stem) or stem


def _plane(ax: Any, result: SweepResult, letters: dict[str, str], hard: list[str]) -> Any:
    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm

    sd = np.array([p.sd[:2] for p in result.points]).reshape(-1, min(2, result.grid.k))
    if sd.shape[1] == 1:
        sd = np.hstack([sd, np.zeros((sd.shape[0], 1))])
    clips = result.scores_sd[:, :2] if result.scores_sd.shape[1] >= 2 else \
        np.hstack([result.scores_sd, np.zeros((result.scores_sd.shape[0], 1))])
    fams = [_family(n) for n in result.clip_names]
    for i, fam in enumerate(dict.fromkeys(fams)):
        sel = np.array([f == fam for f in fams])
        ax.scatter(clips[sel, 0], clips[sel, 1], s=18, color=f"C{i % 10}", alpha=0.8,
                   label=f"clips: {fam}", zorder=3, edgecolors="none")
    n_fail = np.array([len(p.hard_failures) if p.error is None else len(hard) + 1
                       for p in result.points])
    worst: dict[tuple[float, float], int] = {}
    for i, key in enumerate(map(tuple, sd.round(9))):
        if key not in worst or n_fail[i] > n_fail[worst[key]]:
            worst[key] = i
    shown = sorted(worst.values())
    cmap = colormaps["RdYlGn_r"]
    top = max(len(hard), 1) + 1
    norm = BoundaryNorm(np.arange(-0.5, top + 0.5), cmap.N)
    sc = ax.scatter(sd[shown, 0], sd[shown, 1], c=n_fail[shown], cmap=cmap, norm=norm,
                    s=150, marker="s", edgecolors="black", linewidths=0.8, zorder=4)
    for i in shown:
        p = result.points[i]
        code = "!" if p.error is not None else \
            "".join(letters[n] for n in p.hard_failures) or "ok"
        ax.annotate(f"{p.index}: {code}", (sd[i, 0], sd[i, 1]), textcoords="offset points",
                    xytext=(9, 6), fontsize=7, zorder=5)
    for name in hard:
        ax.plot([], [], " ", label=f"{letters[name]} = {name}")
    if any(p.error is not None for p in result.points):
        ax.plot([], [], " ", label="! = could not synthesize")
    ax.axhline(0, color="gray", lw=0.6)
    ax.axvline(0, color="gray", lw=0.6)
    ax.set_xlabel(r"$\alpha_1 / \sqrt{\lambda_1}$")
    if result.grid.k >= 2:
        ax.set_ylabel(r"$\alpha_2 / \sqrt{\lambda_2}$")
    else:
        ax.set_ylim(-1.0, 1.0)
        ax.set_yticks([])
    passed = sum(p.passed for p in result.points)
    extra = (f"; {result.grid.k} coefficients: the worst point at each location"
             if result.grid.k > 2 else "")
    ax.set_title(f"{passed}/{len(result.points)} points pass every hard check "
                 f"({result.kind} model, robot {result.robot}{extra})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.margins(0.14)
    ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3,
              framealpha=0.9, title="training clips; letters: the hard checks failed",
              title_fontsize=7)
    return sc


def _matrix(ax: Any, result: SweepResult, names: list[str], hard: set[str]) -> None:
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    if not names:
        ax.text(0.5, 0.5, "no point could be validated", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
        return
    # 0 passed, 1 soft failure, 2 hard failure, 3 not evaluated.
    cells = np.full((len(names), len(result.points)), 3)
    for j, p in enumerate(result.points):
        for c in p.checks:
            r = names.index(c["name"])
            cells[r, j] = 0 if c["passed"] else (2 if c["name"] in hard else 1)
    cmap = ListedColormap(["#4daf4a", "#ffbf3f", "#e41a1c", "#bbbbbb"])
    ax.imshow(cells, cmap=cmap, vmin=-0.5, vmax=3.5, aspect="auto", interpolation="nearest")
    ax.set_yticks(range(len(names)),
                  [f"{n} ({'hard' if n in hard else 'soft'})" for n in names], fontsize=7)
    step = max(1, len(result.points) // 24)
    ax.set_xticks(range(0, len(result.points), step),
                  [str(result.points[j].index) for j in range(0, len(result.points), step)],
                  fontsize=7)
    ax.set_xlabel("point")
    ax.set_title("checks at each point", fontsize=9)
    ax.legend(handles=[Patch(color="#4daf4a", label="pass"),
                       Patch(color="#ffbf3f", label="soft fail"),
                       Patch(color="#e41a1c", label="hard fail"),
                       Patch(color="#bbbbbb", label="not run")],
              fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4)


def plot_sweep(result: SweepResult, out_path: str | os.PathLike[str]) -> Path:
    """Write the sweep figure as a PNG (atomically); returns the path."""
    from matplotlib.figure import Figure

    names = [c["name"] for c in result.check_meta]
    hard = [c["name"] for c in result.check_meta if c["hard"]]
    letters = check_letters(names)
    fig = Figure(figsize=(13.0, 6.4), layout="constrained")
    left, right = fig.subplots(1, 2, width_ratios=[1.25, 1.0])
    sc = _plane(left, result, letters, hard)
    fig.colorbar(sc, ax=left, label="failed hard checks", location="right", pad=0.01,
                 shrink=0.8, ticks=range(0, max(len(hard), 1) + 2))
    _matrix(right, result, names, set(hard))
    target = Path(out_path)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return target
