"""The figures a person reads (issue 22 item 6): chattering flagged with its remedy, bands labelled, titles that
fit. Checked on synthetic runs whose measures are computed by hand, and on the rendered PNG's pixels."""
from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np

from firmware_sim import plots
from firmware_sim.loop import ClosedLoop


def _run(tau: np.ndarray, dt: float = 0.002) -> ClosedLoop:
    n_samples, n = tau.shape
    t = np.arange(n_samples) * dt
    z = np.zeros((n_samples, n))
    return ClosedLoop(t, 0.1 * np.exp(-t)[:, None] + z, z, z, z, z, tau)


T = np.arange(2001) * 0.002  # 4 s at 2 ms
SMOOTH = np.stack([10 * np.sin(2 * np.pi * 0.5 * T)], axis=1)  # 10 N m at 0.5 Hz
# the same plus a sign term flipping +-2 N m every sample: its total variation per second is 4 N m per sample
# at 500 samples/s = 2000 N m/s, against the sine's 4 * 10 N m * 0.5 Hz = 20 N m/s
CHATTERING = SMOOTH + 2.0 * np.where(np.arange(len(T)) % 2 == 0, 1.0, -1.0)[:, None]


def test_chatter_measure_matches_hand_values():
    smooth, rough = plots.chatter(_run(SMOOTH)), plots.chatter(_run(CHATTERING))
    # total variation of 10 sin(pi t) over 4 s is 4 swings of 2 x 10 N m = 80 N m, i.e. 20 N m/s; sampling a
    # sine at 1000 samples per period loses less than 1e-5 of it
    assert abs(smooth.variation - 20.0) < 1e-3 * 20
    assert smooth.ratio < 1.01 and not smooth.chatters  # the 10-sample average of a slow sine is the sine
    # each interval is 4 N m +- the sine's increment (at most 0.063 N m, so the flip sets the sign): the
    # increments enter with alternating signs and cancel to within a few increments, leaving 2000 intervals of
    # 4 N m over 4 s = 2000 N m/s
    assert abs(rough.variation - 2000.0) < 1.0
    # the average of 10 alternating samples cancels the flip exactly, so the ratio is about 2000/20
    assert rough.chatters and 90 < rough.ratio < 110


def test_torque_figure_names_the_chattering_run_and_the_remedy(tmp_path):
    flagged = plots.torques({"exact": _run(SMOOTH), "robust": _run(CHATTERING)}, tmp_path / "t.png", "torques")
    assert flagged == ["robust"]
    assert plots.torques({"exact": _run(SMOOTH)}, tmp_path / "s.png", "torques") == []
    # the footnote is drawn only on the chattering figure: its bottom strip has red text, the other's is white
    strip = lambda p: mpimg.imread(p)[-40:, :, :3]  # noqa: E731
    red = lambda a: ((a[..., 0] > 0.5) & (a[..., 1] < 0.4) & (a[..., 2] < 0.4)).sum()  # noqa: E731
    assert red(strip(tmp_path / "t.png")) > 100 and red(strip(tmp_path / "s.png")) == 0


def test_remedy_follows_the_law():
    class Sign:  # a robust law with the sign term
        boundary_layer = None

    class Layer:
        boundary_layer = 0.05

    assert "--boundary-layer" in plots.remedy(Sign())
    assert "wider than 0.05" in plots.remedy(Layer())
    assert "velocity-filter" in plots.remedy(object())  # an exact law has no robust term to smooth


def test_long_titles_wrap_inside_the_figure(tmp_path):
    """The paper's longest title ran off the right edge at one line. Rendered, the figure's outermost pixel
    columns must stay background (white) in the title's rows."""
    title = ("Fig. 2: desired (dashed) and actual, simplified model, T_s = 2 ms (largest stable), "
             "and more words so that it would run off any 7 in figure")
    plots.error({"robust": _run(SMOOTH)}, 0, tmp_path / "e.png", title)
    img = mpimg.imread(tmp_path / "e.png")[:, :, :3]
    top = img[:60]
    assert (top[:, :4] > 0.95).all() and (top[:, -4:] > 0.95).all()
    plots.trajectory(_run(SMOOTH), tmp_path / "q.png", title)
    top = mpimg.imread(tmp_path / "q.png")[:60, :, :3]
    assert (top[:, :4] > 0.95).all() and (top[:, -4:] > 0.95).all()


def test_error_band_is_labelled(tmp_path, monkeypatch):
    """The grey band of the error plots carries a legend entry naming it (it was unlabelled)."""
    seen = {}
    real_legend = plots.plt.Axes.legend

    def legend(ax, *a, **k):
        seen["labels"] = [h.get_label() for h in ax.get_legend_handles_labels()[0]]
        return real_legend(ax, *a, **k)

    monkeypatch.setattr(plots.plt.Axes, "legend", legend)
    plots.error({"robust": _run(SMOOTH)}, 0, tmp_path / "e.png", "q_e1", band=0.01)
    assert seen["labels"] == ["robust", "tolerance: |q_e| ≤ 0.01 rad"]
    plots.error({"robust": _run(SMOOTH)}, 0, tmp_path / "l.png", "|q_e1|", band=1e-3, log=True, band_label="converged below")
    assert seen["labels"] == ["robust", "converged below 0.001 rad"]
