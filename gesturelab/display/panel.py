"""The features panel: what the pipeline found for the last letter.

It shows the recognised letter with its score and runner-up (or "not
recognised"), each style feature raw and normalised with its calibration
range as a slider to tune live, the expression parameters, and the
multilinear weight of each of the gesture's ``2**n`` prototypes as bars.

The panel is a view: `FeaturesPanel.show` takes a
`gesturelab.pipeline.PipelineResult`; moving a range slider calls the
callbacks given to `FeaturesPanel.on_range_change`, and the workbench decides
what to recompute.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Mapping, Sequence

import ipywidgets as widgets

from ..pipeline import PipelineResult

__all__ = ["FeaturesPanel", "vertex_label"]

RangeCallback = Callable[[str, tuple[float, float]], None]

_BAR_STYLE = {"bar_color": "#4d7ea8"}
_WEIGHT_STYLE = {"bar_color": "#c9843a"}


def vertex_label(axes: Sequence[str], vertex: Sequence[int]) -> str:
    """``size+ speed- force+`` for vertex (1, 0, 1) of those axes."""
    if len(axes) != len(vertex):
        raise ValueError(f"expected a vertex of {len(axes)} coordinates, got {tuple(vertex)}")
    return " ".join(f"{a}{'+' if v else '-'}" for a, v in zip(axes, vertex, strict=True)) or "(one)"


def _fmt(value: float) -> str:
    if not math.isfinite(value):
        return "—"
    mag = abs(value)
    if mag >= 100:
        return f"{value:.0f}"
    if mag >= 1:
        return f"{value:.2f}"
    return f"{value:.3f}"


class FeaturesPanel(widgets.VBox):
    """Features, calibration ranges, parameters and weights of the last letter.

    Parameters
    ----------
    axes : mapping of str to str
        Calibration axis name -> the feature it reads (``size`` ->
        ``area_px2``).
    ranges : mapping of str to (float, float)
        Each axis's calibration range as (smaller, larger) feature values.
    display_features : sequence of str
        Raw features shown without a range.
    slider_limits : mapping of str to (float, float), optional
        How far each range slider can go; by default from 0 (or the low end
        if negative) to three times the high end.
    """

    def __init__(
        self,
        axes: Mapping[str, str],
        ranges: Mapping[str, tuple[float, float]],
        *,
        display_features: Sequence[str] = (),
        slider_limits: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        self._range_callbacks: list[RangeCallback] = []
        self._suspend = False
        self.range_title = widgets.HTML("<b>calibration range</b> <small>(pooled)</small>")
        self.axes_features = dict(axes)
        self.display_features = tuple(f for f in display_features if f not in axes.values())
        self.letter = widgets.HTML(value=self._letter_html(None))
        self._feature_rows: dict[str, tuple[widgets.HTML, widgets.FloatProgress, widgets.HTML]] = {}
        self._display_rows: dict[str, widgets.HTML] = {}
        self.range_sliders: dict[str, widgets.FloatRangeSlider] = {}
        rows = [
            widgets.HTML("<b>axis (feature)</b>"),
            widgets.HTML("<b>raw</b>"),
            widgets.HTML("<b>normalised</b>"),
            self.range_title,
        ]
        limits = dict(slider_limits or {})
        for axis, feature in self.axes_features.items():
            if axis not in ranges:
                raise ValueError(
                    f"no calibration range given for axis {axis!r}; got {list(ranges)}"
                )
            lo, hi = (float(v) for v in ranges[axis])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(
                    f"range of {axis!r} must be finite with low < high, got {(lo, hi)}"
                )
            a, b = limits.get(axis, (min(0.0, lo), hi * 3.0 if hi > 0 else hi + 3 * (hi - lo)))
            slider = widgets.FloatRangeSlider(
                value=(lo, hi),
                min=float(a),
                max=float(b),
                step=(float(b) - float(a)) / 1000.0,
                readout_format=".3g",
                continuous_update=False,
                layout=widgets.Layout(width="350px"),
            )
            slider.observe(self._slider_moved(axis), names="value")
            self.range_sliders[axis] = slider
            raw = widgets.HTML("—")
            bar = widgets.FloatProgress(
                min=0.0, max=1.0, value=0.0, style=_BAR_STYLE, layout=widgets.Layout(width="120px")
            )
            num = widgets.HTML("—")
            self._feature_rows[axis] = (raw, bar, num)
            rows += [
                widgets.HTML(f"{html.escape(axis)} <small>({html.escape(feature)})</small>"),
                raw,
                widgets.HBox([bar, num]),
                slider,
            ]
        for feature in self.display_features:
            raw = widgets.HTML("—")
            self._display_rows[feature] = raw
            rows += [
                widgets.HTML(f"<small>{html.escape(feature)}</small>"),
                raw,
                widgets.HTML(""),
                widgets.HTML(""),
            ]
        self.features = widgets.GridBox(
            rows,
            layout=widgets.Layout(
                grid_template_columns="170px 80px 170px 360px", grid_gap="2px 8px"
            ),
        )
        self.params_box = widgets.VBox()
        self.weights_box = widgets.VBox()
        self.reason = widgets.HTML("")
        self._axes: tuple[str, ...] = ()
        self._param_bars: dict[str, tuple[widgets.FloatProgress, widgets.HTML]] = {}
        self._weight_bars: list[tuple[widgets.FloatProgress, widgets.HTML]] = []
        super().__init__(
            children=[
                self.letter,
                self.features,
                widgets.HTML("<b>expression parameters</b>"),
                self.params_box,
                widgets.HTML("<b>prototype weights</b>"),
                self.weights_box,
                self.reason,
            ],
            layout=widgets.Layout(padding="4px"),
        )
        self.add_class("gesturelab-panel")
        self.last_result: PipelineResult | None = None

    # ----------------------------------------------------------------- ranges
    def on_range_change(self, callback: RangeCallback, *, remove: bool = False) -> None:
        """Call ``callback(axis, (low, high))`` when a range slider moves."""
        if remove:
            self._range_callbacks.remove(callback)
        else:
            self._range_callbacks.append(callback)

    def _slider_moved(self, name: str) -> Callable[[dict], None]:
        def moved(change: dict) -> None:
            if self._suspend:
                return
            lo, hi = (float(v) for v in change["new"])
            if not lo < hi:
                return
            for cb in list(self._range_callbacks):
                cb(name, (lo, hi))

        return moved

    def set_ranges(self, ranges: Mapping[str, tuple[float, float]]) -> None:
        """Move the sliders to `ranges` without calling the callbacks."""
        self._suspend = True
        try:
            for name, (lo, hi) in ranges.items():
                if name in self.range_sliders:
                    s = self.range_sliders[name]
                    s.min = min(s.min, float(lo))
                    s.max = max(s.max, float(hi))
                    s.value = (float(lo), float(hi))
        finally:
            self._suspend = False

    @property
    def ranges(self) -> dict[str, tuple[float, float]]:
        return {n: (float(s.value[0]), float(s.value[1])) for n, s in self.range_sliders.items()}

    # ----------------------------------------------------------------- showing
    @staticmethod
    def _letter_html(result: PipelineResult | None) -> str:
        if result is None:
            return "<div style='font-size:1.1em'>write a letter on the pad</div>"
        rec = result.recognition
        if rec is None:
            who = html.escape(result.gesture or "—")
            return f"<div style='font-size:1.1em'>selected gesture <b>{who}</b></div>"
        runner = ""
        if rec.runner_up_label is not None:
            runner = (
                f" &nbsp;·&nbsp; runner-up <b>{html.escape(rec.runner_up_label)}</b> "
                f"({rec.runner_up_score:.2f})"
            )
        if rec.label is None:
            return (
                "<div style='font-size:1.1em;color:#a33'><b>not recognised</b> "
                f"(best {html.escape(rec.best_label)} {rec.score:.2f} &lt; "
                f"threshold {rec.threshold:.2f}){runner}</div>"
            )
        gesture = html.escape(result.gesture) if result.gesture else "no gesture"
        return (
            f"<div style='font-size:1.1em'>letter <b style='font-size:1.4em'>"
            f"{html.escape(rec.label)}</b> ({rec.score:.2f}){runner} → <b>{gesture}</b></div>"
        )

    def _ensure_axes(self, axes: tuple[str, ...], vertices: Sequence[tuple[int, ...]]) -> None:
        if axes == self._axes and len(vertices) == len(self._weight_bars):
            return
        self._axes = axes
        self._param_bars = {}
        rows = []
        for a in axes:
            bar = widgets.FloatProgress(
                min=0.0, max=1.0, style=_BAR_STYLE, layout=widgets.Layout(width="200px")
            )
            num = widgets.HTML("—")
            self._param_bars[a] = (bar, num)
            rows.append(
                widgets.HBox([widgets.HTML(html.escape(a), layout=_label_layout()), bar, num])
            )
        self.params_box.children = rows
        self._weight_bars = []
        rows = []
        for v in vertices:
            bar = widgets.FloatProgress(
                min=0.0, max=1.0, style=_WEIGHT_STYLE, layout=widgets.Layout(width="200px")
            )
            num = widgets.HTML("—")
            self._weight_bars.append((bar, num))
            label = widgets.HTML(
                f"<code>{''.join(map(str, v))}</code> {html.escape(vertex_label(axes, v))}",
                layout=widgets.Layout(width="190px"),
            )
            rows.append(widgets.HBox([label, bar, num]))
        self.weights_box.children = rows

    def show(self, result: PipelineResult) -> None:
        """Show one pipeline result."""
        self.last_result = result
        self.letter.value = self._letter_html(result)
        for axis, (raw, bar, num) in self._feature_rows.items():
            r = result.raw_features.get(self.axes_features[axis])
            n = result.normalised.get(axis)
            raw.value = "—" if r is None else _fmt(r)
            bar.value = 0.0 if n is None else min(max(n, 0.0), 1.0)
            num.value = "—" if n is None else f"{n:.2f}"
        for feature, raw in self._display_rows.items():
            r = result.raw_features.get(feature)
            raw.value = "—" if r is None else _fmt(r)
        self.reason.value = (
            f"<span style='color:#a33'>{html.escape(result.reason)}</span>" if result.reason else ""
        )
        if result.gesture is None:
            for bar, num in self._param_bars.values():
                bar.value, num.value = 0.0, "—"
            for bar, num in self._weight_bars:
                bar.value, num.value = 0.0, "—"
            return
        axes = tuple(result.params)
        self._ensure_axes(axes, result.vertices)
        for a, (bar, num) in self._param_bars.items():
            bar.value = result.params[a]
            num.value = f"{result.params[a]:.2f}"
        for (bar, num), w in zip(self._weight_bars, result.weights.tolist(), strict=True):
            bar.value = w
            num.value = f"{w:.3f}"

    def snapshot(self) -> dict:
        """What the panel shows now, as plain values (for tests and the kernel probe)."""
        return {
            "letter_html": self.letter.value,
            "axes": {
                n: {"raw": raw.value, "normalised": bar.value}
                for n, (raw, bar, _num) in self._feature_rows.items()
            },
            "display": {n: raw.value for n, raw in self._display_rows.items()},
            "params": {a: bar.value for a, (bar, _n) in self._param_bars.items()},
            "weights": [bar.value for bar, _n in self._weight_bars],
            "ranges": self.ranges,
            "reason": self.reason.value,
        }


def _label_layout() -> widgets.Layout:
    return widgets.Layout(width="70px")
