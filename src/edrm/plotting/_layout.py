"""Layout helpers shared by the figures: titles that fit, tick labels that do not overlap, insets off the data."""

from __future__ import annotations

import re
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.layout_engine import ConstrainedLayoutEngine

#: Inset bounds ``[x0, y0, width, height]`` in axes fractions, tried in this order (the first emptiest wins).
CORNER_INSETS: tuple[tuple[float, float, float, float], ...] = (
    (0.40, 0.52, 0.57, 0.43),  # upper right
    (0.40, 0.08, 0.57, 0.40),  # lower right
    (0.10, 0.52, 0.57, 0.43),  # upper left
    (0.10, 0.08, 0.57, 0.40),  # lower left
)

_MATH = re.compile(r"\$[^$]*\$")
_NBSP = "\x00"  # stands for a space inside $...$ while wrapping, so mathtext is never split across lines


def renderer_of(figure: Any) -> Any:
    """The figure's renderer after a layout pass (constrained layout has placed every axes)."""
    figure.draw_without_rendering()
    get_renderer = getattr(figure.canvas, "get_renderer", None)
    return get_renderer() if get_renderer is not None else figure._get_renderer()  # non-Agg canvases


def _wrap(text: str, width: int) -> str:
    protected = _MATH.sub(lambda match: match.group(0).replace(" ", _NBSP), text)
    lines = []
    for paragraph in protected.split("\n"):
        lines += textwrap.wrap(paragraph, width=width, break_long_words=False, break_on_hyphens=False) or [""]
    return "\n".join(lines).replace(_NBSP, " ")


def _inside(figure: Any, artist: Any, margin: float, renderer: Any = None) -> bool:
    """Whether ``artist``'s text lies within the figure's width less ``margin`` pixels at either side, as placed now."""
    box = artist.get_window_extent(renderer if renderer is not None else renderer_of(figure))
    return box.x0 >= margin and box.x1 <= figure.bbox.width - margin


