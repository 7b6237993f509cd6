"""The benchmark charts are readable: drawn from ``docs/images/bench.json`` (every chart of the last
full run) and from synthetic charts made to be hard (a tight cluster of long labels, a log axis
spanning less than a decade), each figure is measured with matplotlib's renderer — the boxes the
text really takes on the canvas, not a guess from string lengths:

- no two point labels (or their numbers in the key) overlap, none covers a marker, and every one
  lies inside the axes;
- every legend lies outside the axes' data area and inside the figure;
- every label is drawn: beside its point, or as a number there and spelt out in the key;
- every log axis has at least three labelled ticks, and no two tick labels overlap;
- a chart with a default contender draws its marker at the default's point and names it in the
  legend.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from normaltools.bench import harness

pytest.importorskip("matplotlib", reason="the [test] extra installs matplotlib")

from normaltools.bench import charts  # noqa: E402  (after the skip: its figures need matplotlib)

BENCH_JSON = Path(__file__).resolve().parent.parent / "docs" / "images" / "bench.json"

#: Boxes that share less than this many pixels each way are not overlapping (antialiasing).
SLACK_PX = 0.5


def _documented_charts():
    document = json.loads(BENCH_JSON.read_text(encoding="utf-8"))
    return [chart for workload in document["workloads"].values() for chart in workload["charts"]]


def _crowded_tradeoff():
    """20 contenders with long names within 30% of each other on both axes, one the default, and
    two ten times away that stretch the axes: the 20 share a few dozen pixels (some the
    same few), and their labels cannot all sit next to their points."""
    random = np.random.default_rng(20)
    points = [
        {
            "label": f"contender number {i} with a long name",
            "x": float(10 * (1 + 0.3 * random.random())),
            "y": float(1 + 0.3 * random.random()),
            "group": ("first", "second", "third")[i % 3],
            "default": i == 7,
        }
        for i in range(20)
    ]
    points += [{"label": "slow", "x": 1.0, "y": 10.0}, {"label": "fast", "x": 100.0, "y": 0.1}]
    return harness.tradeoff_chart("crowded", "20 points in a tight cluster", "throughput", "error", points)


def _narrow_tradeoff():
    """Both axes within a factor of 1.3: no decade, and no 2 or 5 of one, falls inside them."""
    points = [
        {"label": name, "x": x, "y": y, "default": name == "b"}
        for name, x, y in (("a", 1.1, 3.1), ("b", 1.2, 3.3), ("c", 1.4, 3.6))
    ]
    return harness.tradeoff_chart("narrow", "a narrow range", "throughput", "error", points, y_floor=1e-9)


CHARTS = [*_documented_charts(), _crowded_tradeoff(), _narrow_tradeoff()]


#: The charts with a default contender (the tradeoff charts; a curves chart has none).
WITH_DEFAULT = [chart for chart in CHARTS if any(point.get("default") for point in chart.get("points", []))]


def _drawn(chart):
    """(chart, figure, axes, renderer) with the figure drawn as it is saved."""
    plt = charts.pyplot()
    fig = charts.figure(chart)
    fig.canvas.draw()
    try:
        yield chart, fig, fig.axes[0], fig.canvas.get_renderer()  # pyright: ignore[reportAttributeAccessIssue]
    finally:
        plt.close(fig)


@pytest.fixture(params=CHARTS, ids=[chart["name"] for chart in CHARTS])
def drawn(request):
    """Every chart, drawn (``_drawn``)."""
    yield from _drawn(request.param)


@pytest.fixture(params=WITH_DEFAULT, ids=[chart["name"] for chart in WITH_DEFAULT])
def drawn_with_default(request):
    """Every chart with a default contender, drawn (``_drawn``)."""
    yield from _drawn(request.param)


def _overlap(a, b):
    """Whether two display-space boxes share more than `SLACK_PX` each way."""
    return min(a.x1, b.x1) - max(a.x0, b.x0) > SLACK_PX and min(a.y1, b.y1) - max(a.y0, b.y0) > SLACK_PX


def _inside(inner, outer):
    return (
        inner.x0 >= outer.x0 - SLACK_PX
        and inner.x1 <= outer.x1 + SLACK_PX
        and inner.y0 >= outer.y0 - SLACK_PX
        and inner.y1 <= outer.y1 + SLACK_PX
    )


def _label_boxes(ax, renderer):
    return [
        (text.get_text(), text.get_window_extent(renderer))
        for text in ax.texts
        if text.get_visible() and text.get_text().strip()
    ]


def _marker_boxes(ax, fig):
    """(centre x, centre y, radius) in pixels of every marker drawn in the axes."""
    from matplotlib.collections import PathCollection

    scale = fig.dpi / 72.0
    markers = []
    for collection in ax.collections:
        if not isinstance(collection, PathCollection) or not collection.get_visible():
            continue
        centres = collection.get_offset_transform().transform(collection.get_offsets())
        sizes = np.broadcast_to(np.asarray(collection.get_sizes(), float), (len(centres),))
        for (x, y), size in zip(centres, sizes):
            markers.append((x, y, np.sqrt(size) * scale / 2))
    for line in ax.lines:
        if line.get_visible() and line.get_marker() not in (None, "None", "none", "", " "):
            for x, y in line.get_transform().transform(line.get_xydata()):
                markers.append((x, y, line.get_markersize() * scale / 2))
    return markers


def _legends(ax, fig):
    return [legend for legend in [ax.get_legend(), *fig.legends] if legend is not None]


def test_point_labels_do_not_overlap_each_other_or_the_markers_and_stay_in_the_axes(drawn):
    _, fig, ax, renderer = drawn
    labels = _label_boxes(ax, renderer)
    for (a, box_a), (b, box_b) in itertools.combinations(labels, 2):
        assert not _overlap(box_a, box_b), f"labels {a!r} and {b!r} overlap"
    axes_box = ax.get_window_extent(renderer)
    markers = _marker_boxes(ax, fig)
    for text, box in labels:
        assert _inside(box, axes_box), f"label {text!r} leaves the axes"
        for x, y, radius in markers:
            if not (axes_box.x0 <= x <= axes_box.x1 and axes_box.y0 <= y <= axes_box.y1):
                continue
            nearest_x, nearest_y = np.clip(x, box.x0, box.x1), np.clip(y, box.y0, box.y1)
            distance = np.hypot(x - nearest_x, y - nearest_y)
            assert distance >= radius - SLACK_PX, f"label {text!r} covers the marker at ({x:.0f}, {y:.0f}) px"


def _labelled(chart):
    """The names a chart labels: every point of a tradeoff chart of up to 30, else its front and
    its default; the chosen points of a curves chart."""
    if chart["kind"] == "curves":
        return [text for series in chart["series"] for text in series.get("labels", [])]
    points = chart["points"]
    if len(points) <= 30:
        return [point["label"] for point in points]
    return [*chart["pareto"], *(point["label"] for point in points if point.get("default"))]


def test_every_label_is_drawn_beside_its_point_or_by_number_in_the_key(drawn):
    chart, fig, ax, renderer = drawn
    in_axes = [text for text, _ in _label_boxes(ax, renderer)]
    keys = [legend for legend in fig.legends if legend.get_title().get_text() == "labels by number"]
    entries = [" ".join(text.get_text().split()) for key in keys for text in key.get_texts()]
    for entry in entries:
        assert entry.split()[0] in in_axes, f"key entry {entry!r}: its number is not drawn"
    shown = [" ".join(text.split()) for text in in_axes] + entries
    for name in _labelled(chart):
        assert any(name in text for text in shown), f"{name!r} is labelled nowhere"


def test_the_legend_lies_outside_the_data_area(drawn):
    _, fig, ax, renderer = drawn
    axes_box = ax.get_window_extent(renderer)
    legends = _legends(ax, fig)
    assert legends
    for legend in legends:
        assert not _overlap(legend.get_window_extent(renderer), axes_box), "a legend covers the data"
        assert _inside(legend.get_window_extent(renderer), fig.bbox), "a legend leaves the figure"
    for text, box in _label_boxes(ax, renderer):
        for legend in legends:
            assert not _overlap(box, legend.get_window_extent(renderer)), f"label {text!r} runs into a legend"


def test_log_axes_have_three_labelled_ticks_that_do_not_overlap(drawn):
    _, _, ax, renderer = drawn
    for axis, scale, which in ((ax.xaxis, ax.get_xscale(), 0), (ax.yaxis, ax.get_yscale(), 1)):
        low, high = sorted(axis.get_view_interval())
        labels = [
            label
            for label in [*axis.get_majorticklabels(), *axis.get_minorticklabels()]
            if label.get_visible() and label.get_text().strip() and low <= label.get_position()[which] <= high
        ]
        if scale == "log":
            assert len(labels) >= 3, f"{axis.axis_name}: {len(labels)} labelled ticks on a log axis"
        boxes = [(label.get_text(), label.get_window_extent(renderer)) for label in labels]
        for (a, box_a), (b, box_b) in itertools.combinations(boxes, 2):
            assert not _overlap(box_a, box_b), f"{axis.axis_name} tick labels {a!r} and {b!r} overlap"


def test_the_default_is_marked_and_named_in_the_legend(drawn_with_default):
    chart, fig, ax, _ = drawn_with_default
    defaults = [point for point in chart.get("points", []) if point.get("default")]
    floor = chart.get("y_floor")
    legend_texts = [text.get_text() for legend in _legends(ax, fig) for text in legend.get_texts()]
    for point in defaults:
        assert any("default" in text and point["label"] in text for text in legend_texts), legend_texts
        y = max(point["y"], floor) if floor else point["y"]
        where = ax.transData.transform((point["x"], y))
        marks = [
            collection
            for collection in ax.collections
            if str(collection.get_label()).startswith("default")
            and np.any(
                np.all(np.isclose(collection.get_offset_transform().transform(collection.get_offsets()), where), axis=1)
            )
        ]
        assert marks, f"no default marker at {point['label']!r}"
