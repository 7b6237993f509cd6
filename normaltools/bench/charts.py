"""The charting half of the benchmark suite: every chart of a benchmark document, drawn with
matplotlib (the optional ``[bench]`` extra) as PNG and SVG.

Two kinds, both read from the chart's own data in the JSON (so a chart can be redrawn without
measuring again):

- ``tradeoff``: error (log) against throughput or cost (log), one colour per group, the Pareto
  front as a line through the points no other beats on both axes, the default marked with a star,
  an optional reference line (``normalize()`` for cube maps);
- ``curves``: lines of y against x (measured solid, theory dashed, chosen points as markers).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

#: Modest sizes keep the committed images small.
SIZE_INCHES = (9.0, 4.8)  # the legend sits right of the axes
PNG_DPI = 80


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


def _colours(names):
    import matplotlib

    # tab10 is a ListedColormap (typed as any Colormap)
    palette = matplotlib.colormaps["tab10"].colors  # pyright: ignore[reportAttributeAccessIssue]
    return {name: palette[i % len(palette)] for i, name in enumerate(dict.fromkeys(names))}


def _tradeoff(ax, chart):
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
    for point in points:
        if point.get("default"):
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
    for point in points if len(points) <= 30 else front:  # a crowded chart labels its front only
        ax.annotate(
            point["label"],
            (point["x"], y_of(point)),
            textcoords="offset points",
            xytext=(4, 3),
            fontsize=6,
            color="0.25",
        )
    reference = chart.get("reference")
    if reference:
        ax.axvline(reference["x"], color="black", linestyle=":", linewidth=1, label=reference["label"])
    ax.set_xscale("log")
    ax.set_yscale("log")
    if not chart.get("higher_x_is_better", True):
        ax.text(0.01, 0.01, "← cheaper", transform=ax.transAxes, fontsize=7, color="0.4")
    else:
        ax.text(0.99, 0.01, "faster →", transform=ax.transAxes, fontsize=7, color="0.4", ha="right")


def _curves(ax, chart):
    groups = [series.get("group", series["label"]) for series in chart["series"]]
    colours = _colours(groups)
    for series, group in zip(chart["series"], groups):
        style = series.get("style", "solid")
        colour = colours[group] if any(s.get("group") for s in chart["series"]) else None
        if style == "markers":
            ax.scatter(
                series["x"], series["y"], marker="*", s=160, color=colour or "black", zorder=4, label=series["label"]
            )
            for x, y, text in zip(series["x"], series["y"], series.get("labels", [])):
                ax.annotate(text, (x, y), textcoords="offset points", xytext=(6, 4), fontsize=7)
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


def _plain_ticks(ax):
    """Log axes labelled 0.1, 1, 10 … at the decades only (no crowded 2×10⁰ minor labels)."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
        if scale == "log":
            axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
            axis.set_minor_formatter(NullFormatter())


def figure(chart):
    """A matplotlib figure of one chart."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=SIZE_INCHES, layout="constrained")
    (_tradeoff if chart["kind"] == "tradeoff" else _curves)(ax, chart)
    ax.set_title(chart["title"], fontsize=9)
    ax.set_xlabel(chart["x_label"], fontsize=8)
    ax.set_ylabel(chart["y_label"], fontsize=8)
    _plain_ticks(ax)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="major", color="0.9", linewidth=0.6)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(
            fontsize=6,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            borderaxespad=0,
            ncol=2 if len(handles) > 16 else 1,
            frameon=False,
        )
    if chart.get("note"):
        ax.text(
            0.01,
            0.99,
            chart["note"],
            transform=ax.transAxes,
            fontsize=6,
            color="0.3",
            va="top",
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1},
        )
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