def _wrap_to_width(figure: Any, artist: Any, text: str, fontsize: float, margin: float, renderer: Any) -> None:
    """Set ``artist`` to ``text`` (at ``fontsize``), wrapped at spaces, then shrunk, until it fits where it is placed.

    Measures the text only (no layout pass): the axes keep the positions of the last layout. Wraps no wider than
    the artist's current lines, so that repeated calls after layout passes only ever narrow it.
    """
    current = max(len(line) for line in artist.get_text().split("\n"))
    artist.set_text(text)
    artist.set_fontsize(fontsize)
    if _inside(figure, artist, margin, renderer):
        return
    box = artist.get_window_extent(renderer)
    characters = max(len(line) for line in text.split("\n"))
    columns = min(current, int(characters * min(1.0, (figure.bbox.width - 2 * margin) / box.width)))
    while columns >= 12:
        artist.set_text(_wrap(text, columns))
        if _inside(figure, artist, margin, renderer):
            return
        columns -= max(1, columns // 8)
    # a single word wider than the figure: shrink the font as a last resort
    while not _inside(figure, artist, margin, renderer) and artist.get_fontsize() > 4:
        artist.set_fontsize(artist.get_fontsize() * 0.9)


class _FittedTexts(ConstrainedLayoutEngine):
    """Constrained layout that keeps registered texts (titles) inside the figure's width.

    Each layout measures the texts where the previous layout placed their axes (text measurement, no drawing),
    wraps those that stick out, lays the figure out once and checks them again; only a text that the new
    positions push out costs another layout pass (at most two more). Before, every check was a full layout pass,
    up to eight per figure.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        #: (artist, unwrapped text, font size, margin in figure-width fractions)
        self.texts: list[tuple[Any, str, float, float]] = []

    def _misfits(self, figure: Any, renderer: Any) -> list[tuple[Any, str, float, float]]:
        return [
            entry
            for entry in self.texts
            if entry[1] and not _inside(figure, entry[0], entry[3] * figure.bbox.width, renderer)
        ]

    def execute(self, fig: Any) -> Any:
        renderer = fig._get_renderer()
        misfits = self._misfits(fig, renderer)
        result = None
        for _ in range(3):
            for artist, text, fontsize, margin in misfits:
                _wrap_to_width(fig, artist, text, fontsize, margin * fig.bbox.width, renderer)
            result = super().execute(fig)
            misfits = self._misfits(fig, renderer)
            if not misfits:
                break
        return result


def _fitting_engine(figure: Any) -> _FittedTexts | None:
    """The figure's :class:`_FittedTexts`, put in place of its constrained layout; None for another layout."""
    engine = figure.get_layout_engine()
    if isinstance(engine, _FittedTexts) or not isinstance(engine, ConstrainedLayoutEngine):
        return engine if isinstance(engine, _FittedTexts) else None
    fitted = _FittedTexts(**engine.get(), compress=getattr(engine, "_compress", False))
    figure.set_layout_engine(fitted)
    return fitted


def fit_text_width(figure: Any, artist: Any, *, margin: float = 0.02) -> None:
    """Keep ``artist``'s text inside the figure's width: wrapped at spaces, then its font shrunk, as needed.

    ``margin`` is the fraction of the figure width kept free at either side. Used for titles that carry
    ``result.name`` (e.g. "paper, trial seed 12345678901234567890"), which would otherwise be cut at the
    figure's edges. The text is fitted where it stands now, by measuring it; on a figure with constrained layout
    it is fitted again at each layout (which moves the axes a title sits on), see :class:`_FittedTexts`.
    """
    text = artist.get_text()
    if not text:
        return
    engine = _fitting_engine(figure)
    if engine is not None:
        engine.texts.append((artist, text, artist.get_fontsize(), margin))
    _wrap_to_width(figure, artist, text, artist.get_fontsize(), margin * figure.bbox.width, figure._get_renderer())


def save_figure(figure: Any, path: str | Path) -> None:
    """``figure.savefig(path)`` as a PNG, in one draw where the canvas is Agg's.

    ``savefig`` of a figure with a layout engine draws it twice: once for the layout, once to render. Agg's
    ``canvas.draw`` does both in one pass; its pixels are then written as ``savefig`` would (same dpi, metadata).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.image import imsave

    dpi = matplotlib.rcParams["savefig.dpi"]
    if not isinstance(figure.canvas, FigureCanvasAgg) or (dpi != "figure" and dpi != figure.dpi):
        figure.savefig(path)
        return
    figure.canvas.draw()
    imsave(path, figure.canvas.buffer_rgba(), format="png", origin="upper", dpi=figure.dpi)


def figure_title(figure: Any, text: str, **kwargs: Any) -> Any:
    """``figure.suptitle(text)``, wrapped to the figure's width."""
    title = figure.suptitle(text, **kwargs)
    fit_text_width(figure, title)
    return title


def axes_title(ax: Any, text: str, **kwargs: Any) -> Any:
    """``ax.set_title(text)``, wrapped to the figure's width."""
    title = ax.set_title(text, **kwargs)
    fit_text_width(ax.figure, title)
    return title


def log_ticks(low: float, high: float) -> np.ndarray:
    """Major tick values for a log axis on ``[low, high]`` (``0 < low < high``), at most about six of them.

    Powers of ten when the range spans two decades or more; otherwise 1, 2, 5 (or 1 ... 9) times powers of ten,
    so that a range of less than a decade still gets at least two labelled ticks.
    """
    if not (np.isfinite(low) and np.isfinite(high) and 0 < low < high):
        return np.array([])
    first, last = int(np.floor(np.log10(low))), int(np.ceil(np.log10(high)))
    decades = 10.0 ** np.arange(first, last + 1)
    for mantissas in ((1.0,), (1.0, 2.0, 5.0), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)):
        values = np.array([m * d for d in decades for m in mantissas])
        values = values[(values >= low * (1 - 1e-9)) & (values <= high * (1 + 1e-9))]
        if values.size >= 2:
            step = int(np.ceil(values.size / 6))
            return values[::step]
    return np.array([low, high])


def _format_number(value: float, _position: Any = None) -> str:
    """``%g`` ("0.001", "20", "3e+05"), except that powers of ten beyond 1e-4 ... 1e4 read as ``10^k``."""
    if value > 0:
        exponent = np.log10(value)
        if abs(exponent - round(exponent)) < 1e-9 and abs(round(exponent)) > 4:
            return rf"$10^{{{int(round(exponent))}}}$"
    return f"{value:g}"


