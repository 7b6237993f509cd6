"""The charting half of the benchmark suite: every chart of a benchmark document, drawn with
matplotlib (the optional ``[bench]`` extra) as PNG and SVG.

Two kinds, both read from the chart's own data in the JSON (so a chart can be redrawn without
measuring again):

- ``tradeoff``: error (log) against throughput or cost (log), one colour per group, the Pareto
  front as a line through the points no other beats on both axes, the default ringed by a star
  and named in the legend, an optional reference line (``normalize()`` for cube maps);
- ``curves``: lines of y against x (measured solid, theory dashed, chosen points as markers).

Readability is measured, not hoped for. The layout (title, note, legends right of the axes, the
key below them) is settled first and then frozen; each point label is then placed by a search
over offsets around its point, in rings of growing distance, against the boxes the renderer says
the text takes: a place is taken only if the box stays inside the axes and clear of every marker,
every label and leader already placed (lines crossed cost extra but are allowed). A label with no
such place is replaced by a number, placed the same way, and spelt out in a numbered key below
the axes. No library does this for us: matplotlib places legends, not annotations, and the
adjustText package moves labels by repulsion without promising the result is free of overlaps.
Log axes get at least three labelled ticks (decades; 1, 3; 1, 2, 5; 1, 2, 3, 5 per decade; plain
ticks on a range too narrow for those).
"""

from __future__ import annotations

import dataclasses
import io
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

#: Modest sizes keep the committed images small.
SIZE_INCHES = (9.0, 4.8)  # the legend sits right of the axes, the key (if any) below
PNG_DPI = 80  # also the dpi the labels are placed at: the PNG is the canvas they were measured on
LABEL_FONTSIZE = 6

#: Gaps (pixels between the marker's edge and the label's box) tried in turn; a label farther
#: than `LEADER_PX` from its point gets a thin line to it; past `LABEL_REACH_PX` a label becomes
#: a number in the key, and a number may go as far as the last ring.
RINGS_PX = (2, 5, 9, 14, 20, 28, 38, 50, 65, 85, 110, 140)
LEADER_PX = 5
LABEL_REACH_PX = 50
#: A place whose box is within its own gap plus `AMBIGUITY_PX` of another marker could be read as
#: that marker's label: it costs `AMBIGUITY_COST` pixels more, and gets a leader.
AMBIGUITY_PX = 4
AMBIGUITY_COST = 12
#: Points whose centres are this close are labelled together.
COINCIDENT_PX = 3.0
#: Key entries are wrapped at this many characters.
KEY_ENTRY_CHARACTERS = 80
#: Rounds of layout and placement: each may add to the key the labels the last could not place.
LABEL_ROUNDS = 6
#: Clearance in pixels kept between a label's box and anything it must not touch.
CLEARANCE_PX = 1.5
#: What crossing a drawn line costs a candidate place, in pixels of extra distance.
LINE_CROSSING_COST = 30


class MatplotlibMissing(ImportError):
    pass


def pyplot():
    """matplotlib.pyplot on the Agg backend, set for small, stable SVGs; raises `MatplotlibMissing` when
    matplotlib is not installed (the command line checks this before any work)."""
    try:
        import matplotlib
    except ImportError as error:
        raise MatplotlibMissing(
            "the charts need matplotlib: pip install 'normaltools[bench]' (or pip install matplotlib)"
        ) from error
    matplotlib.use("Agg")
    matplotlib.rcParams["svg.fonttype"] = "none"  # text as text: small SVGs
    matplotlib.rcParams["svg.hashsalt"] = "normaltools"  # stable ids: regenerated SVGs diff cleanly
    import matplotlib.pyplot as plt

    return plt


@dataclasses.dataclass
class _Label:
    """A point to label, in data coordinates; ``bold`` for the default."""

    text: str
    x: float
    y: float
    bold: bool = False


