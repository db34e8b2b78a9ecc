"""plot_states (runtime/plots.py) on the hand-made trace of test_frames.py."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_frames import close, synthetic_trace  # noqa: E402

from fsmlang import palette  # noqa: E402
from runtime.view import plots  # noqa: E402
from runtime.view.frames import DEAD_FILL, MissingExtraError  # noqa: E402

needs_mpl = pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None,
                               reason="the plots extra (matplotlib) is not installed")


def test_series():
    tr = synthetic_trace()
    secs, counts, failed = plots.state_series(tr)
    assert secs[0] == 0 and np.isclose(secs[-1], 3.9)
    assert counts[0].tolist() == [3, 3, 0] and counts[35].tolist() == [2, 2, 1]
    assert failed[29] == 0 and failed[35] == 1
    edges, fired = plots.firing_bins(tr, bins=4)
    assert np.allclose(edges, [0, 1, 2, 3, 4])
    assert fired.tolist() == [[0, 1], [0, 0], [1, 0], [0, 0]]  # x at tick 20, y at tick 5


def _png_xy(fig, ax, x, y) -> tuple[int, int]:
    px, py = ax.transData.transform((x, y))
    return int(round(px)), int(round(fig.bbox.height - py))


@needs_mpl
def test_png_size_and_stacked_colours(tmp_path):
    tr = synthetic_trace()
    out = plots.plot_states(tr, tmp_path / "states.png")
    img = Image.open(out).convert("RGB")
    assert img.size == (1000, 600)
    fig = plots.state_figure(tr)
    top = fig.axes[0]
    # at t = 3.5 s: Alpha 2 (red), Beta 2 (red_yellow), Gamma 1 (white), failed 1, stacked
    assert close(img.getpixel(_png_xy(fig, top, 3.45, 1.0)), palette.rgb("red"), tol=3)
    assert close(img.getpixel(_png_xy(fig, top, 3.45, 3.0)), palette.rgb("red_yellow"), tol=3)
    assert close(img.getpixel(_png_xy(fig, top, 3.45, 4.5)), palette.rgb("white"), tol=3)
    r, g, b = img.getpixel(_png_xy(fig, top, 3.45, 5.5))  # failed: hatched grey
    assert abs(r - g) < 6 and abs(g - b) < 6 and 90 < r <= DEAD_FILL[0] + 5
    assert close(img.getpixel(_png_xy(fig, top, 1.0, 5.5)), (255, 255, 255), tol=3)  # Gamma on top: none failed yet
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts[:3] == ["Alpha", "Beta", "Gamma"] and "failed" in texts
    assert "synthetic on open1, seed 7" in fig._suptitle.get_text()
    assert "path formed at 2.5 s" in fig._suptitle.get_text()


@needs_mpl
def test_white_state_has_a_grey_edge():
    fig = plots.state_figure(synthetic_trace())
    polys = fig.axes[0].collections
    gamma = polys[2]  # Alpha, Beta, Gamma, failed
    face = gamma.get_facecolor()[0][:3]
    edge = gamma.get_edgecolor()[0][:3]
    assert np.allclose(face, 1.0) and np.all(np.asarray(edge) < 0.7)


@needs_mpl
def test_custom_size_and_no_firings(tmp_path):
    tr = synthetic_trace()
    tr.fired[:] = -1
    out = plots.plot_states(tr, tmp_path / "s.png", size=(6, 4), dpi=50, title="custom")
    assert Image.open(out).size == (300, 200)


@needs_mpl
@pytest.mark.filterwarnings("error::UserWarning")
def test_one_record_at_a_tick_too_large_for_a_tick_to_show_plots_without_a_warning(tmp_path):
    tr = synthetic_trace(records=1)
    tr.tick[:] = 2**60  # 0.1 s on top of it is lost in the float: the time axis had no width
    assert plots.plot_states(tr, tmp_path / "s.png").exists()


def test_missing_matplotlib(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'fsmlang\[plots\]'"):
        plots.plot_states(synthetic_trace(), tmp_path / "s.png")


@needs_mpl
def test_a_panel_per_declared_metric(tmp_path):
    from fsmlang.cli import main

    tr = synthetic_trace()
    tr.meta["metrics"] = ["delivered", "order"]
    tr.metrics = np.stack([np.floor(np.arange(40) / 10), np.full(40, 0.5)], axis=1)
    tr.metrics[:3, 1] = np.nan  # undefined at first
    fig = plots.state_figure(tr)
    assert len(fig.axes) == 4 and fig.get_size_inches().tolist() == [10.0, 6.0 + 2 * plots.METRIC_PANEL_INCHES]
    line = fig.axes[2].get_lines()[0]
    assert line.get_ydata().tolist()[-1] == 3.0
    texts = [t.get_text() for t in fig.axes[2].texts]
    assert texts == ["delivered\nlast: 3"]
    path = tmp_path / "m.npz"
    tr.save(path)
    out = tmp_path / "m.png"
    assert main(["plot", str(path), "-o", str(out)]) == 0
    assert Image.open(out).size == (1000, 600 + 2 * 140)
