"""Outputs as one result (issue 14): paths checked before the first frame, the EXR and PNG
written together with one render id, a kill at any moment never leaves a truncated file
under an output name, signals end the run with one line, conflicting flags are refused."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from app import output
from app.cli import RENDER_POINTS, main, parse_memory
from app.output import (
    WRITE_POINTS,
    exr_render_id,
    pair_matches,
    png_render_id,
    read_exr,
    read_layer,
)
from app.paths import SCENE_DIR

CORNELL = str(SCENE_DIR / "cornell.toml")
ROOT = Path(__file__).resolve().parents[1]


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("tlight: error: ")
    return err[0]


def _render(out: Path, *extra: str) -> int:
    return main(["render", CORNELL, "-o", str(out), "--size", "8x8", "--quiet", *extra])


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(".")]


# ---------------------------------------------------------------------------------------
# Paths checked before the first frame, named as given


def _folder(tmp_path: Path) -> str:
    (tmp_path / "d.exr").mkdir()
    return str(tmp_path / "d.exr")


def _png_folder(tmp_path: Path) -> str:
    (tmp_path / "e.png").mkdir()
    return str(tmp_path / "e.exr")


def _texture_beside(tmp_path: Path) -> str:
    return str(SCENE_DIR / "cornell.exr")  # its PNG would be beside the scene: not an input


@pytest.mark.parametrize("make, words", [
    (_folder, "is a folder"),
    (_png_folder, "e.png is a folder"),
    (lambda tmp: "/proc/o.exr", "cannot write in /proc"),
    (lambda tmp: "/proc/sub/o.exr", "cannot create its folder"),
])
def test_bad_output_paths_are_refused_before_rendering(capsys, tmp_path, monkeypatch, make,
                                                       words) -> None:
    import app.renderer

    def no_render(*args, **kwargs):
        raise AssertionError("rendered before checking the output")

    monkeypatch.setattr(app.renderer, "Renderer", no_render)
    given = make(tmp_path)
    line = _one_line_error(capsys, ["render", CORNELL, "-o", given, "--size", "8x8"])
    assert f"-o {given}:" in line and words in line, line
    assert ".tmp" not in line


def test_output_over_a_scene_input_is_refused(capsys, tmp_path) -> None:
    texture = tmp_path / "albedo.png"
    Image.fromarray(np.full((4, 4, 3), 200, np.uint8)).save(texture)
    scene = tmp_path / "s.toml"
    text = (SCENE_DIR / "cornell.toml").read_text().replace(
        "../meshes/", str(SCENE_DIR.parent / "meshes") + "/")
    scene.write_text(text + f'\n[materials.textured]\nalbedo = [1, 1, 1]\n'
                            f'albedo_texture = "{texture}"\n')
    line = _one_line_error(capsys, ["render", str(scene), "-o", str(tmp_path / "albedo.exr")])
    assert "albedo.png is a file the scene reads" in line


# ---------------------------------------------------------------------------------------
# One result: render id, sRGB, failures leave the old pair


def test_exr_and_png_share_a_render_id_printed_in_the_summary(ctx, tmp_path, capsys) -> None:
    out = tmp_path / "x.exr"
    assert main(["render", CORNELL, "-o", str(out), "--size", "8x8"]) == 0
    err = capsys.readouterr().err
    render_id = exr_render_id(out)
    assert render_id and render_id == png_render_id(out.with_suffix(".png"))
    assert f"render id {render_id}" in err
    assert pair_matches(out)
    with Image.open(out.with_suffix(".png")) as png:
        assert png.info.get("srgb") == 0  # the sRGB chunk, perceptual intent
    assert not _temporaries(tmp_path)


@pytest.mark.parametrize("fail_in", ["exr", "png"])
def test_a_failed_write_is_one_line_and_leaves_the_old_pair(ctx, tmp_path, capsys,
                                                            monkeypatch, fail_in) -> None:
    out = tmp_path / "x.exr"
    assert _render(out) == 0
    old = (out.read_bytes(), out.with_suffix(".png").read_bytes())

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    if fail_in == "exr":
        monkeypatch.setattr(output, "_write_exr_file", disk_full)
    else:
        monkeypatch.setattr(output, "_write_chunked", disk_full)
    capsys.readouterr()
    line = _one_line_error(capsys, ["render", CORNELL, "-o", str(out), "--size", "8x8",
                                    "--quiet"])
    named = out if fail_in == "exr" else out.with_suffix(".png")
    assert line == f"tlight: error: {named}: cannot write (No space left on device)"
    assert (out.read_bytes(), out.with_suffix(".png").read_bytes()) == old
    assert not _temporaries(tmp_path)


# ---------------------------------------------------------------------------------------
# SIGKILL at 20 scripted moments


def _subprocess_render(out: Path, crash_at: str = "",
                       frames: int = 2) -> subprocess.CompletedProcess:
    env = dict(os.environ, TLIGHT_CRASH_AT=crash_at)
    return subprocess.run([sys.executable, "-m", "app.cli", "render", CORNELL, "-o", str(out),
                           "--size", "8x8", "--frames", str(frames), "--quiet",
                           "--backend", "egl"],
                          env=env, cwd=ROOT, capture_output=True, text=True, timeout=120)


CRASH_POINTS = (*RENDER_POINTS[:6], *WRITE_POINTS, "after_write", "none")


def test_twenty_crash_points() -> None:
    assert len(CRASH_POINTS) == 20 and len(set(CRASH_POINTS)) == 20


@pytest.mark.parametrize("point", CRASH_POINTS)
def test_sigkill_never_leaves_a_truncated_output(tmp_path, point) -> None:
    """A SIGKILL anywhere leaves under the output names either the old pair or the new one,
    never a truncated file; killed between the two renames (png.renamed), the new PNG sits
    beside the old EXR, and the render ids tell."""
    out = tmp_path / "x.exr"
    assert _subprocess_render(out).returncode == 0
    old_id = exr_render_id(out)
    result = _subprocess_render(out, point)
    killed = point != "none"
    assert result.returncode == (-signal.SIGKILL if killed else 0), result.stderr
    exr_id, png_id = exr_render_id(out), png_render_id(out.with_suffix(".png"))
    assert read_layer(read_exr(out), "beauty").shape == (8, 8, 3)  # complete files
    with Image.open(out.with_suffix(".png")) as png:
        png.load()
    before_png = killed and WRITE_POINTS.index("png.renamed") > (
        WRITE_POINTS.index(point) if point in WRITE_POINTS else
        (-1 if point in RENDER_POINTS[:6] else 99))
    if point == "png.renamed":
        assert exr_id == old_id and png_id != old_id and not pair_matches(out)
    elif before_png:
        assert exr_id == png_id == old_id
    else:
        assert exr_id == png_id != old_id and pair_matches(out)


# ---------------------------------------------------------------------------------------
# Signals


def _start(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "app.cli", "render", CORNELL, "-o",
                             str(out), "--size", "8x8", "--backend", "egl", "--quiet", *extra],
                            cwd=ROOT, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
@pytest.mark.parametrize("delay", [0.15, None])  # during start-up imports / mid-render
def test_signals_end_the_run_with_one_line(tmp_path, signum, code, delay) -> None:
    out = tmp_path / "x.exr"
    process = _start(out, "--frames", "100000")
    if delay is None:  # wait until frames are rendering: the output folder's probe is gone
        time.sleep(4.0)
    else:
        time.sleep(delay)
    process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    assert process.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("tlight: interrupted after ") and lines[0].endswith(
        "; nothing written"), lines
    assert not out.exists() and not _temporaries(tmp_path)


# ---------------------------------------------------------------------------------------
# Conflicts and sizes


@pytest.mark.parametrize("argv, words", [
    (["--accumulate", "--denoise", "svgf"], "--denoise svgf: not with --accumulate"),
    (["--time", "1"], "--time: only with --accumulate"),
    (["--accumulate", "--time", "inf"], "--time: expected a finite number"),
    (["--size", "8192x8192"], "--size 8192x8192: the frame's textures would take"),
    (["--size", "16384x16384"], "--size 16384x16384: the frame's textures would take"),
    (["--size", "256x256", "--max-memory", "1MiB"], "MiB, over the limit of 1.0 MiB"),
    (["--max-memory", "3X"], "--max-memory: expected a size such as 512MiB"),
    (["--max-memory", "-1"], "--max-memory: expected a size such as 512MiB"),
])
def test_conflicts_and_sizes_are_one_line(ctx, capsys, tmp_path, argv, words) -> None:
    out = tmp_path / "x.exr"
    start = time.perf_counter()
    line = _one_line_error(capsys, ["render", CORNELL, "-o", str(out), "--quiet", *argv])
    assert words in line, line
    assert time.perf_counter() - start < 30
    assert not out.exists()


def test_accumulate_with_denoise_none_and_time_render(ctx, tmp_path) -> None:
    assert _render(tmp_path / "x.exr", "--accumulate", "--denoise", "none", "--time",
                   "0.5") == 0


def test_max_memory_raises_the_limit(ctx, tmp_path) -> None:
    assert _render(tmp_path / "x.exr", "--max-memory", "0.001") == 2  # 1 KiB: too little
    assert _render(tmp_path / "x.exr", "--max-memory", "8GiB") == 0


@pytest.mark.parametrize("text, value", [("512", 512 * 2**20), ("512MiB", 512 * 2**20),
                                         ("8GiB", 8 * 2**30), ("1.5g", int(1.5 * 2**30))])
def test_parse_memory(text, value) -> None:
    assert parse_memory(text) == value


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as code:
        main(["--version"])
    assert code.value.code == 0 and capsys.readouterr().out.startswith("tlight 0.")


# ---------------------------------------------------------------------------------------
# tlight view: --script and --size checked before a window opens


@pytest.mark.parametrize("script, words", [
    ([{"drag": ["right", 1, 2]}], 'action 0: drag: expected [button, dx, dy]: button "left"'),
    ([{"frames": 1}, {"frames": "two"}],
     'action 1: frames: expected an integer >= 0 (render that many frames), got "two"'),
    ([{"frames": 1.5}], "frames: expected an integer >= 0 (render that many frames), got 1.5"),
    ([{"resize": [70]}], "resize: expected [width, height]"),
    ([{"resize": [70, 0]}], "resize: expected [width, height]"),
    ([{"minimise": 1}], "minimise: expected true or false"),
    ([{"jump": 1}], "unknown action 'jump'; expected one of frames, poll"),
])
def test_bad_viewer_scripts_are_one_line(capsys, tmp_path, script, words) -> None:
    import json

    path = tmp_path / "script.json"
    path.write_text(json.dumps(script))
    line = _one_line_error(capsys, ["view", CORNELL, "--script", str(path)])
    assert line.startswith(f"tlight: error: --script {path}: ") and words in line, line


def test_viewer_size_is_reported_as_given(capsys) -> None:
    line = _one_line_error(capsys, ["view", CORNELL, "--size", "100000x10"])
    assert "--size 100000x10:" in line


def test_view_help_lists_the_script_actions(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["view", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for action in ("frames", "poll", "key", "drag", "scroll", "resize", "minimise",
                   "screenshot", "exr", "state"):
        assert f'{{"{action}":' in text, action


# ---------------------------------------------------------------------------------------
# EXR layout others read (OpenEXR's channel naming: app/output.py docstring)


def test_exr_layout_beauty_is_the_default_layer(ctx, tmp_path) -> None:
    out = tmp_path / "x.exr"
    assert _render(out) == 0
    names = set(read_exr(out))
    assert {"R", "G", "B"} <= names and not any(n.startswith("beauty.") for n in names)
    assert {"depth.Z", "mesh_id.Y", "variance.Y", "history_length.Y", "motion.X",
            "normal.X", "albedo.R", "T.v_I.W", "T.CoCg.Co"} <= names
    assert not names & {"mesh_id.id", "variance.V", "history_length.N"}
    np.testing.assert_array_equal(read_layer(read_exr(out), "beauty")[..., 0],
                                  read_exr(out)["R"])


def test_read_layer_reads_the_old_layout(tmp_path) -> None:
    import OpenEXR

    old = tmp_path / "old.exr"
    pixels = np.arange(12, dtype=np.float32).reshape(2, 2, 3)
    channels = {f"beauty.{c}": np.ascontiguousarray(pixels[..., i]) for i, c in enumerate("RGB")}
    channels["mesh_id.id"] = np.zeros((2, 2), np.float32)
    OpenEXR.File({"type": OpenEXR.scanlineimage}, channels).write(str(old))
    np.testing.assert_array_equal(read_layer(read_exr(old), "beauty"), pixels)
    assert read_layer(read_exr(old), "mesh_id").shape == (2, 2, 1)


def _tool(name: str) -> str | None:
    """On PATH, or beside this Python (pip's OpenImageIO puts oiiotool in the venv)."""
    import shutil

    return shutil.which(name) or shutil.which(name, path=str(Path(sys.executable).parent))


@pytest.mark.skipif(not (_tool("exrheader") or _tool("oiiotool")),
                    reason="neither exrheader (apt openexr) nor oiiotool (pip OpenImageIO) "
                           "is installed")
def test_exr_tools_read_the_layout(ctx, tmp_path) -> None:
    out = tmp_path / "x.exr"
    assert _render(out) == 0
    if _tool("exrheader"):
        header = subprocess.run([_tool("exrheader"), str(out)], capture_output=True, text=True,
                                check=True).stdout
        for channel in ("R", "G", "B", "depth.Z", "mesh_id.Y", "T.v_I.X"):
            assert f"\n    {channel}, 32-bit floating-point" in header, channel
        assert "tlightRenderId" in header and exr_render_id(out) in header
    if _tool("oiiotool"):
        png = tmp_path / "oiio.png"
        subprocess.run([_tool("oiiotool"), str(out), "--ch", "R,G,B", "-o", str(png)],
                       check=True)
        with Image.open(png) as image:
            pixels = np.asarray(image.convert("RGB"))
        assert pixels.shape == (8, 8, 3) and pixels.max() > 0  # the picture, not zeros


def test_an_error_without_a_signal_is_not_taken_for_one(tmp_path, monkeypatch) -> None:
    import app.cli
    import app.scene

    def broken(path):
        raise ImportError("a missing module")

    monkeypatch.setattr(app.scene, "load_scene", broken)
    with pytest.raises(ImportError, match="a missing module"):
        app.cli.main(["render", CORNELL, "-o", str(tmp_path / "x.exr"), "--quiet"])


@pytest.mark.parametrize("library", ["swallows", "raises its own error"])
def test_a_signal_a_library_catches_still_ends_the_run(ctx, tmp_path, capsys, monkeypatch,
                                                      library) -> None:
    """A SIGINT whose Interrupted a library catches still ends the run with one line and 130:
    trimesh catches BaseException while it imports its optional parts (a Ctrl-C during
    `import trimesh` used to be lost and the render completed), and an extension module
    whose initialisation it interrupts raises ImportError("initialization failed") from it
    (OpenEXR's in the start-up imports: a traceback once in CI's
    test_signals_end_the_run_with_one_line at 0.15 s)."""
    import app.cli
    import app.scene

    load = app.scene.load_scene

    def load_catching_a_sigint(path):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)  # the handler runs and raises here
        except BaseException as exc:
            if library != "swallows":
                raise ImportError("initialization failed") from exc
        return load(path)

    monkeypatch.setattr(app.scene, "load_scene", load_catching_a_sigint)
    out = tmp_path / "x.exr"
    assert app.cli.main(["render", CORNELL, "-o", str(out), "--size", "8x8", "--quiet"]) == 130
    assert capsys.readouterr().err.strip() == (
        "tlight: interrupted after 0 frames; nothing written")
    assert not out.exists()