def _merge_coincident(ax, labels) -> list:
    """One label for the points drawn within `COINCIDENT_PX` of an earlier one (one can't be told
    from the other): their names joined, at the earlier one's point."""
    centres = ax.transData.transform([(label.x, label.y) for label in labels]) if labels else np.zeros((0, 2))
    groups: list = []  # each a list of indices; its first is the point the label points to
    for index, centre in enumerate(centres):
        group = next((g for g in groups if np.hypot(*(centres[g[0]] - centre)) < COINCIDENT_PX), None)
        if group is None:
            groups.append([index])
        else:
            group.append(index)
    return [
        _Label(
            " / ".join(labels[i].text for i in group),
            labels[group[0]].x,
            labels[group[0]].y,
            bold=any(labels[i].bold for i in group),
        )
        for group in groups
    ]


def _colours(names):
    import matplotlib

    # tab10 is a ListedColormap (typed as any Colormap)
    palette = matplotlib.colormaps["tab10"].colors  # pyright: ignore[reportAttributeAccessIssue]
    return {name: palette[i % len(palette)] for i, name in enumerate(dict.fromkeys(names))}


def _tradeoff(ax, chart) -> list:
    points = chart["points"]
    floor = chart.get("y_floor")

    def y_of(point):
        return max(point["y"], floor) if floor else point["y"]

    colours = _colours(point.get("group", "") for point in points)
    for group, colour in colours.items():
        members = [p for p in points if p.get("group", "") == group]
        ax.scatter(
            [p["x"] for p in members], [y_of(p) for p in members], s=28, color=colour, label=group or None, zorder=3
        )
    by_label = {point["label"]: point for point in points}
    front = [by_label[label] for label in chart["pareto"] if label in by_label]
    if front:
        ax.plot(
            [p["x"] for p in front],
            [y_of(p) for p in front],
            color="0.35",
            linewidth=1,
            linestyle="-",
            zorder=2,
            label="Pareto front",
        )
    defaults = [point for point in points if point.get("default")]
    for point in defaults:
        ax.scatter(
            [point["x"]],
            [y_of(point)],
            marker="*",
            s=220,
            facecolor="none",
            edgecolor="black",
            linewidth=1.2,
            zorder=4,
            label=f"default: {point['label']}",
        )
    reference = chart.get("reference")
    if reference:
        ax.axvline(reference["x"], color="black", linestyle=":", linewidth=1, label=reference["label"])
    ax.set_xscale("log")
    ax.set_yscale("log")
    # the default first, then the front, then the rest: the first placed get the nearest places
    labelled = defaults + [p for p in front if p not in defaults]
    if len(points) <= 30:  # a crowded chart labels its default and its front only
        labelled += [p for p in points if p not in labelled]
    return [_Label(p["label"], p["x"], y_of(p), bold=bool(p.get("default"))) for p in labelled]


def _curves(ax, chart) -> list:
    groups = [series.get("group", series["label"]) for series in chart["series"]]
    colours = _colours(groups)
    labels = []
    for series, group in zip(chart["series"], groups):
        style = series.get("style", "solid")
        colour = colours[group] if any(s.get("group") for s in chart["series"]) else None
        if style == "markers":
            ax.scatter(
                series["x"], series["y"], marker="*", s=160, color=colour or "black", zorder=4, label=series["label"]
            )
            labels += [_Label(text, x, y) for x, y, text in zip(series["x"], series["y"], series.get("labels", []))]
        else:
            ax.plot(
                series["x"],
                series["y"],
                linestyle="-" if style == "solid" else "--",
                marker="o" if style == "solid" else None,
                markersize=3,
                linewidth=1.2,
                color=colour,
                label=series["label"],
            )
    ax.set_xscale(chart.get("x_scale", "log"))
    ax.set_yscale(chart.get("y_scale", "log"))
    return labels


