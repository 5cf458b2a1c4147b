"""`tlight bench --quick`: the report is computed from the runs (not that they are fast)."""

from __future__ import annotations

import csv
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from app import reference
from app.bench import configs as bench_configs
from app.bench import run
from app.bench.peers import _Svgf
from app.bench.scaling import subdivided
from app.cli import main
from app.paths import SCENE_DIR
from app.scene import load_scene
from app.shared import ENCODINGS


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("bench")
    readme = out / "README.md"
    readme.write_text("intro\n<!-- bench:begin -->\nold\n<!-- bench:end -->\nrest\n")
    assert main(["bench", "--quick", "--out", str(out), "--readme", str(readme)]) == 0
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    return {"out": out, "rows": rows, "report": (out / "report.md").read_text(),
            "readme": readme.read_text()}


def test_every_configuration_was_measured(quick) -> None:
    rows = quick["rows"]
    labels = {r["label"] for r in rows}
    default = f"t/{bench_configs.DEFAULTS['projection']} 16f a5"
    assert {default, "t/document 16f a5", "sh 16f a5", "rgb 16f a5",
            "rgb 4f accumulate"} <= labels
    for r in rows:
        for key in ("final_rel_mse", "final_psnr", "final_ssim", "final_flip", "gpu_ms",
                    "wall_ms"):
            assert math.isfinite(float(r[key])), (r["label"], key)
        assert float(r["wall_ms"]) > 0 and float(r["bytes_per_pixel"]) > 0
        lighting = [float(r[f"lighting_{k}"]) for k in ("rel_mse", "psnr", "ssim", "flip")]
        # The peer denoises the final image only; everything else has its own lighting.
        assert all(map(math.isnan if r["method"] == "oidn" else math.isfinite, lighting))
    # Computed, not constant: the configurations' errors and times differ.
    assert len({r["final_rel_mse"] for r in rows}) == len(rows)
    assert len({r["gpu_ms"] for r in rows}) > 1


def test_report_and_readme_agree_with_the_csv(quick) -> None:
    report, rows = quick["report"], quick["rows"]
    for r in rows:
        assert f"| {r['label']} | {r['axis']} | {r['frames']} | {float(r['final_rel_mse']):.4f} |" \
            in report
    svgf = [r for r in rows if r["method"] == "svgf"]
    default = next(r for r in rows if r["axis"] == "defaults")
    for encoding in ENCODINGS:
        mine = [r for r in svgf if r["encoding"] == encoding]
        cheap = [r for r in mine if float(r["wall_ms"]) <= 1.25 * float(default["wall_ms"])]
        best = min(cheap or mine, key=lambda r: float(r["final_rel_mse"]))
        line = next(ln for ln in report.splitlines() if ln.startswith(f"| cornell | {encoding} |"))
        assert f"{float(best['final_rel_mse']):.4f}" in line
        assert line in quick["readme"], "README headline is the report's"
    assert quick["readme"].startswith("intro\n<!-- bench:begin -->")
    assert "old" not in quick["readme"] and quick["readme"].endswith("rest\n")
    assert (quick["out"] / "cornell.png").stat().st_size > 10_000
    # The per-pass table: a row's passes add up to its GPU total.
    header = next(ln for ln in report.splitlines() if ln.startswith("| configuration | gbuffer"))
    columns = [c.strip() for c in header.strip("|").split("|")]
    for r in (r for r in rows if r["axis"] in ("defaults", "encoding")):
        line = next(ln for ln in report.splitlines() if ln.startswith(f"| {r['label']} | ")
                    and ln.count("|") == len(columns) + 1)
        cells = dict(zip(columns, (c.strip() for c in line.strip("|").split("|")), strict=True))
        passes = sum(float(v) for k, v in cells.items()
                     if k not in ("configuration", "GPU total", "wall") and v != "-")
        assert passes == pytest.approx(float(r["gpu_ms"]), abs=0.5)
        assert float(cells["GPU total"]) == pytest.approx(float(r["gpu_ms"]), abs=0.06)
        assert cells["lighting"] != "-" and cells["atrous"] != "-"
    found = re.search(r"Ground truth: (\d+) samples .* final image ([0-9.e+-]+), lighting "
                      r"([0-9.e+-]+)\. The smallest errors reported are ([0-9.e+-]+) .* and "
                      r"([0-9.e+-]+) .*Criterion, at least 10x on both: (met|NOT met)", report)
    spp, noise_final, noise_lighting, final, lighting, verdict = found.groups()
    assert 64 <= int(spp) <= 256 and 0 < float(noise_final) and 0 < float(noise_lighting)
    assert float(final) == pytest.approx(min(float(r["final_rel_mse"]) for r in rows), rel=1e-2)
    assert float(lighting) == pytest.approx(min(float(r["lighting_rel_mse"]) for r in rows
                                                if r["method"] != "oidn"), rel=1e-2)
    ratio = min(float(final) / float(noise_final), float(lighting) / float(noise_lighting))
    assert (verdict == "met") == (ratio >= run.NOISE_MARGIN)
    assert verdict == "met" or int(spp) == 256, "refined until met or at the --quick cap"


