"""`tlight render`: outputs, layers, and one-line errors for bad input (never a traceback,
never a half-written file)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from app.cli import main
from app.output import read_exr
from app.paths import SCENE_DIR

CORNELL = str(SCENE_DIR / "cornell.toml")
LAYERS = {"T.v_I": 4, "T.CoCg": 2, "irradiance": 3, "albedo": 3, "normal": 3,
          "depth": 1, "motion": 2, "position": 3, "mesh_id": 1, "normal_geometric": 3}


def test_render_writes_exr_with_every_layer_and_a_png(ctx, tmp_path, capsys) -> None:
    out = tmp_path / "sub" / "cornell.exr"
    assert main(["render", CORNELL, "-o", str(out), "--size", "24x16", "--frames", "2",
                 "--backend", "egl"]) == 0
    channels = read_exr(out)
    assert {"R", "G", "B"} <= set(channels)  # the beauty is the default layer
    for layer, count in LAYERS.items():
        names = [n for n in channels if n.rsplit(".", 1)[0] == layer]
        assert len(names) == count, (layer, names)
    assert channels["R"].shape == (16, 24)
    assert all(np.isfinite(c).all() for c in channels.values())
    png = Image.open(out.with_suffix(".png"))
    assert png.size == (24, 16) and png.mode == "RGB"
    summary = capsys.readouterr().err
    assert "GPU ms/frame per pass" in summary and "lighting" in summary and "Mrays/s" in summary
    assert not list(out.parent.glob(".*tmp*")), "temporary files left behind"


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("tlight: error: ")
    return err[0]


def test_missing_scene_file(capsys, tmp_path) -> None:
    line = _one_line_error(capsys, ["render", str(tmp_path / "nope.toml"), "-o",
                                    str(tmp_path / "x.exr")])
    assert "nope.toml" in line and "not found" in line


def test_output_must_be_exr(capsys, tmp_path) -> None:
    line = _one_line_error(capsys, ["render", CORNELL, "-o", str(tmp_path / "x.png")])
    assert "-o" in line and ".exr" in line


def test_size_beyond_the_bounds_is_refused(capsys, tmp_path) -> None:
    """--size has the [render] size's bounds (16384, within GL_MAX_TEXTURE_SIZE of the GL
    implementations tlight runs on; the renderer still checks the real limit)."""
    out = tmp_path / "big.exr"
    line = _one_line_error(capsys, ["render", CORNELL, "-o", str(out), "--size", "100000x4"])
    assert line.endswith("--size: expected 2 integers in [1, 16384], got [100000, 4]")
    assert not out.exists()


def test_bad_exposure(capsys, tmp_path) -> None:
    line = _one_line_error(capsys, ["render", CORNELL, "-o", str(tmp_path / "x.exr"),
                                    "--exposure", "nan"])
    assert "--exposure" in line


def test_unwritable_output_leaves_nothing(capsys, tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    line = _one_line_error(capsys, ["render", CORNELL, "-o", str(blocker / "x.exr"),
                                    "--size", "8x8"])
    assert "file" in line


@pytest.mark.parametrize("argv", [["--size", "abc"], ["--frames", "0"], ["--spp", "-1"],
                                  # issue 14's cases, refused since the settings are declared
                                  # once (app/settings.py): the [render] reader's bounds
                                  ["--bounces", "99"], ["--bounces", "100000"],
                                  ["--seed", "1099511627776"], ["--exposure", "1e300"],
                                  ["--exposure", "1e-300"]])
def test_bad_arguments_are_usage_errors(capsys, argv: list[str], tmp_path) -> None:
    line = _one_line_error(capsys, ["render", CORNELL, "-o", str(tmp_path / "x.exr"), *argv])
    assert line.startswith(f"tlight: error: {argv[0]}: expected ")


def test_unknown_flag_is_an_argparse_usage_error(tmp_path) -> None:
    with pytest.raises(SystemExit) as code:
        main(["render", CORNELL, "-o", str(tmp_path / "x.exr"), "--no-such-flag"])
    assert code.value.code == 2


def test_console_script_bad_scene_has_no_traceback(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera]\nposition = [0, 0]\n")
    result = subprocess.run([sys.executable, "-m", "app.cli", "render", str(bad), "-o",
                             str(tmp_path / "x.exr")], capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and "bad.toml" in result.stderr
    assert not (tmp_path / "x.exr").exists()


def test_quiet_render_does_not_import_the_progress_bar(tmp_path) -> None:
    """Start-up (issue 15, first_pixel_s): --quiet shows no progress, so tqdm stays out."""
    code = ("import sys; from app.cli import main; "
            f"code = main(['render', {str(SCENE_DIR / 'cornell.toml')!r}, '--size', '8x8', "
            f"'--quiet', '-o', {str(tmp_path / 'x.exr')!r}]); "
            "print(code, 'tqdm' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.stdout.split() == ["0", "False"], result.stderr


def test_svgf_layers_and_sequence(ctx, tmp_path) -> None:
    out = tmp_path / "anim.exr"
    sequence = tmp_path / "seq"
    assert main(["render", str(SCENE_DIR / "animated.toml"), "-o", str(out), "--size", "16x16",
                 "--frames", "3", "--encoding", "sh", "--atrous-iterations", "2",
                 "--variance", "t", "--alpha", "0.1", "--sequence", str(sequence),
                 "--quiet"]) == 0
    channels = read_exr(out)
    for layer in ("noisy", "temporal", "denoised", "variance", "history_length"):
        assert any(n.startswith(layer + ".") for n in channels), layer
    assert channels["history_length.Y"].max() == 3.0
    assert sorted(p.name for p in sequence.iterdir()) == [
        f"frame_{i:04d}.{ext}" for i in range(3) for ext in ("exr", "png")]


def test_incompatible_options_are_one_line(capsys, tmp_path) -> None:
    line = _one_line_error(capsys, ["render", CORNELL, "-o", str(tmp_path / "x.exr"),
                                    "--encoding", "rgb", "--variance", "t"])
    assert "--variance t" in line
