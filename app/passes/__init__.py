"""Render passes: each declares what it reads and writes; app/renderer.py lists them per frame."""