def test_ground_truth_cache_follows_scene_and_renderer(quick, tmp_path, monkeypatch) -> None:
    cached = list((quick["out"] / "cache").glob("cornell_64x64_*.npz"))
    assert len(cached) == 1
    scene = load_scene(SCENE_DIR / "cornell.toml")
    key = reference.cache_key(scene, (64, 64))
    assert cached[0].stem.endswith(key)
    assert reference.cache_key(scene, (32, 32)) != key
    copy = tmp_path / "cornell.toml"
    copy.write_text((SCENE_DIR / "cornell.toml").read_text().replace(
        "../meshes/", str(SCENE_DIR.parent / "meshes") + "/") + "\n# edited\n")
    assert reference.cache_key(load_scene(copy), (64, 64)) != key
    monkeypatch.setattr(reference, "__version__", "changed")
    assert reference.cache_key(scene, (64, 64)) != key


def test_unknown_scene_is_one_line(capsys) -> None:
    assert main(["bench", "nosuchscene", "--quick"]) == 2
    assert "nosuchscene: no such scene file" in capsys.readouterr().err


def test_subdivided_mesh_keeps_its_shape_with_four_times_the_triangles(tmp_path,
                                                                      monkeypatch) -> None:
    source = (SCENE_DIR / "../meshes/teapot/teapot.obj").resolve()
    monkeypatch.chdir(tmp_path)  # a relative --out, as `tlight bench --out docs/...` gives
    out = subdivided(source, 1, Path("teapot.ply"))
    assert out == tmp_path / "teapot.ply"
    original = trimesh.load(source, force="mesh", process=False)
    split = trimesh.load(out, force="mesh", process=False)
    assert len(split.faces) == 4 * len(original.faces)
    np.testing.assert_allclose(split.bounds, original.bounds, atol=1e-6)
    assert split.area == pytest.approx(original.area, rel=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == ["teapot.ply"]  # no temporary left


def test_axes_and_defaults_come_from_the_settings_declarations() -> None:
    from app.bench.configs import AXES, BENCH_FRAMES, DEFAULTS
    from app.settings import OPTION_OF_FIELD, RenderSettings

    assert DEFAULTS == {**{k: getattr(RenderSettings(), k) for k in DEFAULTS},
                        "frames": BENCH_FRAMES}
    for name, values in AXES.items():
        option = OPTION_OF_FIELD[name]
        if option.setting.choices:
            assert values == list(option.setting.choices), name
        else:
            assert all(option.setting.bounds.contains(v) for v in values), name
        assert DEFAULTS[name] in values, name


def _peers(out: Path, capsys, *flags: str) -> tuple[dict, str, str]:
    assert main(["bench", "--peers", "--quick", "--out", str(out), *flags]) == 0
    return (json.loads((out / "peers.json").read_text()), (out / "peers.md").read_text(),
            capsys.readouterr().err)


def test_peers_quick_measures_every_key_in_one_run(tmp_path, capsys) -> None:
    from app.bench.peers import KEYS

    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- peers:begin -->\nold\n<!-- peers:end -->\nrest\n")
    report, table, err = _peers(tmp_path, capsys, "--readme", str(readme))
    assert report["rounds"] == len(report["per_round"]) == 1
    for key in KEYS:
        if report[key] is None:  # an optional peer that is not installed: said why
            assert key in report["skipped"] and f"{key} skipped: " in err
            assert f"| {key} | - |" in table
            continue
        assert math.isfinite(report[key]) and report[key] > 0, key
        measured = report["per_round"][0][key]
        assert measured["value"] == report[key] and measured["load"] >= 0
        assert f"| {key} | {report[key]:.3g} |" in table
    # The rays are Sponza's, most of them hit, and some shadow rays are blocked.
    assert 0.5 < report["closest_hit_fraction"] < 1.0
    assert 0.0 < report["shadow_blocked_fraction"] < 1.0
    if report["embree_agreement"] is not None:
        assert min(report["embree_agreement"].values()) >= 0.99, report["embree_agreement"]
    assert "tlight bench --peers --quick" in table
    # Each ratio is per round (paired), then the median: one round gives the medians' ratio.
    for pair, ratio in report["ratios"].items():
        mine, theirs = pair.split("/")
        if ratio is None:
            assert report[mine] is None or report[theirs] is None
            continue
        assert ratio["per_round"] == [pytest.approx(report[mine] / report[theirs])]
        assert f"- {mine} / {theirs} = {ratio['median']:.2f} (the median of the rounds'" in table
    # The memory line is the bench's memory table's t/fp16 row.
    memory = report["memory_per_pixel"]
    assert 0 < memory["signal_bytes"] < memory["denoiser_bytes"] < memory["all_bytes"]
    assert f"{memory['all_bytes']:g} bytes, of them {memory['denoiser_bytes']:g}" in table
    # The README's peers section is the table (without its title), between the markers.
    text = readme.read_text()
    assert text.startswith("intro\n<!-- peers:begin -->") and text.endswith("rest\n")
    assert "old" not in text and "| key | median | unit |" in text
    assert all(line in text for line in table.splitlines()[2:] if line)


def test_peers_ratios_are_paired_within_each_round() -> None:
    """A machine whose speed halves between rounds: the paired ratio stays 0.5 where the
    ratio of the two medians does not; a skipped peer gives no ratio."""
    from app.bench.peers import paired_ratios

    def round_(svgf: float, oidn: float) -> dict[str, dict[str, float]]:
        values = {"svgf_ms": svgf, "oidn_ms": oidn, "closest_mrays": 1.0, "shadow_mrays": 1.0}
        return {k: {"value": v, "load": 0.0} for k, v in values.items()}

    rounds = [round_(50, 100), round_(100, 200), round_(100, 200), round_(50, 100),
              round_(51, 200)]
    ratios = paired_ratios(rounds, {"embree_closest_mrays": "x", "embree_shadow_mrays": "x"})
    assert ratios["svgf_ms/oidn_ms"]["median"] == 0.5
    assert ratios["svgf_ms/oidn_ms"]["per_round"] == [0.5, 0.5, 0.5, 0.5, 51 / 200]
    assert ratios["closest_mrays/embree_closest_mrays"] is None
    assert ratios["shadow_mrays/embree_shadow_mrays"] is None


def test_peers_without_the_optional_peers_skips_them_with_the_reason(tmp_path, capsys,
                                                                     monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pyoidn", None)  # `import pyoidn` raises ImportError
    monkeypatch.setitem(sys.modules, "embreex", None)
    report, table, err = _peers(tmp_path, capsys)
    skipped = {"oidn_ms", "embree_closest_mrays", "embree_shadow_mrays"}
    assert set(report["skipped"]) == skipped
    for key in skipped:
        module = "pyoidn" if key == "oidn_ms" else "embreex"
        assert report[key] is None and f"{key} skipped: {module} not installed" in err
        assert f"| {key} | - | " in table and "not installed" in table
    assert report["svgf_ms"] > 0 and report["closest_mrays"] > 0
    assert report["embree_agreement"] is None


@pytest.mark.parametrize("temporal", ["svgf", "asvgf"])
def test_peers_svgf_ms_counts_every_denoiser_pass(ctx, temporal: str) -> None:
    """svgf_ms sums the frame's denoiser passes, A-SVGF's gradient pass too where it runs."""
    svgf = _Svgf(ctx, 16, temporal=temporal, atrous_iterations=2)
    try:
        assert svgf(1) > 0
        assert svgf.denoiser == {*(["gradient"] if temporal == "asvgf" else []), "temporal",
                                 "variance", "atrous[0]", "atrous[1]"}
    finally:
        svgf.release()


def test_peers_refuses_the_accuracy_bench_options(tmp_path, capsys) -> None:
    assert main(["bench", "--peers", "--size", "32x32"]) == 2
    assert "--peers: --size is not used by the peer benchmark" in capsys.readouterr().err
    readme = tmp_path / "README.md"
    readme.write_text("<!-- bench:begin -->\n<!-- bench:end -->\n")
    assert main(["bench", "--peers", "--out", str(tmp_path), "--readme", str(readme)]) == 2
    assert "no <!-- peers:begin --> ... <!-- peers:end --> section" in capsys.readouterr().err


def test_denoiser_criteria_reads_the_ratios_off_the_rows() -> None:
    from app.bench.configs import DEFAULTS
    from app.bench.report import denoiser_criteria

    def row(method: str = "svgf", final: float = 0.01, lighting: float = 0.1,
            **changes: object) -> dict:
        values = {**DEFAULTS, **changes}
        return {**values, "method": method, "final_rel_mse": final,
                "lighting_rel_mse": lighting, "lighting_rel_mse_trimmed": lighting / 2}

    t = {"encoding": "t"}
    rows = [row(**t, lighting=0.4, final=0.02), row("accumulate", encoding="rgb", frames=1,
                                                    lighting=1.0),
            row("oidn", encoding="rgb", frames=1, final=0.01, lighting=float("nan")),
            {**row(**t, atrous_iterations=2, lighting=0.3), "lighting_rel_mse_trimmed": 0.1},
            row(**t, frames=64, final=0.03),
            row(**t, projection="document", lighting=9.0)]  # not the default projection
    table = denoiser_criteria({"scene": rows})
    assert len(table) == 3  # header, rule, the one encoding with a default row
    cells = [c.strip() for c in table[2].strip("|").split("|")]
    assert cells == ["scene", "t", "0.40 met", "1.33 **not met**", "2.00", "2.00 **not met**",
                     "1.50 **not met**"]


def test_first_pixel_keeps_its_bytecode_cache_in_the_work_folder(tmp_path, monkeypatch) -> None:
    """The child's bytecode cache is warm after one run, as an installed program's is, even
    where the environment forbids writing it; and it is written to the run's folder only."""
    from app.bench.peers import _first_pixel

    monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")
    assert _first_pixel(tmp_path) > 0
    assert (tmp_path / "first_pixel.exr").is_file()
    cached = {p.name.split(".")[0] for p in (tmp_path / "pycache").rglob("*.pyc")}
    assert {"cli", "renderer", "output"} <= cached
