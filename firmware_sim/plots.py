"""PNG figures of closed-loop runs (matplotlib, Agg backend: no display needed)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .loop import ClosedLoop  # noqa: E402


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def trajectory(run: ClosedLoop, path: Path, title: str) -> None:
    """Desired (dashed) and actual (solid) joint positions."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for j in range(run.q.shape[1]):
        line, = ax.plot(run.t, run.q[:, j], label=f"q{j + 1}")
        ax.plot(run.t, run.qr[:, j], "--", color=line.get_color(), label=f"q{j + 1} desired")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q [rad]")
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    _save(fig, path)


def torques(runs: dict[str, ClosedLoop], path: Path, title: str) -> None:
    """Joint torques of several runs, one panel per joint."""
    n = next(iter(runs.values())).tau.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.2 * n), sharex=True)
    for j, ax in enumerate(axes):
        for label, r in runs.items():
            ax.step(r.t, r.tau[:, j], where="post", label=label, linewidth=0.8)
        ax.set_ylabel(f"tau{j + 1} [N m]")
    axes[0].set_title(title)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("t [s]")
    _save(fig, path)


def error(runs: dict[str, ClosedLoop], joint: int, path: Path, title: str) -> None:
    """Position error of one joint for several runs (the first solid, the others dashed)."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for k, (label, r) in enumerate(runs.items()):
        ax.plot(r.t, r.qe[:, joint], "-" if k == 0 else "--", label=label)
    ax.axhline(0.01, color="grey", linewidth=0.5)
    ax.axhline(-0.01, color="grey", linewidth=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"q_e{joint + 1} [rad]")
    ax.set_title(title)
    ax.legend(fontsize=7)
    _save(fig, path)
