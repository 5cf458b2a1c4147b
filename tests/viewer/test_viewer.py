"""The viewer in a real window under Xvfb (each run is a subprocess, so its GL context never
mixes with the test session's EGL one)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from app.paths import SCENE_DIR
from app.settings import RenderSettings, next_choice

CLI = [sys.executable, "-m", "app.cli"]


def _view(env: dict, scene: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    result = subprocess.run([*CLI, "view", str(SCENE_DIR / f"{scene}.toml"), *args], env=env,
                            capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, result.stderr
    return result


def _script(env: dict, tmp_path: Path, scene: str, actions: list, *args: str) -> None:
    path = tmp_path / "script.json"
    path.write_text(json.dumps(actions))
    _view(env, scene, "--script", str(path), *args)


@pytest.mark.parametrize("scene", ["cornell", "animated", "helmet", "truck"])
def test_viewer_frame_equals_render(viewer_env, tmp_path, scene: str) -> None:
    """Same scene, frames and settings: the window's final view and `tlight render`'s PNG
    agree within 1/255 per channel (the same passes; the tonemap runs in GLSL in the viewer
    and in numpy for the PNG)."""
    _view(viewer_env, scene, "--size", "48x32", "--frames", "5", "--screenshot",
          str(tmp_path / "view.png"))
    subprocess.run([*CLI, "render", str(SCENE_DIR / f"{scene}.toml"), "--size", "48x32",
                    "--frames", "5", "-o", str(tmp_path / "render.exr"), "--quiet"],
                   check=True, env=viewer_env)
    view = np.asarray(Image.open(tmp_path / "view.png")).astype(int)
    render = np.asarray(Image.open(tmp_path / "render.png")).astype(int)
    assert view.shape == render.shape == (32, 48, 3)
    assert np.abs(view - render).max() <= 1


def test_keys_and_mouse_change_view_camera_and_encoding(viewer_env, tmp_path) -> None:
    states = [tmp_path / f"s{i}.json" for i in range(7)]
    _script(viewer_env, tmp_path, "normalmap", [
        {"frames": 2}, {"state": str(states[0])},
        {"key": "8"}, {"key": "T"}, {"frames": 1}, {"state": str(states[1])},
        {"drag": ["left", 60, 10]}, {"frames": 1}, {"state": str(states[2])},
        {"scroll": 3}, {"drag": ["middle", 20, 0]}, {"frames": 1}, {"state": str(states[3])},
        {"key": "R"}, {"key": "J"}, {"key": "V"}, {"key": "N"}, {"frames": 1},
        {"state": str(states[4])},
        {"key": "SPACE"}, {"frames": 3}, {"state": str(states[5])},
        {"key": "W"}, {"frames": 1}, {"state": str(states[6])},
    ], "--size", "40x24")
    s = [json.loads(p.read_text()) for p in states]
    assert s[0]["view"] == "final" and s[0]["encoding"] == "t" and s[0]["following"]
    assert s[1]["view"] == "T direction v/Y" and s[1]["encoding"] == "sh"
    assert not s[2]["following"] and s[2]["eye"] != s[1]["eye"]
    assert s[2]["target"] == s[1]["target"], "orbit turns around the target"
    distance = [np.linalg.norm(np.subtract(x["eye"], x["target"])) for x in s[2:4]]
    assert distance[1] < distance[0], "the wheel zooms in"
    assert s[3]["target"] != s[2]["target"], "middle drag pans"
    assert s[4]["following"] and s[4]["eye"] == s[0]["eye"], "R resets to the scene camera"
    assert (s[4]["projection"], s[4]["variance"], s[4]["denoise"]) == (
        next_choice(RenderSettings(), "projection"), "t", "none")
    assert s[5]["paused"] and s[5]["animation_frame"] == s[4]["animation_frame"]
    assert s[6]["eye"] != s[5]["eye"] and not s[6]["following"], "W flies"


def test_resize_and_minimise(viewer_env, tmp_path) -> None:
    states = [tmp_path / f"s{i}.json" for i in range(3)]
    _script(viewer_env, tmp_path, "cornell", [
        {"frames": 2}, {"resize": [70, 30]}, {"frames": 2}, {"state": str(states[0])},
        {"minimise": True}, {"frames": 5}, {"state": str(states[1])},
        {"minimise": False}, {"frames": 1}, {"state": str(states[2])},
        {"screenshot": str(tmp_path / "after.png")}, {"key": "ESCAPE"}, {"frames": 5},
    ], "--size", "40x24", "--scale", "0.5")
    s = [json.loads(p.read_text()) for p in states]
    assert s[0]["window_size"] == [70, 30] and s[0]["render_size"] == [35, 15]
    assert s[1]["frames_rendered"] == s[0]["frames_rendered"], "nothing renders minimised"
    assert s[2]["frames_rendered"] == s[1]["frames_rendered"] + 1
    assert Image.open(tmp_path / "after.png").size == (35, 15)


def test_screenshot_and_exr_keys(viewer_env, tmp_path) -> None:
    result = _view(viewer_env, "cornell", "--size", "24x16", "--script",
                   str(_write(tmp_path, [{"frames": 1}, {"key": "P"}, {"key": "E"}])))
    written = [Path(line.split(" ", 1)[1]) for line in result.stdout.splitlines()
               if line.startswith("wrote ")]
    try:
        assert [p.suffix for p in written] == [".png", ".exr"]
        assert all(p.parent.name == "screenshots" and p.exists() for p in written)
    finally:
        for p in written:
            p.unlink(missing_ok=True)


def _write(tmp_path: Path, actions: list) -> Path:
    path = tmp_path / "keys.json"
    path.write_text(json.dumps(actions))
    return path


@pytest.mark.skipif(shutil.which("xdotool") is None, reason="xdotool is installed by .ci/run")
def test_real_x_events_reach_the_viewer(viewer_env, tmp_path) -> None:
    """Keys and a drag sent through the X server by xdotool, not through callbacks."""
    state = tmp_path / "state.json"
    script = _write(tmp_path, [{"frames": 1}, {"poll": 8.0}, {"state": str(state)}])
    viewer = subprocess.Popen([*CLI, "view", str(SCENE_DIR / "cornell.toml"), "--size",
                               "64x48", "--script", str(script)], env=viewer_env)
    try:
        window = subprocess.run(["xdotool", "search", "--sync", "--name", "tlight"],
                                env=viewer_env, capture_output=True, text=True, timeout=60
                                ).stdout.split()[0]
        time.sleep(1.0)
        commands = [["windowfocus", "--sync", window], ["key", "--window", window, "2"],
                    ["key", "--window", window, "t"],
                    ["mousemove", "--window", window, "20", "20"], ["mousedown", "1"],
                    ["mousemove", "--window", window, "50", "25"], ["mouseup", "1"]]
        for command in commands:
            subprocess.run(["xdotool", *command], env=viewer_env, check=True, timeout=30)
            time.sleep(0.3)
        assert viewer.wait(timeout=120) == 0
    finally:
        viewer.kill()
    s = json.loads(state.read_text())
    assert s["view"] == "noisy input" and s["encoding"] == "sh" and not s["following"]


def test_no_display_is_one_line(tmp_path) -> None:
    env = {k: v for k, v in __import__("os").environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    result = subprocess.run([*CLI, "view", str(SCENE_DIR / "cornell.toml")], env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "no display" in result.stderr
