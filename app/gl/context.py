"""Headless GL 4.3+ core contexts: EGL (Mesa llvmpipe or a GPU driver), OSMesa as fallback."""

from __future__ import annotations

import ctypes
import ctypes.util
from typing import Literal

import moderngl

Backend = Literal["egl", "osmesa", "auto"]
REQUIRED_GL = 430  # compute shaders and image load/store

# Debian package that provides each backend's library, for the error message.
_PACKAGE_HINT = {
    "egl": "libegl1 libegl-mesa0 libgl1-mesa-dri "
           "(apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri)",
    "osmesa": "libosmesa6 (apt-get install libosmesa6)",
}


class ContextError(RuntimeError):
    """No usable GL context; the message is one line naming what is missing."""


class _OSMesaLoader:
    """Creates an OSMesa core-profile context and resolves GL entry points for moderngl."""

    # Constants from GL/osmesa.h.
    _FORMAT, _RGBA, _DEPTH_BITS, _STENCIL_BITS = 0x22, 0x1908, 0x30, 0x31
    _PROFILE, _CORE_PROFILE, _MAJOR, _MINOR = 0x33, 0x34, 0x36, 0x37
    _UNSIGNED_BYTE = 0x1401

    def __init__(self) -> None:
        name = ctypes.util.find_library("OSMesa") or "libOSMesa.so.8"
        try:
            lib = ctypes.CDLL(name)
        except OSError as exc:
            raise ContextError(
                f"OSMesa backend: cannot load {name}; install {_PACKAGE_HINT['osmesa']}"
            ) from exc
        lib.OSMesaCreateContextAttribs.restype = ctypes.c_void_p
        lib.OSMesaCreateContextAttribs.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
        lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
        lib.OSMesaMakeCurrent.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                          ctypes.c_int, ctypes.c_int]
        lib.OSMesaGetProcAddress.restype = ctypes.c_void_p
        lib.OSMesaGetProcAddress.argtypes = [ctypes.c_char_p]
        lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
        attribs = [self._FORMAT, self._RGBA, self._DEPTH_BITS, 24, self._STENCIL_BITS, 8,
                   self._PROFILE, self._CORE_PROFILE, self._MAJOR, 4, self._MINOR, 5, 0]
        self._lib = lib
        self._ctx = lib.OSMesaCreateContextAttribs((ctypes.c_int * len(attribs))(*attribs), None)
        if not self._ctx:
            raise ContextError("OSMesa backend: no GL 4.5 core context; "
                               f"install a newer {_PACKAGE_HINT['osmesa']}")
        # All rendering goes to FBOs; the default buffer only has to exist.
        self._buffer = (ctypes.c_ubyte * 4)()
        if not lib.OSMesaMakeCurrent(self._ctx, self._buffer, self._UNSIGNED_BYTE, 1, 1):
            raise ContextError("OSMesa backend: OSMesaMakeCurrent failed")

    def load_opengl_function(self, name: str) -> int:
        return self._lib.OSMesaGetProcAddress(name.encode()) or 0

    def __enter__(self) -> None:
        self._lib.OSMesaMakeCurrent(self._ctx, self._buffer, self._UNSIGNED_BYTE, 1, 1)

    def __exit__(self, *exc: object) -> None:
        pass

    def release(self) -> None:
        if self._ctx:
            self._lib.OSMesaDestroyContext(self._ctx)
            self._ctx = None


def _create_egl() -> moderngl.Context:
    try:
        return moderngl.create_standalone_context(backend="egl", require=REQUIRED_GL)
    except Exception as exc:  # glcontext raises plain Exceptions with varied texts
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if "require" in text.lower() or "version" in text.lower():
            raise ContextError(f"EGL backend: GL {REQUIRED_GL // 100}.{REQUIRED_GL % 100 // 10} "
                               f"core is not available ({text})") from exc
        raise ContextError(f"EGL backend: {text}; install {_PACKAGE_HINT['egl']}") from exc


def _create_osmesa() -> moderngl.Context:
    loader = _OSMesaLoader()
    moderngl.init_context(loader=loader)  # returns nothing in moderngl 5.13; sets the default
    ctx = moderngl.get_context()
    if ctx.version_code < REQUIRED_GL:
        raise ContextError(f"OSMesa backend: GL {ctx.version_code} < {REQUIRED_GL} core; "
                           f"install a newer {_PACKAGE_HINT['osmesa']}")
    return ctx


def create_context(backend: Backend = "auto") -> moderngl.Context:
    """A GL 4.3+ core context with no window; 'auto' tries EGL then OSMesa."""
    if backend == "egl":
        return _create_egl()
    if backend == "osmesa":
        return _create_osmesa()
    if backend != "auto":
        raise ContextError(f"--backend: expected egl, osmesa or auto, got {backend!r}")
    try:
        return _create_egl()
    except ContextError as egl_error:
        try:
            return _create_osmesa()
        except ContextError as osmesa_error:
            raise ContextError(f"{egl_error}; and {osmesa_error}") from osmesa_error


def describe(ctx: moderngl.Context) -> str:
    return f"{ctx.info['GL_RENDERER']} ({ctx.info['GL_VERSION']})"
