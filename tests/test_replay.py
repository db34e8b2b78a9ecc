"""The HTML replay (runtime/replay.py): the page's data, and the page in a real headless browser.

The browser tests need Debian's chromium (``apt-get install chromium``; FSMLANG_CHROMIUM names
another binary) and the ``playwright`` Python package (``pip install playwright``; its own
browser download is never used). Without either they skip, saying which is missing.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_frames import PATH, close, synthetic_trace  # noqa: E402

from fsmlang import palette  # noqa: E402
from runtime.view import frames as fr  # noqa: E402
from runtime.view.replay import render_html, replay_data, write_html  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RED, GREEN, WHITE = palette.rgb("red"), palette.rgb("green"), palette.rgb("white")


def _blend(fg, bg, alpha):
    return tuple(round(alpha * f + (1 - alpha) * b) for f, b in zip(fg, bg))


# --------------------------------------------------------------------------- no browser


def test_page_is_self_contained(tmp_path):
    out = write_html(synthetic_trace(), tmp_path / "run.html")
    html = out.read_text()
    assert html.startswith("<!DOCTYPE html>")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html)
    assert "<script src" not in html and "@import" not in html and "url(" not in html
    assert "<title>replay: synthetic @ open1, seed 7</title>" in html


def test_embedded_data_round_trips():
    tr = synthetic_trace()
    d = replay_data(tr)
    assert d["frames"] == 40 and d["tick_stride"] == 1 and d["pos_type"] == "i2"
    pos = np.frombuffer(base64.b64decode(d["pos"]), "<i2").reshape(40, 6, 2) / 1000
    assert np.abs(pos - tr.position).max() <= 0.0005
    led = np.frombuffer(base64.b64decode(d["led"]), "u1").reshape(40, 6)
    assert led[35, 4] == 255 and led[0, 3] == palette.COLOUR_INDEX["red_yellow"]
    cum = np.frombuffer(base64.b64decode(d["fired_cum"]), "<i4").reshape(40, 2)
    assert cum[19].tolist() == [0, 1] and cum[20].tolist() == [1, 1]
    assert d["path"] == PATH and d["meta"]["formation_tick"] == 25
    assert d["arena"]["name"] == "open1" and d["arena"]["width"] == 8.0
    assert d["meta"]["label_transitions"] == [["Alpha", "Beta"], ["Beta", "Gamma"]]
    assert d["style"]["state_colour_names"] == ["red", "red_yellow", "white"]


def test_subsampling_and_no_path():
    tr = synthetic_trace()
    tr.meta["summary"].update(formed=False, formation_tick=None, path=[], path_length_m=None)
    d = replay_data(tr, max_frames=10)
    assert d["frames"] <= 10 and d["tick_stride"] == 5 and d["path"] == []
    recs = np.frombuffer(base64.b64decode(d["records"]), "<i4")
    assert recs[0] == 0 and recs[-1] == 39


def test_script_breaking_names_are_escaped():
    tr = synthetic_trace()
    tr.meta["states"][0] = "</script><b>x"
    html = render_html(tr)
    assert "</script><b>" not in html.split('id="trace-data">', 1)[1].split("</script>", 1)[0]


# --------------------------------------------------------------------------- browser


def _chromium() -> str | None:
    for c in (os.environ.get("FSMLANG_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
              shutil.which("chromium-browser")):
        if c and Path(c).is_file():
            return c
    return None


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed (pip install playwright)")
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        yield b
        b.close()


class Page:
    def __init__(self, browser, url: str, width: int = 1200, height: int = 700):
        self.errors: list[str] = []
        self.ctx = browser.new_context(viewport={"width": width, "height": height}, device_scale_factor=1)
        self.page = self.ctx.new_page()
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(url)
        self.page.wait_for_selector("html[data-rendered=true]", state="attached", timeout=10000)

    def js(self, expr: str, arg=None):
        return self.page.evaluate(expr, arg)

    def rgb_at(self, xy) -> tuple:
        return tuple(self.js("""([x, y]) => Array.from(document.getElementById('view')
            .getContext('2d').getImageData(Math.round(x), Math.round(y), 1, 1).data)""", list(xy)))

    def robot_rgb(self, i: int, dx: float = 0.0) -> tuple:
        x, y = self.js(f"replay.pixelOf({i})")
        return self.rgb_at((x + dx * self.js("replay.radiusPx"), y))

    def close(self):
        self.ctx.close()


@pytest.fixture(scope="module")
def synthetic_url(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay") / "run.html"
    write_html(synthetic_trace(), out)
    return out.as_uri()


def test_loads_without_errors(browser, synthetic_url):
    p = Page(browser, synthetic_url)
    try:
        assert p.errors == []
        assert p.page.title() == "replay: synthetic @ open1, seed 7"
        assert p.js("[replay.frame, replay.frames, replay.playing]") == [0, 40, False]
        assert p.page.locator("#note").is_hidden()  # every tick shown
        assert "formed at tick 25" in p.page.locator("#pathinfo").inner_text()
        states = p.page.locator("#states").inner_text()
        assert re.search(r"Alpha\s+3", states) and re.search(r"Beta\s+3", states)
    finally:
        p.close()


@pytest.mark.slow
def test_playing_advances(browser, synthetic_url):
    p = Page(browser, synthetic_url)
    try:
        p.js("replay.speed = 5; replay.play()")
        assert p.js("replay.playing") is True
        p.page.wait_for_function("replay.frame >= 3", timeout=5000)
        p.js("replay.pause()")
        f = p.js("replay.frame")
        p.page.wait_for_timeout(300)
        assert p.js("replay.frame") == f and p.js("replay.playing") is False
        p.page.click("#playpause")
        p.page.wait_for_function(f"replay.frame > {f}", timeout=5000)
        p.page.click("#playpause")
        assert p.js("replay.playing") is False
        assert p.errors == []
    finally:
        p.close()


@pytest.mark.slow
def test_slider_and_steps_move_the_frame(browser, synthetic_url):
    p = Page(browser, synthetic_url)
    try:
        p.page.locator("#scrub").fill("17")
        assert p.js("replay.frame") == 17
        assert p.page.locator("html").get_attribute("data-frame") == "17"
        p.page.click("#fwd")
        p.page.click("#fwd")
        assert p.js("replay.frame") == 19
        p.page.click("#back")
        assert p.js("replay.frame") == 18
        assert p.page.locator("#scrub").input_value() == "18"
        p.page.keyboard.press("End")
        assert p.js("replay.frame") == 39
        assert p.js("replay.setFrame(1000)") == 39 and p.js("replay.setFrame(-5)") == 0
    finally:
        p.close()


@pytest.mark.slow
def test_frame_parameter_and_pixels(browser, synthetic_url):
    p = Page(browser, synthetic_url + "?frame=35")
    try:
        assert p.js("[replay.frame, replay.playing, replay.recordOf(), replay.tickOf()]") == [35, False, 35, 35]
        assert close(p.robot_rgb(0), RED)
        assert close(p.robot_rgb(1), GREEN)                      # r1 is green from tick 20
        assert close(p.robot_rgb(2), WHITE)
        assert close(p.robot_rgb(3), RED)                        # red_yellow: red core ...
        assert close(p.robot_rgb(3, dx=0.8), palette.rgb("yellow"))  # ... yellow ring
        assert close(p.robot_rgb(4, dx=0.5), fr.DEAD_FILL)       # r4 failed at tick 30
        assert close(p.robot_rgb(5), (0, 0, 0))
        mid = p.js("replay.worldToPixel(4.0, 3.35)")            # on the formed path
        assert close(p.rgb_at(mid), _blend(fr.PATH_COLOUR, (250, 250, 250), 0.85), tol=12)
        assert re.search(r"Alpha\s+2", p.page.locator("#states").inner_text())
        assert re.search(r"failed\s+1", p.page.locator("#states").inner_text())
        # the robot's pixel follows the trace: r1 moved 5 cm a tick
        x35 = p.js("replay.pixelOf(1)")[0]
        p.js("replay.setFrame(10)")
        assert close(p.robot_rgb(1), RED)
        assert close(p.robot_rgb(4, dx=0.5), palette.rgb("dashed_magenta"))
        assert abs((x35 - p.js("replay.pixelOf(1)")[0]) - 25 * 0.05 * p.js("replay.radiusPx") / fr.ROBOT_RADIUS) < 1.5
        assert close(p.rgb_at(mid), (250, 250, 250))             # no path before tick 25
        assert p.errors == []
    finally:
        p.close()


def test_subsampled_page_says_so(browser, tmp_path):
    out = write_html(synthetic_trace(), tmp_path / "sub.html", max_frames=10)
    p = Page(browser, out.as_uri() + "?frame=3")
    try:
        assert p.js("replay.frames") <= 10
        note = p.page.locator("#note")
        assert note.is_visible() and "showing 1 tick in 5" in note.inner_text()
        assert p.js("[replay.frame, replay.tickOf()]") == [3, 15]
        assert close(p.robot_rgb(0), RED)
        assert p.errors == []
    finally:
        p.close()


@pytest.mark.slow
def test_real_run(browser, tmp_path):
    trace = tmp_path / "run.npz"
    r = subprocess.run([sys.executable, "-m", "fsmlang.cli", "simulate", str(ROOT / "behaviors" / "subgoal.fsm"),
                        "--robots", "20", "--max-ticks", "200", "--seed", "3", "--trace", str(trace),
                        "--quiet", "--json"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    tr = fr.as_trace(trace)
    out = write_html(tr, tmp_path / "run.html")
    frame = 150
    p = Page(browser, out.as_uri() + f"?frame={frame}")
    try:
        assert p.errors == []
        assert p.js("replay.frames") == len(tr.tick)
        summary = json.loads(r.stdout)
        assert p.js("replay.data.meta.formed") == bool(summary["formed"])
        for i in range(0, 20, 4):
            want = fr.led_style(tr.meta["colours"][tr.led[frame, i]])["fill"]
            if not tr.alive[frame, i]:
                continue
            # robots touch but do not overlap, so a disc's centre pixel is its own
            assert close(p.robot_rgb(i), want), (i, p.robot_rgb(i), want)
    finally:
        p.close()


# --------------------------------------------------------------------------- CLI glue


def _cli(argv):
    from fsmlang.cli import main

    return main(argv)


def test_cli_replay_and_plot(tmp_path, capsys):
    from runtime.sim.trace import TraceWriter

    tr = synthetic_trace()
    w = TraceWriter()
    for i in range(len(tr.tick)):
        w.record(int(tr.tick[i]), tr.position[i], tr.heading[i], tr.state[i], tr.led[i],
                 tr.alive[i], tr.fired[i])
    w.save(tmp_path / "t.npz", tr.meta)
    npz = str(tmp_path / "t.npz")
    assert _cli(["replay", npz, "-o", str(tmp_path / "r.html"), "--max-frames", "10"]) == 0
    assert replay_data(npz, 10)["frames"] <= 10 and (tmp_path / "r.html").stat().st_size > 1000
    assert _cli(["replay", npz, "-o", str(tmp_path / "r.png"), "--frame", "3", "--scale", "50"]) == 0
    assert _cli(["replay", npz, "-o", str(tmp_path / "r.gif"), "--every", "10", "--scale", "30"]) == 0
    assert _cli(["replay", npz, "-o", str(tmp_path / "r.avi")]) == 2
    assert _cli(["replay", str(tmp_path / "missing.npz"), "-o", str(tmp_path / "m.html")]) == 2
    err = capsys.readouterr().err
    assert "wrote" in err and "error: " in err and ".avi" in err
    pytest.importorskip("matplotlib")
    assert _cli(["plot", npz, "-o", str(tmp_path / "s.png"), "--width", "800", "--height", "400"]) == 0
    from PIL import Image

    assert Image.open(tmp_path / "s.png").size == (800, 400)

    # fsmlang simulate --replay: straight from the TraceWriter, no file in between
    import argparse

    from runtime.cli.replay import draw

    ns = argparse.Namespace(max_frames=None, every=None, fps=None, scale=None)
    assert draw(w.trace(tr.meta), str(tmp_path / "sim.html"), ns) == 0
    assert (tmp_path / "sim.html").read_text().count("fsmlang-replay/1") == 1


@pytest.mark.slow
def test_replay_command_takes_a_screenshot_of_the_viewer(tmp_path):
    import importlib.util
    import shutil
    import subprocess
    import sys

    from fsmlang.cli import main

    if importlib.util.find_spec("playwright") is None or not (shutil.which("chromium") or Path("/usr/bin/chromium").exists()):
        pytest.skip("needs playwright and Debian's chromium")
    trace = tmp_path / "run.npz"
    assert main(["simulate", "behaviors/subgoal.fsm", "--robots", "8", "--max-ticks", "40", "--quiet",
                 "--trace", str(trace)]) == 0
    shot = tmp_path / "shot.png"
    # its own process: this module's other tests hold a Playwright session open
    cli = [sys.executable, "-c", "import sys; from fsmlang.cli import main; sys.exit(main(sys.argv[1:]))"]
    done = subprocess.run(cli + ["replay", str(trace), "-o", str(tmp_path / "run.html"), "--screenshot", str(shot)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["replay", str(trace), "-o", str(tmp_path / "run.gif"), "--screenshot", str(shot)]) == 2
