"""Pillow frames, GIF and MP4 of a run (runtime/frames.py), on a hand-made trace.

``synthetic_trace()`` is shared with test_replay.py and test_plots.py: six robots for 40 ticks
in open1, with known positions and LEDs (headings all up, so the heading notch stays off the
pixels the tests read)::

    r0  (4.0, 1.0)            Alpha  red
    r1  (2.5 + 0.05 t, 2.5)   Alpha  red (t < 20); Beta green from t = 20 (fires x)
    r2  (5.5, 3.0)            Beta white (t < 5); Gamma white from t = 5 (fires y)
    r3  (6.0, 1.0)            Beta   red_yellow
    r4  (3.0, 0.6)            Beta   dashed_magenta; failed from t = 30
    r5  (7.0, 2.0)            Alpha  black

A path formed at tick 25: (1.2, 2.0) (3.0, 3.2) (5.0, 3.5) (6.6, 3.2).
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from PIL import Image

from fsmlang import palette
from runtime.sim.arena import load_arena
from runtime.sim.trace import Trace, TraceWriter, load_trace
from runtime.view import frames as fr
from runtime.view.picture import image_size, world_to_pixel

T, N = 40, 6
PATH = [[1.2, 2.0], [3.0, 3.2], [5.0, 3.5], [6.6, 3.2]]
C = palette.COLOUR_INDEX


def synthetic_trace(records: int = T, arena_file: str | None = None) -> Trace:
    t = np.arange(records)
    pos = np.zeros((records, N, 2), np.float32)
    pos[:, 0] = (4.0, 1.0)
    pos[:, 1, 0] = 2.5 + 0.05 * t
    pos[:, 1, 1] = 2.5
    pos[:, 2] = (5.5, 3.0)
    pos[:, 3] = (6.0, 1.0)
    pos[:, 4] = (3.0, 0.6)
    pos[:, 5] = (7.0, 2.0)
    state = np.zeros((records, N), np.int16)
    state[:, 1] = np.where(t < 20, 0, 1)
    state[:, 2] = np.where(t < 5, 1, 2)
    state[:, 3] = 1
    state[:, 4] = 1
    led = np.zeros((records, N), np.int16)
    led[:, 0] = C["red"]
    led[:, 1] = np.where(t < 20, C["red"], C["green"])
    led[:, 2] = C["white"]
    led[:, 3] = C["red_yellow"]
    led[:, 4] = C["dashed_magenta"]
    led[:, 5] = C["black"]
    alive = np.ones((records, N), bool)
    alive[30:, 4] = False
    fired = np.full((records, N), -1, np.int16)
    if records > 20:
        fired[20, 1] = 0
    if records > 5:
        fired[5, 2] = 1
    arena = load_arena("open1")
    length = sum(math.dist(a, b) for a, b in zip(PATH[:-1], PATH[1:]))
    meta = {
        "format": "fsmlang-trace/1", "behavior": "synthetic", "arena": "open1",
        "arena_file": arena.source_path if arena_file is None else arena_file,
        "seed": 7, "robots": N, "tick_seconds": 0.1,
        "states": ["Alpha", "Beta", "Gamma"], "labels": ["x", "y"],
        "colours": list(palette.COLOURS), "landmarks": list(palette.LANDMARKS),
        "summary": {"behavior": "synthetic", "arena": "open1", "robots": N, "seed": 7,
                    "ticks": records, "formed": True, "formation_tick": 25,
                    "path_length_m": length, "path": PATH},
    }
    return Trace(position=pos, heading=np.full((records, N), np.pi / 2, np.float32),
                 state=state, led=led, alive=alive, fired=fired, tick=t.astype(np.int64), meta=meta)


def close(a, b, tol=8) -> bool:
    return all(abs(int(x) - int(y)) <= tol for x, y in zip(a[:3], b[:3]))


def pixel(img: Image.Image, xy) -> tuple:
    return img.getpixel((int(round(xy[0])), int(round(xy[1]))))


RED, GREEN, WHITE = palette.rgb("red"), palette.rgb("green"), palette.rgb("white")


# --------------------------------------------------------------------------- helpers


def test_frame_indices():
    idx, k = fr.frame_indices(40)
    assert k == 1 and list(idx) == list(range(40))
    idx, k = fr.frame_indices(40, every=5)
    assert k == 5 and list(idx) == [0, 5, 10, 15, 20, 25, 30, 35, 39]
    idx, k = fr.frame_indices(40, max_frames=10)
    assert len(idx) <= 10 and idx[0] == 0 and idx[-1] == 39 and k == 5
    for n in (1, 2, 3000, 3001, 29999, 30000):
        idx, k = fr.frame_indices(n, max_frames=3000)
        assert len(idx) <= 3000 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)
    with pytest.raises(fr.TraceError):
        fr.frame_indices(0)


def test_state_colours_and_transitions():
    tr = synthetic_trace()
    assert fr.state_colours(tr) == ["red", "red_yellow", "white"]
    assert fr.label_transitions(tr) == [("Alpha", "Beta"), ("Beta", "Gamma")]
    # declared edges, when the trace has them, win over what the records suggest
    tr.meta["transitions"] = [["Alpha, Gamma", "Beta"], ["Beta", "Gamma"]]
    assert fr.label_transitions(tr) == [("Alpha, Gamma", "Beta"), ("Beta", "Gamma")]
    del tr.meta["transitions"]
    tr.meta["states"].append("Never")
    assert fr.state_colours(tr)[-1] is None


def test_led_styles():
    assert fr.led_style("red") == {"fill": RED, "ring": None, "dashed": False}
    assert fr.led_style("red_yellow") == {"fill": RED, "ring": palette.rgb("yellow"), "dashed": False}
    assert fr.led_style("dashed_magenta")["dashed"] is True


def test_arena_falls_back_to_the_name(tmp_path):
    tr = synthetic_trace(arena_file=str(tmp_path / "moved.toml"))
    assert fr.trace_arena(tr).name == "open1"
    tr.meta["arena"] = "no-such-arena"
    with pytest.raises(fr.TraceError, match="cannot find the trace's arena"):
        fr.trace_arena(tr)


def test_trace_path_or_object(tmp_path):
    tr = synthetic_trace()
    w = TraceWriter()
    for i in range(T):
        w.record(int(tr.tick[i]), tr.position[i], tr.heading[i], tr.state[i], tr.led[i],
                 tr.alive[i], tr.fired[i])
    w.save(tmp_path / "t.npz", tr.meta)
    loaded = fr.as_trace(tmp_path / "t.npz")
    assert np.array_equal(loaded.position, tr.position) and loaded.meta == load_trace(tmp_path / "t.npz").meta
    with pytest.raises(fr.TraceError):
        fr.as_trace(tmp_path / "missing.npz")


# --------------------------------------------------------------------------- frames


def test_frame_pixels(tmp_path):
    tr = synthetic_trace()
    out = fr.save_frame_png(tr, 35, tmp_path / "f.png", scale=100)
    img = Image.open(out).convert("RGB")
    r = fr.FrameRenderer(tr, 100)
    w, h = image_size(r.arena, 100)
    assert img.size == r.size and img.width == w and img.height > h  # legend strip below
    arena = r.arena
    at = lambda xy: pixel(img, world_to_pixel(arena, xy, 100))  # noqa: E731
    rad = fr.ROBOT_RADIUS * 100
    assert close(at((4.0, 1.0)), RED)
    assert close(at((2.5 + 0.05 * 35, 2.5)), GREEN)
    assert close(at((5.5, 3.0)), WHITE)
    c3 = world_to_pixel(arena, (6.0, 1.0), 100)
    assert close(pixel(img, c3), RED)                                     # red_yellow: red core
    assert close(pixel(img, (c3[0] + 0.8 * rad, c3[1])), palette.rgb("yellow"))  # yellow ring
    c4 = world_to_pixel(arena, (3.0, 0.6), 100)
    assert close(pixel(img, (c4[0] + 0.5 * rad, c4[1])), fr.DEAD_FILL)  # r4 failed at 30
    assert close(at((7.0, 2.0)), (0, 0, 0))
    assert close(at((4.0, 3.35)), fr.PATH_COLOUR)                       # path formed at 25
    early = fr.render_frame(tr, 10, scale=100)
    assert close(pixel(early, world_to_pixel(arena, (4.0, 3.35), 100)), (250, 250, 250))
    assert close(pixel(early, (c4[0] + 0.5 * rad, c4[1])), palette.rgb("dashed_magenta"))
    assert close(pixel(early, world_to_pixel(arena, (2.5 + 0.05 * 10, 2.5), 100)), RED)
    with pytest.raises(IndexError):
        fr.render_frame(tr, 40)


def test_gif_frames_and_pixels(tmp_path):
    tr = synthetic_trace()
    out = fr.write_gif(tr, tmp_path / "run.gif", fps=10, every=5, scale=60)
    r = fr.FrameRenderer(tr, 60)
    with Image.open(out) as gif:
        assert gif.n_frames == 9  # records 0, 5, ..., 35 and the last, 39
        assert gif.size == r.size
        assert gif.info.get("duration") == 100
        gif.seek(5)  # record 25
        img = gif.convert("RGB")
    assert close(pixel(img, r.pixel_of(25, 1)), GREEN, tol=4)
    assert close(pixel(img, r.pixel_of(25, 0)), RED, tol=4)
    assert close(pixel(img, r.pixel_of(25, 2)), WHITE, tol=4)


def test_gif_default_stride_caps_frames(tmp_path):
    out = fr.write_gif(synthetic_trace(), tmp_path / "run.gif", max_frames=10, scale=30)
    with Image.open(out) as gif:
        assert gif.n_frames <= 10


def test_mp4(tmp_path):
    ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the video extra (imageio-ffmpeg) is not installed")
    tr = synthetic_trace()
    out = fr.write_mp4(tr, tmp_path / "run.mp4", fps=10, every=2, scale=100)
    r = fr.FrameRenderer(tr, 100)
    reader = ffmpeg.read_frames(str(out))
    info = next(reader)
    W, H = info["size"]
    assert W % 16 == 0 and H % 16 == 0 and W >= r.size[0] and H >= r.size[1]
    frames = [np.frombuffer(f, np.uint8).reshape(H, W, 3) for f in reader]
    assert len(frames) == 21  # records 0, 2, ..., 38 and the last, 39
    img = Image.fromarray(frames[15])  # record 30
    assert close(pixel(img, r.pixel_of(30, 1)), GREEN, tol=40)
    assert close(pixel(img, r.pixel_of(30, 0)), RED, tol=40)


def test_mp4_without_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(fr.MissingExtraError, match=r"pip install 'fsmlang\[video\]'"):
        fr.write_mp4(synthetic_trace(), tmp_path / "run.mp4")


def test_write_replay_by_suffix(tmp_path):
    from runtime.view.replay import write_replay

    tr = synthetic_trace()
    assert write_replay(tr, tmp_path / "a.gif", every=10, scale=30).stat().st_size > 0
    assert Image.open(write_replay(tr, tmp_path / "a.png", scale=30)).size == fr.FrameRenderer(tr, 30).size
    with pytest.raises(ValueError, match="gif"):
        write_replay(tr, tmp_path / "a.avi")


# --------------------------------------------------------------------------- items and floor


def items_trace() -> Trace:
    """Two robots in the foraging arena for 3 records; three food items: item 0 on the floor at
    (2, 2), item 1 carried by robot 1 (at (3, 1)), item 2 gone from record 1 on."""
    tr = synthetic_trace(3, arena_file="")
    tr.meta = dict(tr.meta, arena="foraging", arena_file=None, summary={"ticks": 3},
                   items=[{"name": "food", "radius": 0.1, "grey": 0.0, "rgb": [0, 0, 0]}])
    tr.position = tr.position[:, :2].copy()
    tr.position[:, 0] = (0.5, 3.0)
    tr.position[:, 1] = (3.0, 1.0)
    for k in ("heading", "state", "led", "alive", "fired"):
        setattr(tr, k, getattr(tr, k)[:, :2].copy())
    tr.led[:] = C["green"]
    tr.item_kind = np.zeros(3, np.int16)
    tr.item_position = np.array([[[2.0, 2.0], [3.0, 1.0], [3.5, 3.5]]] * 3, np.float32)
    tr.item_holder = np.array([[-1, 1, -1], [-1, 1, -2], [-1, 1, -2]], np.int32)
    tr.item_delivered = np.array([[0], [1], [1]], np.int32)
    return tr


def test_items_and_floor_in_frames(tmp_path):
    tr = items_trace()
    path = tmp_path / "items.npz"
    tr.save(path)
    back = load_trace(path)
    assert back.item_holder.tolist() == tr.item_holder.tolist() and back.meta["items"][0]["name"] == "food"
    r = fr.FrameRenderer(back, scale=100)
    a = load_arena("foraging")
    img0, img1 = r.render(0), r.render(1)
    at = lambda img, xy: pixel(img, world_to_pixel(a, xy, 100))  # noqa: E731
    assert at(img0, (2.0, 2.0)) == (0, 0, 0)  # food on the floor: a black disc
    assert at(img0, (3.5, 3.5)) == (0, 0, 0) and close(at(img1, (3.5, 3.5)), (250, 250, 250), 2)  # gone
    assert at(img0, (3.0, 1.0)) == (0, 0, 0)  # carried: a black dot on the robot's centre
    assert close(at(img0, (3.0 + 0.07, 1.0)), GREEN)  # the robot around it
    assert at(img0, (0.5, 1.0)) == (170, 210, 250)  # the nest strip
    assert at(img0, (0.0, 0.5)) == (255, 220, 0)  # a light on the west wall


def test_floor_patches_drawn_in_their_grey():
    from runtime.view.picture import render_arena

    a = load_arena("clustering")
    img = render_arena(a, 50)
    assert pixel(img, world_to_pixel(a, (2.0, 2.0), 50)) == (204, 204, 204)  # grey 0.8
    b = load_arena("aggregation")
    img = render_arena(b, 50)
    assert pixel(img, world_to_pixel(b, (1.2, 2.8), 50)) == (0, 0, 0)


def test_replay_data_carries_items_metrics_and_the_floor():
    from runtime.view.replay import replay_data

    tr = items_trace()
    tr.meta["metrics"] = ["energy"]
    tr.metrics = np.array([[0.0], [990.0], [980.0]])
    doc = replay_data(tr)
    assert doc["arena"]["goal"] is None and len(doc["arena"]["lights"]) == 4
    assert doc["items"]["count"] == 3 and doc["items"]["kinds"][0]["fill"] == "#000000"
    assert doc["metrics"]["names"] == ["energy"]
    assert replay_data(synthetic_trace())["items"] is None
