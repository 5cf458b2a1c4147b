"""The viewer: a glfw window running the same Renderer as `tlight render`.

Keys: 1-9, 0, -, = views; T encoding; J projection; V variance source; N denoiser on/off;
Space pause; R reset the camera; P screenshot (PNG); E the frame's EXR; Esc quit.
Mouse: left drag orbits, middle drag pans, the wheel zooms; W A S D Q E fly.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time as wallclock
from collections.abc import Sequence
from pathlib import Path

import glfw
import moderngl
import numpy as np

from app.camera import camera_state
from app.output import write_exr, write_png
from app.paths import ASSET_DIR
from app.renderer import Renderer
from app.scene import Scene
from app.settings import RenderSettings
from app.shared import ENCODINGS, PROJECTIONS
from app.viewer.camera import FreeCamera
from app.viewer.display import VIEWS, Display, View
from app.viewer.overlay import Overlay

SCREENSHOT_DIR = ASSET_DIR.parent / "screenshots"
FLY_KEYS = {"W": (1, 0, 0), "S": (-1, 0, 0), "D": (0, 1, 0), "A": (0, -1, 0),
            "E": (0, 0, 1), "Q": (0, 0, -1)}


class ViewerError(RuntimeError):
    """The viewer cannot start; one line saying what is missing."""


def _key_name(key: int) -> str | None:
    names = {glfw.KEY_MINUS: "MINUS", glfw.KEY_EQUAL: "EQUAL", glfw.KEY_SPACE: "SPACE",
             glfw.KEY_ESCAPE: "ESCAPE"}
    if key in names:
        return names[key]
    if glfw.KEY_0 <= key <= glfw.KEY_9:
        return chr(key)
    if glfw.KEY_A <= key <= glfw.KEY_Z:
        return chr(key)
    return None


def _open_window(size: tuple[int, int], title: str):
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ViewerError("no display: set DISPLAY (on a headless machine run under Xvfb, "
                          "e.g. xvfb-run tlight view SCENE)")
    glfw.ERROR_REPORTING = "ignore"
    if not glfw.init():
        raise ViewerError(f"cannot open the display {os.environ.get('DISPLAY', '')!r} "
                          "(is the X server running?)")
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 4)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
    window = glfw.create_window(size[0], size[1], title, None, None)
    if not window:
        glfw.terminate()
        raise ViewerError("this display gives no OpenGL 4.3 core context: install Mesa "
                          "(libgl1-mesa-dri libglx-mesa0) or a GPU driver")
    glfw.make_context_current(window)
    glfw.swap_interval(0)
    return window


class Viewer:
    def __init__(self, scene: Scene, settings: RenderSettings, window_size: tuple[int, int],
                 scale: float = 1.0) -> None:
        self.scene = scene
        self.scale = scale
        self.window = _open_window(window_size, f"tlight - {scene.path.name}")
        self.ctx = moderngl.create_context(require=430)
        width, height = self._render_size(glfw.get_framebuffer_size(self.window))
        self.renderer = Renderer(self.ctx, scene, dataclasses.replace(
            settings, width=width, height=height), interactive=True)
        self.camera = FreeCamera(scene.camera, self.renderer.gpu_scene.extent)
        self.display = Display(self.ctx, self.renderer.programs)
        self.overlay = Overlay(self.ctx, self.renderer.programs)
        self.view: View = VIEWS[0]
        self.paused = False
        self.animation_frame = 0
        self.quit = False
        self.minimised = False
        self.message = ""
        self.frame_ms = 0.0
        self._drag: tuple[int, float, float] | None = None
        self._last_overlay = 0.0
        glfw.set_key_callback(self.window, self._on_key)
        glfw.set_mouse_button_callback(self.window, self._on_mouse_button)
        glfw.set_cursor_pos_callback(self.window, self._on_cursor)
        glfw.set_scroll_callback(self.window, self._on_scroll)
        glfw.set_framebuffer_size_callback(self.window, self._on_framebuffer_size)

    # --- state ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Animation time: one frame of the scene's fps per rendered frame, as in render."""
        return self.animation_frame / self.renderer.settings.fps

    def _render_size(self, framebuffer: tuple[int, int]) -> tuple[int, int]:
        return (max(1, round(framebuffer[0] * self.scale)),
                max(1, round(framebuffer[1] * self.scale)))

    def _configure(self, **changes: object) -> None:
        settings = dataclasses.replace(self.renderer.settings, **changes)
        if settings.encoding == "rgb" and settings.variance == "t":
            settings = dataclasses.replace(settings, variance="moments")
            self.message = "variance t needs a directional encoding: using moments"
        self.renderer.configure(settings)

    def state(self) -> dict:
        eye, target = self.camera.pose(self.time)
        s = self.renderer.settings
        return {"view": self.view.name, "encoding": s.encoding, "projection": s.projection,
                "variance": s.variance, "denoise": s.denoise, "paused": self.paused,
                "animation_frame": self.animation_frame, "following": self.camera.following,
                "eye": [float(x) for x in eye], "target": [float(x) for x in target],
                "render_size": list(self.renderer.size),
                "window_size": list(glfw.get_framebuffer_size(self.window)),
                "frames_rendered": self.renderer.frame_index, "message": self.message}

    # --- input ----------------------------------------------------------------------------
    def press(self, name: str) -> None:
        """One key press, from glfw or a script."""
        self.message = ""
        view = next((v for v in VIEWS if v.key == name), None)
        s = self.renderer.settings
        if view is not None:
            self.view = view
            if not self.display.available(view, self.renderer):
                self.message = f"{view.name}: not produced by this configuration"
        elif name == "T":
            self._configure(encoding=ENCODINGS[(ENCODINGS.index(s.encoding) + 1) % len(ENCODINGS)])
        elif name == "J":
            index = (PROJECTIONS.index(s.projection) + 1) % len(PROJECTIONS)
            self._configure(projection=PROJECTIONS[index])
        elif name == "V":
            self._configure(variance="t" if s.variance == "moments" else "moments")
        elif name == "N":
            self._configure(denoise="none" if s.denoise == "svgf" else "svgf")
        elif name == "SPACE":
            self.paused = not self.paused
        elif name == "R":
            self.camera.reset()
        elif name == "P":
            self.save_screenshot(self._numbered("png"))
        elif name == "E":
            self.save_exr(self._numbered("exr"))
        elif name == "ESCAPE":
            self.quit = True
        elif name in FLY_KEYS:
            self.camera.fly(self.time, *FLY_KEYS[name], 1.0 / s.fps)

    def drag(self, button: int, dx: float, dy: float) -> None:
        if button == glfw.MOUSE_BUTTON_LEFT:
            self.camera.orbit(self.time, dx, dy)
        elif button == glfw.MOUSE_BUTTON_MIDDLE:
            self.camera.pan(self.time, dx, dy)

    def scroll(self, clicks: float) -> None:
        self.camera.zoom(self.time, clicks)

    def resize(self, width: int, height: int) -> None:
        """A new framebuffer size; 0x0 means minimised: keep the buffers and render nothing
        until it comes back."""
        self.minimised = width == 0 or height == 0
        if not self.minimised and self._render_size((width, height)) != self.renderer.size:
            self.renderer.resize(*self._render_size((width, height)))

    def _on_key(self, window, key, scancode, action, mods) -> None:
        name = _key_name(key)
        if name is not None and action == glfw.PRESS and name not in FLY_KEYS:
            self.press(name)

    def _on_mouse_button(self, window, button, action, mods) -> None:
        x, y = glfw.get_cursor_pos(window)
        self._drag = (button, x, y) if action == glfw.PRESS else None

    def _on_cursor(self, window, x: float, y: float) -> None:
        if self._drag is not None:
            button, x0, y0 = self._drag
            self.drag(button, x - x0, y - y0)
            self._drag = (button, x, y)

    def _on_scroll(self, window, dx: float, dy: float) -> None:
        self.scroll(dy)

    def _on_framebuffer_size(self, window, width: int, height: int) -> None:
        self.resize(width, height)

    def _fly_held_keys(self, seconds: float) -> None:
        for name, direction in FLY_KEYS.items():
            if glfw.get_key(self.window, ord(name)) == glfw.PRESS:
                self.camera.fly(self.time, *direction, seconds)

    # --- frames ---------------------------------------------------------------------------
    def render_frame(self) -> None:
        start = wallclock.perf_counter()
        cam = self.scene.camera
        eye, target = self.camera.pose(self.time)
        w, h = self.renderer.size
        view = camera_state(eye, target, cam.up, cam.fov_y_deg, w / h, cam.near, cam.far)
        self.renderer.render(self.time, view)
        if not self.paused:
            self.animation_frame += 1
        window = glfw.get_framebuffer_size(self.window)
        self.ctx.screen.use()
        self.ctx.clear(0.0, 0.0, 0.0)
        self._draw_view((0, 0, *window))
        self._update_overlay()
        self.overlay.draw(window)
        glfw.swap_buffers(self.window)
        self.frame_ms = (wallclock.perf_counter() - start) * 1e3

    def _draw_view(self, viewport: tuple[int, int, int, int]) -> None:
        view = self.view if self.display.available(self.view, self.renderer) else VIEWS[0]
        self.display.draw(view, self.renderer, viewport)

    def _update_overlay(self) -> None:
        now = wallclock.perf_counter()
        if now - self._last_overlay < 0.25 and self.renderer.frame_index > 1:
            return
        self._last_overlay = now
        s = self.renderer.settings
        passes = self.renderer.timers.frames[-1] if self.renderer.timers.frames else {}
        lines = [f"{self.view.key} {self.view.name}   frame {self.frame_ms:.0f} ms"
                 f"   {self.renderer.size[0]}x{self.renderer.size[1]}"
                 + ("   paused" if self.paused else ""),
                 f"T encoding {s.encoding}   J projection {s.projection}   V variance "
                 f"{s.variance}   N denoise {s.denoise}",
                 "GPU ms: " + "  ".join(f"{k} {v:.1f}" for k, v in passes.items())]
        if self.message:
            lines.append(self.message)
        self.overlay.set_text("\n".join(lines))

    def save_screenshot(self, path: Path) -> None:
        """The current view at the render size, without the overlay."""
        w, h = self.renderer.size
        target = self.ctx.texture((w, h), 3)
        fbo = self.ctx.framebuffer([target])
        fbo.use()
        self._draw_view((0, 0, w, h))
        pixels = np.frombuffer(fbo.read(components=3), np.uint8).reshape(h, w, 3)[::-1]
        self.ctx.screen.use()
        fbo.release()
        target.release()
        write_png(path, np.ascontiguousarray(pixels))
        print(f"wrote {path}")

    def save_exr(self, path: Path) -> None:
        write_exr(path, self.renderer.layers())
        print(f"wrote {path}")

    def _numbered(self, suffix: str) -> Path:
        stem = f"{self.scene.path.stem}_{self.view.name.split()[0]}"
        n = 0
        while (SCREENSHOT_DIR / f"{stem}_{n:03d}.{suffix}").exists():
            n += 1
        return SCREENSHOT_DIR / f"{stem}_{n:03d}.{suffix}"

    # --- loops ----------------------------------------------------------------------------
    def run(self) -> None:
        """Until the window closes or Esc; a minimised window waits instead of spinning."""
        last = wallclock.perf_counter()
        while not glfw.window_should_close(self.window) and not self.quit:
            glfw.poll_events()
            if self._hidden():
                glfw.wait_events_timeout(0.1)
                continue
            now = wallclock.perf_counter()
            self._fly_held_keys(now - last)
            last = now
            self.render_frame()

    def _hidden(self) -> bool:
        return self.minimised or bool(glfw.get_window_attrib(self.window, glfw.ICONIFIED))

    def run_script(self, actions: Sequence[dict]) -> None:
        """Actions: {"frames": n}, {"key": name}, {"drag": [button, dx, dy]} (button "left" or
        "middle"), {"scroll": clicks}, {"resize": [w, h]}, {"minimise": bool} (delivers the
        0x0 framebuffer size glfw reports for a minimised window; Xvfb has no window manager
        to iconify with), {"poll": seconds} (render while taking real input events),
        {"screenshot": path}, {"exr": path}, {"state": path}. Frames are not rendered while
        minimised, as in the interactive loop."""
        buttons = {"left": glfw.MOUSE_BUTTON_LEFT, "middle": glfw.MOUSE_BUTTON_MIDDLE}
        for action in actions:
            (kind, value), = action.items()
            if kind == "frames":
                for _ in range(int(value)):
                    glfw.poll_events()
                    if not self._hidden():
                        self.render_frame()
            elif kind == "poll":
                end = wallclock.perf_counter() + float(value)
                while wallclock.perf_counter() < end and not self.quit:
                    glfw.poll_events()
                    if not self._hidden():
                        self.render_frame()
            elif kind == "key":
                self.press(str(value))
            elif kind == "drag":
                self.drag(buttons[value[0]], float(value[1]), float(value[2]))
            elif kind == "scroll":
                self.scroll(float(value))
            elif kind == "resize":
                glfw.set_window_size(self.window, int(value[0]), int(value[1]))
                self._settle()
            elif kind == "minimise":
                self.resize(*((0, 0) if value else glfw.get_framebuffer_size(self.window)))
            elif kind == "screenshot":
                self.save_screenshot(Path(value))
            elif kind == "exr":
                self.save_exr(Path(value))
            elif kind == "state":
                Path(value).write_text(json.dumps(self.state(), indent=1))
            else:
                raise ViewerError(f"--script: unknown action {kind!r}")
            if self.quit:
                break

    def _settle(self) -> None:
        """Let the window system deliver the resize / iconify events."""
        for _ in range(20):
            glfw.wait_events_timeout(0.02)

    def release(self) -> None:
        self.display.release()
        self.overlay.release()
        self.renderer.release()
        self.ctx.release()
        glfw.destroy_window(self.window)
        glfw.terminate()
