"""Print the bench's memory table (app/bench/scaling.py memory_per_pixel) without running
the bench: bytes per pixel per encoding/precision, Cornell box at its default settings.

    PYTHONPATH=. .venv/bin/python scripts/memory_per_pixel.py
"""

from __future__ import annotations

from app.bench.scaling import memory_per_pixel
from app.gl.context import create_context
from app.paths import shipped_scene
from app.scene import load_scene

if __name__ == "__main__":
    ctx = create_context()
    for key, row in memory_per_pixel(ctx, load_scene(shipped_scene("cornell"))).items():
        print(f"{key:<13}", "  ".join(f"{k} {v}" for k, v in row.items()))
    ctx.release()
