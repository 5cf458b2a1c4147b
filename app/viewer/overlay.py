"""Text drawn in GL: lines rendered with Pillow into a texture, blended over the window."""

from __future__ import annotations

import moderngl
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from app.gl.shaders import ProgramCache
from app.passes.base import bind_samplers


class Overlay:
    def __init__(self, ctx: moderngl.Context, programs: ProgramCache) -> None:
        self.ctx = ctx
        self.program = programs.program("viewer/fullscreen.vert", "viewer/overlay.frag")
        self.vao = ctx.vertex_array(self.program, [])
        self.font = ImageFont.load_default()
        self.texture: moderngl.Texture | None = None
        self._text = ""

    def set_text(self, text: str) -> None:
        if text == self._text:
            return
        self._text = text
        lines = text.splitlines() or [""]
        line_height = 13
        width = max(8 * max(len(line) for line in lines), 8) + 12
        image = Image.new("RGBA", (width, line_height * len(lines) + 8), (0, 0, 0, 150))
        draw = ImageDraw.Draw(image)
        for i, line in enumerate(lines):
            draw.text((6, 4 + i * line_height), line, font=self.font, fill=(255, 255, 255, 255))
        if self.texture is not None:
            self.texture.release()
        self.texture = self.ctx.texture(image.size, 4, np.asarray(image).tobytes())

    def draw(self, window_size: tuple[int, int]) -> None:
        if self.texture is None:
            return
        w, h = self.texture.size
        self.ctx.viewport = (0, max(window_size[1] - h, 0), min(w, window_size[0]),
                             min(h, window_size[1]))
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        bind_samplers(self.program, {"u_text": self.texture})
        self.vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.disable(moderngl.BLEND)
        self.ctx.viewport = (0, 0, *window_size)

    def release(self) -> None:
        if self.texture is not None:
            self.texture.release()
        self.vao.release()
