"""The viewer's views: which texture each shows and how (shaders/viewer/display.frag)."""

from __future__ import annotations

from dataclasses import dataclass

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.signal import signal_defines
from app.renderer import Renderer


@dataclass(frozen=True)
class View:
    key: str        # glfw key name
    name: str
    mode: int       # u_mode in display.frag
    source: str     # a pool texture, a signal prefix, or "result" (the denoised signal)
    signal: bool = False   # source is a signal: bind v_I and CoCg
    directional: bool = False  # needs v = (I*d) and Y: t and sh only
    scale: float = 1.0


VIEWS = (
    View("1", "final", 0, "beauty"),
    View("2", "noisy input", 1, "T_noisy", signal=True),
    View("3", "temporal only", 2, "T_temporal", signal=True),
    View("4", "denoised lighting", 3, "result", signal=True),
    View("5", "albedo", 4, "albedo"),
    View("6", "shading normal", 5, "normal_shading"),
    View("7", "geometric normal", 6, "normal_geometric"),
    View("8", "T direction v/Y", 7, "result", signal=True, directional=True),
    View("9", "ambient fraction (Y-|v|)/Y", 8, "result", signal=True, directional=True),
    View("0", "variance", 9, "variance", scale=30.0),  # sqrt of exposed-unit variance
    View("MINUS", "history length", 10, "history_length"),
    View("EQUAL", "motion vectors", 11, "motion", scale=0.05),
)


class Display:
    """Draws a view of the renderer's textures into the current framebuffer."""

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache) -> None:
        self.ctx = ctx
        self.programs = programs
        self._vaos: dict[tuple, tuple[moderngl.Program, moderngl.VertexArray]] = {}

    def available(self, view: View, renderer: Renderer) -> bool:
        name = self._source(view, renderer)
        if name is None:
            return False
        if view.directional and renderer.settings.encoding == "rgb":
            return False
        return (f"{name}.v_I" if view.signal else name) in renderer.pool.textures

    @staticmethod
    def _source(view: View, renderer: Renderer) -> str | None:
        return renderer.t_source if view.source == "result" else view.source

    def draw(self, view: View, renderer: Renderer, viewport: tuple[int, int, int, int]) -> None:
        s = renderer.settings
        key = (s.encoding, s.precision, s.projection)
        if key not in self._vaos:
            program = self.programs.program("viewer/fullscreen.vert", "viewer/display.frag",
                                            signal_defines(*key))
            self._vaos[key] = (program, self.ctx.vertex_array(program, []))
        program, vao = self._vaos[key]
        name = self._source(view, renderer)
        pool = renderer.pool
        if view.signal:
            pool[f"{name}.v_I"].use(0)
            cocg = f"{name}.CoCg"
            (pool[cocg] if cocg in pool.textures else pool[f"{name}.v_I"]).use(1)
        else:
            pool[name].use(0)
        pool["normal_shading"].use(2)
        pool["normal_geometric"].use(3)
        program["u_mode"].value = view.mode
        for uniform, value in (("u_inverse_exposure", 1.0 / renderer.exposure),
                               ("u_scale", view.scale)):
            if uniform in program:
                program[uniform].value = value
        self.ctx.viewport = viewport
        vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self) -> None:
        for _, vao in self._vaos.values():
            vao.release()
