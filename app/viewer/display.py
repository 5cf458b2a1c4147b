"""The viewer's views: which texture each shows and how (shaders/viewer/display.frag)."""

from __future__ import annotations

from dataclasses import dataclass

import moderngl

from app.gl.shaders import ProgramCache
from app.passes.base import bind_samplers, compiled_in, set_uniforms
from app.passes.signal import NO_GEOMETRIC_NORMAL, NO_SHADING_NORMAL, has_cocg, signal_defines
from app.renderer import Renderer
from app.shared import enum_define


@dataclass(frozen=True)
class View:
    key: str        # glfw key name
    name: str
    mode: str       # DISPLAY_MODE in display.frag, one of app.shared.DISPLAY_MODES
    source: str     # a pool texture, a signal prefix, or "result" (the denoised signal)
    signal: bool = False   # source is a signal: bind v_I and CoCg
    directional: bool = False  # needs v = (I*d) and Y: t and sh only
    scale: float = 1.0


VIEWS = (
    View("1", "final", "final", "beauty"),
    View("2", "noisy input", "signal", "T_noisy", signal=True),
    View("3", "temporal only", "signal", "T_temporal", signal=True),
    View("4", "denoised lighting", "signal", "result", signal=True),
    View("5", "albedo", "albedo", "albedo"),
    View("6", "shading normal", "normal", "normal_shading"),
    View("7", "geometric normal", "normal", "normal_geometric"),
    View("8", "T direction v/Y", "direction", "result", signal=True, directional=True),
    View("9", "ambient fraction (Y-|v|)/Y", "ambient_fraction", "result", signal=True,
         directional=True),
    View("0", "variance", "variance", "variance", scale=30.0),  # sqrt of exposed-unit variance
    View("MINUS", "history length", "history_length", "history_length"),
    View("EQUAL", "motion vectors", "motion", "motion", scale=0.05),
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
        return (f"{name}.v_I" if view.signal else name) in renderer.pool

    @staticmethod
    def _source(view: View, renderer: Renderer) -> str | None:
        return renderer.t_source if view.source == "result" else view.source

    # Set for every view; a mode that does not scale or project compiles them out.
    compiled_out = {
        "u_scale": "DISPLAY_MODE not in (DISPLAY_MODE_SIGNAL, DISPLAY_MODE_VARIANCE, "
                   "DISPLAY_MODE_MOTION)",
        "u_inverse_exposure": "DISPLAY_MODE != DISPLAY_MODE_SIGNAL",
        # as in resolve.comp: rgb reads no normal, sh and the T projections but one Ng
        "u_normal_shading": f"DISPLAY_MODE != DISPLAY_MODE_SIGNAL or {NO_SHADING_NORMAL}",
        "u_normal_geometric": f"DISPLAY_MODE != DISPLAY_MODE_SIGNAL or {NO_GEOMETRIC_NORMAL}"}

    def program(self, view: View, renderer: Renderer) -> moderngl.Program:
        """The view's permutation of display.frag (compiled once per settings and mode)."""
        return self._compiled(view, renderer)[0]

    def _compiled(self, view: View, renderer: Renderer
                  ) -> tuple[moderngl.Program, moderngl.VertexArray]:
        s = renderer.settings
        key = (s.encoding, s.precision, s.chroma, s.projection, view.mode)
        if key not in self._vaos:
            program = self.programs.program(
                "viewer/fullscreen.vert", "viewer/display.frag",
                {**signal_defines(s.encoding, s.precision, chroma=s.chroma,
                                 projection=s.projection, sh_irradiance=s.sh_irradiance),
                 **enum_define("DISPLAY_MODE", view.mode)})
            self._vaos[key] = (program, self.ctx.vertex_array(program, []))
        return self._vaos[key]

    def samplers(self, view: View, renderer: Renderer) -> dict[str, str]:
        """Sampler uniform -> the pool texture it shows."""
        name = self._source(view, renderer)
        if not view.signal:
            return {"u_source": name}
        samplers = {"u_source": f"{name}.v_I"}
        if view.mode == "signal":  # direction and ambient fraction read v_I only
            if has_cocg(renderer.settings.encoding):
                samplers["u_source_CoCg"] = f"{name}.CoCg"
            samplers |= {"u_normal_shading": "normal_shading",
                         "u_normal_geometric": "normal_geometric"}
        return compiled_in(self.program(view, renderer), samplers, self.compiled_out)

    def draw(self, view: View, renderer: Renderer, viewport: tuple[int, int, int, int]) -> None:
        program, vao = self._compiled(view, renderer)
        pool = renderer.pool
        bind_samplers(program, {u: pool[t] for u, t in self.samplers(view, renderer).items()})
        set_uniforms(program, {"u_inverse_exposure": 1.0 / renderer.exposure,
                               "u_scale": view.scale}, self.compiled_out)
        self.ctx.viewport = viewport
        vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self) -> None:
        for _, vao in self._vaos.values():
            vao.release()
