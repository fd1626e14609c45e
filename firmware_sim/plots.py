"""PNG figures of closed-loop runs (matplotlib, Agg backend: no display needed).

Every band is labelled in the legend, titles wrap instead of running off the figure, and a torque plot whose
command chatters says so under the axes, with the remedy the caller names (the boundary layer).
"""
from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .loop import ClosedLoop  # noqa: E402

# characters per title line at the default font on a 7 in wide figure (measured: 80 characters ran past the
# right edge of the paper's Fig. 2 at 12 pt; 10 pt fits about 90)
TITLE_WIDTH = 78
TITLE_SIZE = 10
# A chattering command varies much faster than its own short-term average: the sign term flips it from one
# sample to the next. SMOOTH samples average away that flip and keep the motion's torque (which changes over
# tens of samples at any T_s the loop is stable at); a total variation CHATTER times its average's flags it.
SMOOTH = 10
CHATTER = 3.0
DEFAULT_HINT = "a boundary layer (--boundary-layer EPS, rad/s on s) smooths a sign term's chattering"


def remedy(law) -> str:
    """What smooths `law`'s torque when it chatters: a boundary layer for a sign term, else a wider one or the
    velocity filter (an exact law's feedback passes the measurement's quantization and noise on)."""
    if not hasattr(law, "boundary_layer"):
        return "the feedback passes the measured velocity's quantization and noise on: a lower velocity-filter cutoff smooths it"
    if law.boundary_layer is None:
        return DEFAULT_HINT
    return f"a boundary layer wider than {law.boundary_layer:g} rad/s (--boundary-layer) smooths the robust term further"


def _save(fig, path: Path, footnote: str | None = None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if footnote:
        text = "\n".join(textwrap.wrap(footnote, 100))
        fig.text(0.01, 0.005, text, fontsize=7.5, va="bottom", ha="left", color="firebrick")
        fig.tight_layout(rect=(0, 0.035 * (text.count("\n") + 1), 1, 1))
    else:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _title(ax, title: str) -> None:
    ax.set_title("\n".join(textwrap.wrap(title, TITLE_WIDTH)), fontsize=TITLE_SIZE)


@dataclass(frozen=True)
class Chatter:
    """How much faster a torque record varies than its SMOOTH-sample average (N m/s, summed over joints)."""

    variation: float  # total variation of tau per second
    smooth_variation: float  # the same of its moving average

    @property
    def ratio(self) -> float:
        return self.variation / self.smooth_variation if self.smooth_variation > 0 else (
            float("inf") if self.variation > 0 else 1.0)

    @property
    def chatters(self) -> bool:
        return self.ratio > CHATTER


def chatter(run: ClosedLoop) -> Chatter:
    """The chattering measure of `run`'s torques (tau (N, n), one row per control sample)."""
    tau = np.asarray(run.tau, dtype=float)
    span = float(run.t[-1] - run.t[0]) if len(run.t) > 1 else 0.0
    if span <= 0 or len(tau) <= SMOOTH:
        return Chatter(0.0, 0.0)
    kernel = np.ones(SMOOTH) / SMOOTH
    smooth = np.stack([np.convolve(tau[:, j], kernel, mode="valid") for j in range(tau.shape[1])], axis=1)
    tv = float(np.abs(np.diff(tau, axis=0)).sum()) / span
    tv_smooth = float(np.abs(np.diff(smooth, axis=0)).sum()) / span
    return Chatter(tv, tv_smooth)


def trajectory(run: ClosedLoop, path: Path, title: str) -> None:
    """Desired (dashed) and actual (solid) joint positions."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for j in range(run.q.shape[1]):
        line, = ax.plot(run.t, run.q[:, j], label=f"q{j + 1}")
        ax.plot(run.t, run.qr[:, j], "--", color=line.get_color(), label=f"q{j + 1} desired")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q [rad]")
    _title(ax, title)
    ax.legend(fontsize=7, ncol=2)
    _save(fig, path)


def torques(runs: dict[str, ClosedLoop], path: Path, title: str, hint: str | None = DEFAULT_HINT) -> list[str]:
    """Joint torques of several runs, one panel per joint; returns the labels of the runs that chatter (`chatter`),
    which the figure names under its axes with `hint`, the remedy."""
    n = next(iter(runs.values())).tau.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.2 * n + 0.4), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for j, ax in enumerate(axes):
        for label, r in runs.items():
            ax.step(r.t, r.tau[:, j], where="post", label=label, linewidth=0.8)
        ax.set_ylabel(f"tau{j + 1} [N m]")
    _title(axes[0], title)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("t [s]")
    flagged = [(label, chatter(r)) for label, r in runs.items()]
    flagged = [(label, c) for label, c in flagged if c.chatters]
    note = None
    if flagged:
        what = "; ".join(f"{label}: total variation {c.variation:.3g} N m/s, {c.ratio:.0f}x its {SMOOTH}-sample average's"
                         for label, c in flagged)
        note = f"Chattering ({what})." + (f" Hint: {hint}." if hint else "")
    _save(fig, path, note)
    return [label for label, _ in flagged]


def error(runs: dict[str, ClosedLoop], joint: int, path: Path, title: str, band: float | None = 0.01,
          log: bool = False, band_label: str = "tolerance") -> None:
    """Position error of one joint (rad) for several runs (the first solid, the others dashed), with the band
    |q_e| <= `band` rad shaded and labelled. With `log`, |q_e| on a logarithmic axis and `band` as a line: the
    form in which convergence to a tolerance far below the initial error can be read."""
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for k, (label, r) in enumerate(runs.items()):
        e = r.qe[:, joint]
        if log:
            ax.semilogy(r.t, np.maximum(np.abs(e), 1e-12), "-" if k == 0 else "--", label=label)
        else:
            ax.plot(r.t, e, "-" if k == 0 else "--", label=label)
    if band is not None:
        if log:
            ax.axhline(band, color="grey", linewidth=0.8, linestyle=":", label=f"{band_label} {band:g} rad")
        else:
            ax.axhspan(-band, band, color="grey", alpha=0.2, linewidth=0, label=f"{band_label}: |q_e| ≤ {band:g} rad")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"|q_e{joint + 1}| [rad]" if log else f"q_e{joint + 1} [rad]")
    _title(ax, title)
    ax.legend(fontsize=7)
    _save(fig, path)


def figures(run: ClosedLoop, label: str, out: Path, title: str, hint: str | None, band: float,
            band_label: str = "tolerance", torque_title: str = "joint torques") -> None:
    """A run's figure set into the folder `out`: trajectory.png (q and q_r), torques.png (chattering flagged with
    `hint`, the remedy) and error_qN.png per joint, |q_e| on a log axis against `band` (rad)."""
    out = Path(out)
    trajectory(run, out / "trajectory.png", f"{title}: desired (dashed) and actual")
    torques({label: run}, out / "torques.png", f"{title}: {torque_title}", hint)
    for j in range(run.q.shape[1]):
        error({label: run}, j, out / f"error_q{j + 1}.png", f"{title}: |q_e{j + 1}|", band=band, log=True,
              band_label=band_label)
