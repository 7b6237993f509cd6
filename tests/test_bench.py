"""The benchmark harness: its JSON schema, --compare's ratios, a --quick --only run, the Pareto
front, round-robin timing, and the stencil theory the height chart draws. Nothing here times
anything against a threshold: speed is measured by the suite, never asserted."""

from __future__ import annotations

import copy
import importlib
import io
import json
import sys

import numpy as np
import pytest

from normaltools.bench import WORKLOADS, harness, workload_module
from normaltools.cli import bench as bench_cli
from normaltools.cli.main import main


def _document(medians, *, cpu="test CPU"):
    """A minimal valid document with one workload timing ``medians`` (contender → seconds)."""
    document = harness.new_document(quick=True, machine={"cpu": cpu, "cores": 2, "versions": {}, "opencl": None})
    result = harness.Result("a workload")
    for name, seconds in medians.items():
        result.timings[name] = harness.Timing([seconds], work=2.0, unit="Mpx")
    document["workloads"]["w"] = result.to_json(1.0)
    return json.loads(harness.document_text(document))


def test_compare_gives_old_over_new_median_for_contenders_in_both():
    old = _document({"a": 2.0, "b": 1.0, "gone": 1.0})
    new = _document({"a": 1.0, "b": 3.0, "c": 1.0})
    rows = {contender: speedup for _, contender, _, _, speedup in harness.compare(old, new)}
    assert rows == {"a": 2.0, "b": pytest.approx(1 / 3)}
    assert harness.verdict(2.0) == "2.00× faster"
    assert harness.verdict(1 / 3) == "3.00× slower"
    assert harness.verdict(1.02) == "same"
    out = io.StringIO()
    bench_cli.print_comparison(old, new, out=out)
    text = out.getvalue()
    assert "w: a" in text and "2.00× faster" in text and "w: b" in text and "3.00× slower" in text
    assert "gone" not in text and "w: c" not in text


def test_compare_says_when_the_machines_differ():
    out = io.StringIO()
    bench_cli.print_comparison(_document({"a": 1.0}, cpu="old CPU"), _document({"a": 1.0}), out=out)
    assert "another CPU" in out.getvalue()


def test_check_document_names_what_breaks_the_schema():
    good = _document({"a": 1.0})
    assert harness.check_document(copy.deepcopy(good)) == good
    for breaking, message in (
        (lambda d: d.pop("machine"), "missing 'machine'"),
        (lambda d: d.update(schema="other/1"), "schema"),
        (lambda d: d["workloads"]["w"].pop("charts"), "workloads.w: missing 'charts'"),
        (lambda d: d["workloads"]["w"]["timings"]["a"].pop("p90_s"), "timings.a: missing 'p90_s'"),
        (lambda d: d["workloads"]["w"]["timings"]["a"].update(median_s=0.0), "no positive time"),
        (
            lambda d: d["workloads"]["w"]["charts"].append(
                {"name": "x", "kind": "pie", "title": "", "x_label": "", "y_label": ""}
            ),
            "unknown kind",
        ),
    ):
        broken = copy.deepcopy(good)
        breaking(broken)
        with pytest.raises(harness.DocumentError, match=message):
            harness.check_document(broken)
    with pytest.raises(harness.DocumentError, match="not JSON"):
        harness.read_document("{")


def test_timing_spread_is_min_median_and_p90_of_the_repeats():
    timing = harness.Timing([5.0, 1.0, 3.0, 2.0, 4.0], work=10.0, unit="Mpx")
    assert (timing.min, timing.median) == (1.0, 3.0)
    assert timing.p90 == pytest.approx(4.6)  # linear interpolation between the 4th and 5th
    assert timing.per_second == pytest.approx(10.0 / 3.0)