def _log_ticks(axis):
    """At least three labelled ticks on a log axis: the decades where three fit in the view,
    else 1, 3 / 1, 2, 5 / 1, 2, 3, 5 per decade, else plain (linear) ticks for a range narrower
    than those; labelled 0.1, 1, 10 … (no 2×10⁰ minor labels)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    low, high = sorted(axis.get_view_interval())
    decades = range(int(np.floor(np.log10(low))), int(np.ceil(np.log10(high))) + 1)
    locator = None
    for subs in ((1.0,), (1.0, 3.0), (1.0, 2.0, 5.0), (1.0, 2.0, 3.0, 5.0)):
        # counted here: LogLocator itself turns into a linear AutoLocator below two ticks
        if sum(low <= sub * 10.0**decade <= high for decade in decades for sub in subs) >= 3:
            locator = LogLocator(base=10, subs=subs, numticks=12)  # up to 12 decades, every one
            break
    if locator is None:
        plain = MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10])
        if sum(low <= tick <= high for tick in plain.tick_values(low, high)) >= 3:
            locator = plain
        else:  # no rounder ticks than the quartiles of the range
            locator = FixedLocator([float(f"{tick:.2g}") for tick in np.geomspace(low, high, 5)[1:-1]])
    axis.set_major_locator(locator)
    axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    axis.set_minor_formatter(NullFormatter())


def _marker_discs(ax) -> np.ndarray:
    """(centre x, centre y, radius) in pixels of every marker the axes draw."""
    from matplotlib.collections import PathCollection

    scale = ax.figure.dpi / 72.0
    discs = [np.zeros((0, 3))]
    for collection in ax.collections:
        offsets = np.asarray(collection.get_offsets())
        if isinstance(collection, PathCollection) and len(offsets):
            centres = collection.get_offset_transform().transform(offsets)
            sizes = np.broadcast_to(np.asarray(collection.get_sizes(), float), (len(centres),))
            discs.append(np.column_stack([centres, np.sqrt(sizes) * scale / 2]))
    for line in ax.lines:
        if line.get_marker() not in (None, "None", "none", "", " "):
            centres = line.get_transform().transform(line.get_xydata())
            discs.append(np.column_stack([centres, np.full(len(centres), line.get_markersize() * scale / 2)]))
    return np.concatenate(discs)


def _line_samples(ax, step_px=3.0) -> np.ndarray:
    """Points every ``step_px`` along the lines the axes draw (fronts, curves, reference lines)."""
    samples = [np.zeros((0, 2))]
    for line in ax.lines:
        if line.get_linestyle() in ("None", "none", "", " "):
            continue
        vertices = line.get_transform().transform(line.get_xydata())
        for start, end in zip(vertices[:-1], vertices[1:]):
            count = max(2, int(np.hypot(*(end - start)) / step_px) + 1)
            samples.append(start + np.linspace(0, 1, count)[:, None] * (end - start))
    return np.concatenate(samples)


def _directions():
    """Unit directions on the square (the box's corner or edge sits at the gap from the marker),
    24 of them: right first, then the diagonals, above and below, left, then those between."""
    main = [0, 45, -45, 90, -90, 135, -135, 180]
    between = [22.5, -22.5, 67.5, -67.5, 112.5, -112.5, 157.5, -157.5]
    finer = [11.25, -11.25, 33.75, -33.75, 56.25, -56.25, 78.75, -78.75]
    finer += [101.25, -101.25, 123.75, -123.75, 146.25, -146.25, 168.75, -168.75]
    angles = np.deg2rad(main + between + finer)
    unit = np.column_stack([np.cos(angles), np.sin(angles)])
    return unit / np.abs(unit).max(axis=1, keepdims=True)


class _Placer:
    """Places boxes of text around points, each clear of the markers and of what it placed before."""

    def __init__(self, ax):
        box = ax.get_window_extent()
        self.bounds = (box.x0 + 1, box.y0 + 1, box.x1 - 1, box.y1 - 1)
        self.markers = _marker_discs(ax)
        self.lines = _line_samples(ax)
        self.boxes = np.zeros((0, 4))  # placed labels: x0, y0, x1, y1
        self.leaders = np.zeros((0, 2))  # points along placed leader lines

    def place(self, centre, radius, width, height, reach):
        """The centre of the cheapest clear place for a ``width`` × ``height`` box around a marker
        of ``radius`` at ``centre``, with the leader's end (or None), or None where none is clear."""
        centres, gaps = [], []
        for gap in (gap for gap in RINGS_PX if gap <= reach):
            offsets = _directions() * [width / 2 + radius + gap, height / 2 + radius + gap]
            centres.append(centre + offsets)
            gaps.append(np.full(len(offsets), gap, float))
        centres, gaps = np.concatenate(centres), np.concatenate(gaps)
        half = np.array([width / 2, height / 2])
        boxes = np.column_stack([centres - half, centres + half])
        clear = (
            (boxes[:, 0] >= self.bounds[0])
            & (boxes[:, 1] >= self.bounds[1])
            & (boxes[:, 2] <= self.bounds[2])
            & (boxes[:, 3] <= self.bounds[3])
        )
        gaps_to_markers = _box_disc_gaps(boxes, self.markers) if len(self.markers) else np.full((len(boxes), 1), np.inf)
        clear &= ~(gaps_to_markers < CLEARANCE_PX).any(axis=1)
        others = np.hypot(*(self.markers[:, :2] - centre).T) > 0.5 if len(self.markers) else np.zeros(1, bool)
        # ambiguous: another marker is about as near the box as its own; such a place costs more
        # and gets a leader
        nearest_other = np.where(others[None, :], gaps_to_markers, np.inf).min(axis=1)
        ambiguous = nearest_other < gaps + AMBIGUITY_PX
        clear &= ~_boxes_overlap(boxes, self.boxes)
        clear &= ~_boxes_hold_points(boxes, self.leaders, CLEARANCE_PX)
        cost = gaps + LINE_CROSSING_COST * _boxes_hold_points(boxes, self.lines, 0) + AMBIGUITY_COST * ambiguous
        cost += np.arange(len(cost)) * 1e-3  # ties: the order of the directions
        for index in np.argsort(np.where(clear, cost, np.inf)):
            if not clear[index]:
                return None
            leader = None
            if gaps[index] > LEADER_PX or (ambiguous[index] and gaps[index] >= RINGS_PX[1]):
                leader = _nearest_on_box(centre, boxes[index])
                if _segment_crosses(centre, leader, self.boxes, radius):
                    continue
            self.boxes = np.vstack([self.boxes, boxes[index]])
            if leader is not None:
                count = max(2, int(np.hypot(*(leader - centre)) / 2))
                self.leaders = np.vstack([self.leaders, centre + np.linspace(0, 1, count)[:, None] * (leader - centre)])
            return centres[index], leader
        return None


def _boxes_overlap(boxes, placed):
    if not len(placed):
        return np.zeros(len(boxes), bool)
    c = CLEARANCE_PX
    return (
        (boxes[:, None, 0] < placed[None, :, 2] + c)
        & (boxes[:, None, 2] > placed[None, :, 0] - c)
        & (boxes[:, None, 1] < placed[None, :, 3] + c)
        & (boxes[:, None, 3] > placed[None, :, 1] - c)
    ).any(axis=1)


def _box_disc_gaps(boxes, discs):
    """(boxes, discs) pixels from each box to each disc's edge (negative: the box covers it)."""
    nearest_x = np.clip(discs[None, :, 0], boxes[:, None, 0], boxes[:, None, 2])
    nearest_y = np.clip(discs[None, :, 1], boxes[:, None, 1], boxes[:, None, 3])
    return np.hypot(nearest_x - discs[None, :, 0], nearest_y - discs[None, :, 1]) - discs[None, :, 2]


def _boxes_hold_points(boxes, points, clearance):
    if not len(points):
        return np.zeros(len(boxes), bool)
    c = clearance
    return (
        (points[None, :, 0] > boxes[:, None, 0] - c)
        & (points[None, :, 0] < boxes[:, None, 2] + c)
        & (points[None, :, 1] > boxes[:, None, 1] - c)
        & (points[None, :, 1] < boxes[:, None, 3] + c)
    ).any(axis=1)


def _nearest_on_box(point, box):
    return np.clip(point, box[:2], box[2:])


def _segment_crosses(start, end, boxes, skip_px):
    """Whether the segment from ``start`` (leaving out its first ``skip_px``) to ``end`` passes
    through any of ``boxes``."""
    length = np.hypot(*(end - start))
    if length <= skip_px or not len(boxes):
        return False
    along = np.linspace(skip_px / length, 1, max(2, int(length / 2)))[:, None]
    return bool(_boxes_hold_points(boxes, start + along * (end - start), CLEARANCE_PX).any())


def _place_labels(ax, labels, numbers, unlabelled, *, final):
    """Draw ``labels`` in the axes of the frozen layout: those in ``numbers`` (index → number) as
    their number, the rest as their text, those in ``unlabelled`` not at all. Returns what failed:
    (indices whose text found no place, indices whose number found none)."""
    renderer = ax.figure.canvas.get_renderer()  # pyright: ignore[reportAttributeAccessIssue]
    placer = _Placer(ax)
    discs = _marker_discs(ax)
    text_reach = RINGS_PX[-1] if final else LABEL_REACH_PX  # no later key to go to: as far as a number
    texts = [i for i in range(len(labels)) if i not in numbers and i not in unlabelled]
    # the default's name first, then the numbers (small, they fit where names do not), then names
    order = [i for i in texts if labels[i].bold] + sorted(numbers) + [i for i in texts if not labels[i].bold]
    texts_failed, numbers_failed = set(), set()
    for index in order:
        label = labels[index]
        centre = ax.transData.transform((label.x, label.y))
        distances = np.hypot(*(discs[:, :2] - centre).T) if len(discs) else np.zeros(0)
        radius = float(discs[distances < 0.5, 2].max()) if np.any(distances < 0.5) else 0.0
        text, reach = (str(numbers[index]), RINGS_PX[-1]) if index in numbers else (label.text, text_reach)
        artist = ax.text(
            label.x,
            label.y,
            text,
            fontsize=LABEL_FONTSIZE,
            color="0.2",
            ha="center",
            va="center",
            fontweight="bold" if label.bold else "normal",
            zorder=5,
        )
        extent = artist.get_window_extent(renderer)
        found = placer.place(centre, radius, extent.width, extent.height, reach)
        if found is None:
            artist.remove()
            (numbers_failed if index in numbers else texts_failed).add(index)
            continue
        (x, y), leader = found
        artist.set_position(ax.transData.inverted().transform((x, y)))
        if leader is not None:
            start = centre + (leader - centre) * radius / max(np.hypot(*(leader - centre)), 1e-9)
            ends = ax.transData.inverted().transform([start, leader])
            ax.plot(ends[:, 0], ends[:, 1], color="0.4", linewidth=0.6, zorder=2.5, label="_leader")
    return texts_failed, numbers_failed


def _key(fig, labels, numbers):
    """The numbered key below the axes: each label drawn as its number, by number."""
    from matplotlib.patches import Rectangle

    entries = [
        textwrap.fill(
            f"{number}  {labels[index].text}",
            KEY_ENTRY_CHARACTERS,
            subsequent_indent="    ",
            break_long_words=False,
            break_on_hyphens=False,
        )
        for index, number in sorted(numbers.items(), key=lambda item: item[1])
    ]
    longest = max(len(line) for entry in entries for line in entry.splitlines())
    columns = max(1, min(len(entries), 170 // (longest + 4)))  # about 170 characters a row
    return fig.legend(
        [Rectangle((0, 0), 1, 1, visible=False)] * len(entries),
        entries,
        loc="outside lower center",
        ncol=columns,
        fontsize=LABEL_FONTSIZE,
        frameon=False,
        handlelength=0,
        handletextpad=0,
        columnspacing=2.0,
        title="labels by number",
        title_fontsize=LABEL_FONTSIZE,
    )


def figure(chart):
    """A matplotlib figure of one chart, laid out and labelled (see the module docstring)."""
    plt = pyplot()
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    fig, ax = plt.subplots(figsize=SIZE_INCHES, dpi=PNG_DPI)
    layout = ConstrainedLayoutEngine()  # run on demand, below: the layout is frozen while labels are placed
    labels = (_tradeoff if chart["kind"] == "tradeoff" else _curves)(ax, chart)
    fig.suptitle(chart["title"], fontsize=9)
    if chart.get("note"):
        ax.set_title(textwrap.fill(chart["note"], 190), fontsize=6, color="0.3", loc="left")
    x_label = chart["x_label"]
    if chart["kind"] == "tradeoff":
        x_label += "   (faster →)" if chart.get("higher_x_is_better", True) else "   (← cheaper)"
    ax.set_xlabel(x_label, fontsize=8)
    ax.set_ylabel(chart["y_label"], fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="major", color="0.9", linewidth=0.6)
    ax.autoscale_view()
    ax.set_xlim(ax.get_xlim())  # frozen: the labels are placed in these limits
    ax.set_ylim(ax.get_ylim())
    for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
        if scale == "log":
            _log_ticks(axis)
    handles, names = ax.get_legend_handles_labels()
    if handles:
        ax.legend(
            fontsize=6,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            borderaxespad=0,
            ncol=2 if len(handles) > 16 else 1,
            frameon=False,
        )
    numbers: dict = {}  # label index → its number in the key
    unlabelled: set = set()  # labels with no place even for their number
    key = None
    for round in range(LABEL_ROUNDS):  # each round lays out the key the last one asked for
        final = round == LABEL_ROUNDS - 1
        layout.execute(fig)
        if round == 0:
            labels = _merge_coincident(ax, labels)
        texts_failed, numbers_failed = _place_labels(ax, labels, numbers, unlabelled, final=final)
        if not texts_failed and not numbers_failed:
            break
        if final:  # the layout stays: the key only loses the numbers not drawn (a smaller key fits)
            numbers = {index: number for index, number in numbers.items() if index not in numbers_failed}
        else:
            for artist in [*ax.texts, *[line for line in ax.lines if line.get_label() == "_leader"]]:
                artist.remove()
            unlabelled |= numbers_failed
            kept = sorted((set(numbers) - numbers_failed) | texts_failed)
            numbers = {index: number for number, index in enumerate(kept, start=1)}
        if key is not None:
            key.remove()
        key = _key(fig, labels, numbers) if numbers else None
    return fig


def render(chart) -> dict:
    """``{".png": bytes, ".svg": bytes}`` of one chart."""
    plt = pyplot()
    fig = figure(chart)
    out = {}
    try:
        formats: tuple[tuple[str, dict[str, Any]], ...] = (
            (".png", {"dpi": PNG_DPI}),
            (".svg", {"metadata": {"Date": None}}),
        )
        for suffix, options in formats:
            buffer = io.BytesIO()
            fig.savefig(buffer, format=suffix[1:], **options)
            out[suffix] = buffer.getvalue()
    finally:
        plt.close(fig)
    return out


def write_charts(document, folder) -> list:
    """Draw every chart of ``document`` into ``folder`` as NAME.png and NAME.svg (written
    atomically through ``normaltools.io``); returns the paths written."""
    from normaltools.io import atomic_output

    pyplot()  # fail before any work when matplotlib is missing
    folder = Path(folder)
    written = []
    for workload in document["workloads"].values():
        for chart in workload["charts"]:
            for suffix, data in render(chart).items():
                path = folder / f"{chart['name']}{suffix}"
                with atomic_output(path) as temporary:
                    temporary.write_bytes(data)
                written.append(path)
    return written
