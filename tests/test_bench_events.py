"""`tlight bench --events` (app/bench/events.py): the events read from the scene, each
figure on images whose answer is known, and a whole run on a short copy of the dynamic
scene."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from app.bench import events
from app.cli import main
from app.paths import shipped_scene
from app.scene import load_scene
from app.shared import TEMPORAL_FILTERS


def test_the_dynamic_scene_events_come_from_its_keyframes() -> None:
    ev = events.scene_events(load_scene(shipped_scene("dynamic")))
    # The quad light's radiance steps to 0 at t = 0.8 s, frame 24 at 30 fps; meshes[2] moves.
    assert ev == events.Events(frames=48, switch=24, moving=(2,))
    assert list(ev.steady) == list(range(16, 24)) and list(ev.steady_after) == list(range(40, 48))


def test_a_scene_without_a_switch_is_one_line(capsys) -> None:
    with pytest.raises(events.EventsError, match=r"cornell.toml: no light switches off"):
        events.scene_events(load_scene(shipped_scene("cornell")))
    assert main(["bench", "--events", "cornell"]) == 2
    err = capsys.readouterr().err
    assert "cornell.toml: no light switches off" in err and "Traceback" not in err
    assert main(["bench", "--events", "--max-reference-spp", "64"]) == 2
    assert "--events: --max-reference-spp is not used" in capsys.readouterr().err
    assert main(["bench", "--events", "--peers"]) == 2


def _sequence(frames: int = 20, size: int = 12) -> tuple[events.Events, np.ndarray,
                                                          np.ndarray]:
    """A 1-pixel-wide object (mesh 1) sliding one column per frame over a floor (mesh 0),
    and a truth that varies by pixel and frame."""
    mesh = np.zeros((frames, size, size), np.float32)
    for i in range(frames):
        mesh[i, :, i % size] = 1.0
    rng = np.random.default_rng(3)
    truth = rng.uniform(0.5, 1.5, (frames, size, size, 3)).astype(np.float32)
    return events.Events(frames, 10, (1,)), mesh, truth


def test_ghost_is_the_energy_left_where_the_object_was_by_age() -> None:
    ev, mesh, truth = _sequence()
    result = truth.copy()
    on = mesh == 1.0
    for i in range(3, ev.frames):
        # 20% too bright two frames after the object left (covered at i - 3, not since).
        left = on[i - 3] & ~on[i - 2:i + 1].any(0)
        result[i][left] *= 1.2
    s = events.score({"irradiance": result, "mesh": mesh, "timers": {}}, truth, ev)
    assert s["ghost"]["0"]["offset"] == pytest.approx(0.0, abs=1e-6)
    assert s["ghost"]["1"]["offset"] == pytest.approx(0.0, abs=1e-6)
    assert s["ghost"]["2"]["offset"] == pytest.approx(0.2, rel=1e-5)
    assert s["ghost"]["2"]["offset_se"] == pytest.approx(0.0, abs=1e-6)  # every frame alike
    assert s["ghost"]["2"]["pixels"] == (ev.frames - 3) * 12
    assert s["steady"] > 0 and s["lag"] == 0  # the ghost is in every frame alike


def test_lag_counts_the_frames_until_the_error_is_back_to_its_steady_level() -> None:
    ev, mesh, truth = _sequence()
    result = truth * 1.05  # a steady error everywhere
    for k, scale in enumerate((2.0, 1.6, 1.3)):  # the switch and the two frames after
        result[ev.switch + k] = truth[ev.switch + k] * scale
    s = events.score({"irradiance": result, "mesh": mesh, "timers": {}}, truth, ev)
    assert s["lag"] == 3 and s["lag_after"] == 3
    assert s["relmse"][ev.switch] > s["relmse"][ev.switch + 3]


def test_energy_offset_standard_error_is_the_jackknife_over_frames() -> None:
    rng = np.random.default_rng(5)
    energy = np.stack([rng.uniform(9, 11, 40), np.full(40, 10.0)], 1)
    offset, se = events._energy_offset(energy)
    assert offset == pytest.approx(energy[:, 0].mean() / 10 - 1)
    # For a fixed denominator the jackknife of a mean is the standard error of the mean.
    assert se == pytest.approx(energy[:, 0].std(ddof=1) / 10 / math.sqrt(40), rel=1e-6)


def _row(lag: int | None, ghost: float) -> dict:
    return {"lag": lag, "ghost": {str(events.GHOST_AGE): {"offset": ghost, "offset_se": 0.01}}}


@pytest.mark.parametrize(("asvgf", "svgf", "met"), [
    (_row(1, -0.02), _row(13, -0.04), [True, True, True, True, None]),
    (_row(5, 0.08), _row(5, -0.04), [False, False, False, False, None]),
    (_row(None, 0.0), _row(None, 0.0), [False, True, False, False, None]),
])
def test_criteria_read_the_default_and_svgf_rows(asvgf, svgf, met) -> None:
    data = {"results": {"t/asvgf": asvgf, "t/svgf": svgf}, "temporal_cost": {"ratio": 1.3}}
    assert [m for _, _, m in events.criteria(data)] == met


def _short_dynamic(tmp_path: Path) -> Path:
    """dynamic.toml at 18 frames: the switch at frame 9 (0.3 s), the box across in 0.6 s."""
    text = shipped_scene("dynamic").read_text()
    text = text.replace("frames = 48", "frames = 18").replace("time = 0.8", "time = 0.3")
    text = text.replace("time = 1.6", "time = 0.6")
    path = tmp_path / "short_dynamic.toml"
    path.write_text(text)
    return path


def test_events_bench_writes_its_report_from_the_runs(tmp_path) -> None:
    scene = _short_dynamic(tmp_path)
    out = tmp_path / "out"
    assert main(["bench", "--events", str(scene), "--quick", "--size", "24x24",
                 "--reference-spp", "4", "--out", str(out)]) == 0
    data = json.loads((out / "events.json").read_text())
    assert data["events"] == {"frames": 18, "switch": 9, "moving": [2]}
    assert data["truth_spp"] == 8  # two halves of --reference-spp 4
    assert set(data["results"]) == {f"{e}/{t}" for e in ("t", "sh", "rgb")
                                    for t in TEMPORAL_FILTERS}
    for s in data["results"].values():
        assert len(s["relmse"]) == 18 and all(map(math.isfinite, s["relmse"]))
        assert all(g["pixels"] > 0 for g in s["ghost"].values())
    # Computed, not constant: svgf and asvgf differ, and the costs are measured.
    assert data["results"]["t/svgf"]["relmse"] != data["results"]["t/asvgf"]["relmse"]
    cost = data["temporal_cost"]
    assert cost["median_ms"]["svgf"] > 0 and cost["median_ms"]["asvgf"] > 0
    assert cost["ratio"] == pytest.approx(cost["median_ms"]["asvgf"] / cost["median_ms"]["svgf"])
    report = (out / "events.md").read_text()
    lag = data["results"]["t/asvgf"]["lag"]
    assert re.search(rf"\| lag after the switch <= 4 frames \| {lag} frames \|", report)
    assert f"{cost['ratio']:.2f}x" in report
    # Nothing half-written is left: no temporary beside the outputs.
    assert sorted(p.name for p in out.iterdir()) == ["cache", "events.json", "events.md"]