def readable_log_axis(ax: Any, axis: str = "x") -> None:
    """Put :func:`log_ticks` on a log-scaled axis of ``ax`` with plain-number labels and unlabelled minor ticks."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    target = ax.xaxis if axis == "x" else ax.yaxis
    low, high = ax.get_xlim() if axis == "x" else ax.get_ylim()
    low, high = min(low, high), max(low, high)
    values = log_ticks(low, high)
    if values.size:
        target.set_major_locator(FixedLocator(values.tolist()))
        target.set_major_formatter(FuncFormatter(_format_number))
    target.set_minor_formatter(NullFormatter())


def visible_tick_labels(axis: Any) -> list[Any]:
    """The tick labels of ``axis`` (an ``ax.xaxis`` / ``ax.yaxis``) that are drawn: non-empty and inside the view."""
    low, high = sorted(axis.get_view_interval())
    labels = []
    for tick in [*axis.get_major_ticks(), *axis.get_minor_ticks()]:
        for label in (tick.label1, tick.label2):
            if not (label.get_visible() and label.get_text()):
                continue
            location = tick.get_loc()
            if location is not None and low - 1e-12 * abs(high - low) <= location <= high + 1e-12 * abs(high - low):
                labels.append(label)
    return labels


def overlapping(extents: Sequence[Any]) -> bool:
    """Whether any two of the window extents (``Bbox``) intersect."""
    boxes = list(extents)
    return any(boxes[i].overlaps(boxes[j]) for i in range(len(boxes)) for j in range(i + 1, len(boxes)))


def thin_ticks(ax: Any, axis: str = "x") -> None:
    """Drop every other major tick of ``ax``'s ``axis`` until no two drawn tick labels overlap.

    Runs a layout pass per round, so it is called last, once the figure is complete.
    """
    from matplotlib.ticker import FixedLocator

    target = ax.xaxis if axis == "x" else ax.yaxis
    for _ in range(6):
        renderer = renderer_of(ax.figure)
        labels = visible_tick_labels(target)
        if not overlapping([label.get_window_extent(renderer) for label in labels]):
            return
        low, high = sorted(target.get_view_interval())
        locations = [loc for loc in target.get_majorticklocs() if low <= loc <= high]
        if len(locations) <= 2:
            target.set_major_locator(FixedLocator([locations[0]] if locations else []))
            return
        target.set_major_locator(FixedLocator(locations[::2]))


def square_candidates(sizes: Sequence[float] = (0.52, 0.42, 0.34, 0.28), step: float = 0.05) -> list[tuple]:
    """Square inset bounds (axes fractions) of each size, nearest the axes' centre first, largest size first.

    Their left and lower edges stay 0.16 and 0.12 from the axes' edges, for the inset's own tick labels and
    axis labels.
    """
    candidates = []
    for size in sizes:
        lefts, bottoms = np.arange(0.16, 0.97 - size + 1e-9, step), np.arange(0.12, 0.97 - size + 1e-9, step)
        grid = [(float(x), float(y)) for x in lefts for y in bottoms]
        grid.sort(key=lambda xy: (xy[0] + size / 2 - 0.5) ** 2 + (xy[1] + size / 2 - 0.5) ** 2)
        candidates += [(x, y, size, size) for x, y in grid]
    return candidates


def emptiest_bounds(
    ax: Any, x: np.ndarray, y: np.ndarray, candidates: Sequence[Sequence[float]] = CORNER_INSETS
) -> tuple[tuple[float, float, float, float], int]:
    """The candidate inset bounds (axes fractions) covering the fewest points ``(x, y)``, and that count.

    The axes' limits must already be final (they map data to axes fractions); ties go to the earlier candidate.
    """
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    fx = (np.asarray(x, dtype=float).ravel() - x0) / (x1 - x0)
    fy = (np.asarray(y, dtype=float).ravel() - y0) / (y1 - y0)
    keep = np.isfinite(fx) & np.isfinite(fy)
    fx, fy = fx[keep], fy[keep]
    boxes = np.asarray(candidates, dtype=float)
    bx, by, bw, bh = (boxes[:, i : i + 1] for i in range(4))
    # the inset's tick labels and axis labels sit in strips left of and below its box: keep those free as well
    box = (fx >= bx) & (fx <= bx + bw) & (fy >= by) & (fy <= by + bh)
    left = (fx >= bx - 0.14) & (fx < bx) & (fy >= by) & (fy <= by + bh)
    below = (fx >= bx) & (fx <= bx + bw) & (fy >= by - 0.1) & (fy < by)
    inside = box | left | below
    counts = np.count_nonzero(inside, axis=1)
    best = int(np.argmin(counts))  # the first of the least covered
    left_edge, bottom, width, height = (float(v) for v in boxes[best])
    return (left_edge, bottom, width, height), int(counts[best])