def test_interleaved_runs_contenders_round_robin_after_a_warm_up():
    calls = []
    timed = harness.interleaved({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, repeats=3, warmup=1)
    assert calls == ["a", "b"] * 4
    assert {name: len(samples) for name, samples in timed.items()} == {"a": 3, "b": 3}  # counts, not times


def test_floor_ratio_is_time_over_a_copy_of_the_same_bytes():
    result = harness.Result("t")
    result.add_timings({"copy": [1.0], "work": [3.0], "other": [2.0]}, nbytes={"work": 200.0})
    result.set_floor("copy", 100.0)  # the copy moves 100 B in 1 s: 100 B/s
    assert result.timings["work"].floor_ratio == pytest.approx(3.0 / 2.0)  # 200 B would take 2 s
    assert result.timings["other"].floor_ratio is None
    assert result.floor["bandwidth_gb_s"] == pytest.approx(1e-7)


def test_pareto_front_of_a_closed_form_set():
    """On y = x (error grows with speed) every point is a trade, so all four are on the front;
    the same speeds at y = 2x are dominated, and so is (3, 5), which (4, 4) beats on both axes."""
    x = np.array([1.0, 2.0, 4.0, 8.0])
    xs = np.concatenate([x, x, [3.0]])
    ys = np.concatenate([x, 2 * x, [5.0]])
    front = harness.pareto_front(xs, ys)
    assert front == [0, 1, 2, 3]
    # A lower-is-better x (a cost): the same set mirrored.
    assert harness.pareto_front(1 / xs, ys, higher_x_is_better=False) == [3, 2, 1, 0]
    # Equal points do not dominate each other; a single point is its own front.
    assert harness.pareto_front([1.0, 1.0], [1.0, 1.0]) == [0, 1]
    assert harness.pareto_front([3.0], [7.0]) == [0]


def test_tradeoff_chart_carries_its_front_and_drops_missing_points():
    chart = harness.tradeoff_chart(
        "n",
        "t",
        "x",
        "y",
        [
            {"label": "fast", "x": 10.0, "y": 5.0},
            {"label": "exact", "x": 1.0, "y": 0.1},
            {"label": "worse", "x": 1.0, "y": 6.0},
            {"label": "unmeasured", "x": None, "y": 1.0},
        ],
    )
    assert chart["pareto"] == ["exact", "fast"]
    assert [p["label"] for p in chart["points"]] == ["fast", "exact", "worse"]


def test_every_workload_module_follows_the_contract():
    assert tuple(bench_cli.WORKLOAD_NAMES) == WORKLOADS
    for name in WORKLOADS:
        module = workload_module(name)
        assert module.NAME == name and module.TITLE and isinstance(module.IN_FULL_RUN, bool)
        assert callable(module.run)


def test_stencil_theory_is_what_the_filters_measure():
    """The height chart's dashed curves: the closed-form response on the exact gradient equals
    the NumPy reference's normals (float32 rounding aside) on a field of period 12."""
    import normaltools as nt

    height = workload_module("height")
    heights, exact = height.sinusoid(12, size=48)
    for filter in height.FILTERS:
        measured = nt.height_to_normal(heights, filter=filter, strength=height.STRENGTH, backend="numpy")
        theory = height.theoretical_normals(filter, 12, size=48)
        assert np.abs(measured - theory).max() < 1e-6, filter
    # ... and the theory is not the truth: Sobel's error at period 12 is of the order of degrees.
    assert height._angles(height.theoretical_normals("sobel3", 12, size=48), exact).max() > 1.0


def test_quick_run_of_one_workload_writes_a_valid_document_and_charts(tmp_path, capsys):
    pytest.importorskip("matplotlib", reason="the [test] extra installs matplotlib")
    out = tmp_path / "results"
    assert main(["bench", "--quick", "--only", "tessellation", "--out", str(out), "--backend", "numpy"]) == 0
    printed = capsys.readouterr().out
    assert "## tessellation" in printed and "tessellate ε=0.001 numpy" in printed
    document = harness.read_document((out / "bench.json").read_text(encoding="utf-8"))
    assert list(document["workloads"]) == ["tessellation"] and document["quick"] is True
    workload = document["workloads"]["tessellation"]
    assert {timing["unit"] for timing in workload["timings"].values()} == {"M triangles"}
    chosen = workload["figures"]["chosen"]["0.001"]
    assert chosen["max_distance"] <= 1e-3  # the tolerance rule keeps its promise
    names = {chart["name"] for chart in workload["charts"]}
    for name in names:
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in (out / f"{name}.svg").read_bytes()[:1000]
    # --compare against itself: every contender "same"
    assert (
        main(
            [
                "bench",
                "--quick",
                "--only",
                "tessellation",
                "--out",
                str(out),
                "--backend",
                "numpy",
                "--no-charts",
                "--compare",
                str(out / "bench.json"),
            ]
        )
        == 0
    )
    assert "compared with the run of" in capsys.readouterr().out


def test_usage_errors(tmp_path, capsys):
    assert main(["bench", "--only", "nothing"]) == 2
    not_json = tmp_path / "old.json"
    not_json.write_text("[]")
    assert main(["bench", "--only", "tessellation", "--compare", str(not_json), "--out", str(tmp_path)]) == 2
    assert "not a normaltools bench document" in capsys.readouterr().err
    assert main(["bench", "--set", "height", "--out", str(tmp_path)]) == 2
    assert "NAME.KEY=VALUE" in capsys.readouterr().err
    assert not (tmp_path / "bench.json").exists()


def test_a_setting_of_the_wrong_kind_is_a_usage_error(tmp_path, capsys):
    assert main(["bench", "--only", "startup", "--set", "startup.repeat=x", "--no-charts", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--set startup.repeat=x: a value does not suit its workload" in err and "internal error" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bench.json").exists()


def test_missing_matplotlib_is_asked_for_by_name(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    assert main(["bench", "--quick", "--only", "tessellation", "--out", str(tmp_path)]) == 1
    assert "normaltools[bench]" in capsys.readouterr().err
    assert not (tmp_path / "bench.json").exists()


def test_settings_parse_numbers():
    assert bench_cli.parse_settings(
        ["height.size=64", "end_to_end.memory_size=0", "height.x=1.5", "codec.name=abc"]
    ) == {"height": {"size": 64, "x": 1.5}, "end_to_end": {"memory_size": 0}, "codec": {"name": "abc"}}


def test_package_imports_without_matplotlib():
    for name in ("normaltools.bench", "normaltools.bench.harness", "normaltools.bench.charts"):
        importlib.import_module(name)


def test_scale_parts_are_chosen_by_settings_and_the_png_writers_agree(tmp_path, capsys):
    """``--set scale.parts`` picks the parts (an unknown one, or ``stream`` without its size, is a
    usage error); the PNG part times every writer on each map, records its bytes, and has checked
    that every writer's file decodes to the map's pixels."""
    assert (
        main(
            [
                "bench",
                "--only",
                "scale",
                "--set",
                "scale.parts=library,nothing",
                "--out",
                str(tmp_path),
                "--no-charts",
                "--backend",
                "numpy",
            ]
        )
        == 2
    )
    assert "unknown part nothing" in capsys.readouterr().err
    assert (
        main(
            [
                "bench",
                "--only",
                "scale",
                "--set",
                "scale.parts=stream",
                "--out",
                str(tmp_path),
                "--no-charts",
                "--backend",
                "numpy",
            ]
        )
        == 2
    )
    assert "scale.stream=SIZE" in capsys.readouterr().err
    assert (
        main(
            [
                "bench",
                "--quick",
                "--only",
                "scale",
                "--set",
                "scale.parts=png",
                "--set",
                "scale.size=32",
                "--set",
                "scale.repeat=1",
                "--out",
                str(tmp_path),
                "--no-charts",
                "--backend",
                "numpy",
            ]
        )
        == 0
    )
    workload = harness.read_document((tmp_path / "bench.json").read_text(encoding="utf-8"))["workloads"]["scale"]
    maps = workload["figures"]["png"]["bytes"]
    assert {"grainy", "smooth"} <= set(maps)
    for name, sizes in maps.items():
        assert sizes and all(size > 0 for size in sizes.values())
        assert {f"png {name}: {writer}" for writer in sizes} <= set(workload["timings"])
