"""The workbench: pen pad -> pipeline -> features panel, avatar and trajectory plots.

`Workbench` is what notebook 01 shows. It owns no maths: each finished
letter goes to a `gesturelab.pipeline.Pipeline`, and the result goes to the
`FeaturesPanel`, the avatar view and the plots.

Two modes:

``"letter"``
    The recognised letter picks the gesture and the same ink sets how it is
    performed.
``"select"``
    Select-then-modulate: the gesture is chosen first (the dropdown, or a
    letter written while "next letter picks" is on), then each stroke only
    modulates it, and the parameter sliders can set it by hand.
"""

from __future__ import annotations

import asyncio
import html
import io
import os
from collections.abc import Callable
from typing import Any, Literal

import ipywidgets as widgets
import numpy as np

from ..ink import Ink
from ..pipeline import Pipeline, PipelineResult
from .pad import PenPad
from .panel import FeaturesPanel

__all__ = ["TrajectoryPlots", "Workbench", "moving_joints"]

Mode = Literal["letter", "select"]
MODES = ("letter", "select")


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return buf.getvalue()


def moving_joints(prototypes: Any, *, n: int = 2) -> list[str]:
    """The `n` joints that turn furthest from their first pose in any prototype.

    Parameters
    ----------
    prototypes : PrototypeSet

    Returns
    -------
    list of str
        In skeleton order.
    """
    from .. import quat

    reach = np.zeros(len(prototypes.joint_names))
    for v in prototypes.vertices:
        rot = prototypes[v].rotations
        reach = np.maximum(reach, quat.angle_between(rot, rot[:1]).max(axis=0))
    top = sorted(np.argsort(-reach, kind="stable")[:n].tolist())
    return [prototypes.joint_names[j] for j in top]


class TrajectoryPlots(widgets.VBox):
    """Joint angle curves and the end-effector path of each result, with its prototypes.

    Drawn with `gesturelab.display.plots` into off-screen matplotlib figures
    shown as images, so they look the same in JupyterLab, Voila and a
    headless run. Unticking "update plots" skips the drawing (it costs tens of
    milliseconds per letter in the kernel).
    """

    def __init__(self, skeleton: Any) -> None:
        from matplotlib.figure import Figure

        self.skeleton = skeleton
        self._angles_fig = Figure(figsize=(8.4, 5.0))
        self._path_fig = Figure(figsize=(7.0, 3.4))
        self.angles = widgets.Image(format="png", layout=widgets.Layout(max_width="680px"))
        self.path = widgets.Image(format="png", layout=widgets.Layout(max_width="560px"))
        self.enabled = widgets.Checkbox(value=True, description="update plots", indent=False)
        self.caption = widgets.HTML("<i>trajectories appear after the first gesture</i>")
        self.n_drawn = 0
        self._joints: dict[str, list[str]] = {}
        super().__init__(
            [
                widgets.HBox([self.enabled, self.caption]),
                widgets.HBox([self.angles, self.path], layout=widgets.Layout(flex_flow="row wrap")),
            ]
        )
        self.add_class("gesturelab-plots")

    def show_result(self, result: PipelineResult, gesture: Any) -> None:
        if not self.enabled.value or result.motion is None:
            return
        from . import plots

        effector = (
            gesture.end_effectors[0] if gesture.end_effectors else self.skeleton.joint_names[-1]
        )
        if gesture.name not in self._joints:
            self._joints[gesture.name] = moving_joints(gesture.prototypes, n=3)
        joints = self._joints[gesture.name]
        self._angles_fig.clear()
        plots.joint_angle_figure(
            gesture.prototypes, result.motion, joints, x="both", fig=self._angles_fig
        )
        self._path_fig.clear()
        plots.end_effector_figure(
            self.skeleton, result.motion, gesture.prototypes, joint=effector, fig=self._path_fig
        )
        self.angles.value = _png(self._angles_fig)
        self.path.value = _png(self._path_fig)
        at = ", ".join(f"{a} {v:.2f}" for a, v in result.params.items())
        self.caption.value = f"<b>{html.escape(gesture.name)}</b> at {html.escape(at)}"
        self.n_drawn += 1


def _later(fn: Callable[[], None]) -> None:
    """Run `fn` after the current kernel message is handled, or now without a loop.

    The pad answers the browser once its ink callbacks return; drawing the
    plots after that keeps them out of the pen-up latency.
    """
    try:
        loop = asyncio.get_running_loop()
    except RuntimeError:
        fn()
        return
    loop.call_soon(fn)


#: Seconds to wait for the avatar's first-frame report before the panel and
#: plots are drawn anyway (no page connected, or a page that never draws).
DETAILS_FALLBACK_S = 1.0


def _running_loop() -> asyncio.AbstractEventLoop | None:
    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None


def _make_avatar(pipeline: Pipeline) -> Any:
    from .avatar import AvatarView

    return AvatarView(pipeline.library.skeleton, width_px=440, height_px=400)


class Workbench(widgets.VBox):
    """Write a letter, watch the avatar perform it.

    Parameters
    ----------
    pipeline : Pipeline
    mode : {"letter", "select"}
    pad_size_px : (int, int)
    letter_gap_ms : float
        See `PenPad`; 0 finishes each letter at its pen-up.
    avatar : widget, optional
        The avatar view; by default `gesturelab.display.avatar.AvatarView`
        on the library's skeleton.
    plots : widget, optional
        Trajectory plots with ``show_result(result, gesture)``; by default a
        `TrajectoryPlots`.
    """

    def __init__(
        self,
        pipeline: Pipeline,
        *,
        mode: Mode = "letter",
        pad_size_px: tuple[int, int] = (480, 360),
        letter_gap_ms: float = 0.0,
        avatar: Any = None,
        plots: Any = None,
    ) -> None:
        if not isinstance(pipeline, Pipeline):
            raise TypeError(f"expected a Pipeline, got {type(pipeline).__name__}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.pipeline = pipeline
        self.pad = PenPad(
            width_px=int(pad_size_px[0]), height_px=int(pad_size_px[1]), letter_gap_ms=letter_gap_ms
        )
        stages = pipeline.stages
        self.panel = FeaturesPanel(
            stages.axes, stages.ranges, display_features=stages.display_features
        )
        self.avatar = _make_avatar(pipeline) if avatar is None else avatar
        self.plots = plots if plots is not None else self._make_plots()
        self.results: list[PipelineResult] = []
        #: Pause the avatar at each new letter's first pen-down.
        self.pause_while_writing = True
        #: Pen-up (browser ms) of each motion sent to the avatar, by its
        #: show count, so a first-frame report can be matched to its letter.
        self._up_ms_by_show: dict[int, float | None] = {}
        self._n_shows = 0
        #: ``(gesture, latency_ms)``: pen-up to the avatar's first frame of
        #: the new motion, both read on the page's clock.
        self.first_frame_latencies_ms: list[tuple[str, float]] = []
        if hasattr(self.avatar, "on_first_frame"):
            self.avatar.on_first_frame(self._first_frame)
        self.errors: list[str] = []
        self._result_callbacks: list[Callable[[PipelineResult], None]] = []
        #: The panel and plots of the newest result, waiting for its first
        #: frame: ``(show count, result, draw)``.
        self._pending_details: tuple[int, PipelineResult, Callable[[], None]] | None = None

        gestures = [(f"{g.letter} · {g.name}", g.name) for g in pipeline.library]
        self.mode_buttons = widgets.ToggleButtons(
            options=[("letter picks gesture", "letter"), ("select, then modulate", "select")],
            value=mode,
            style={"button_width": "170px"},
        )
        self.gesture_choice = widgets.Dropdown(
            options=gestures,
            value=gestures[0][1],
            description="gesture",
            layout=widgets.Layout(width="220px"),
        )
        self.pick_by_letter = widgets.ToggleButton(
            value=False,
            description="next letter picks",
            icon="pencil",
            tooltip="the next letter written selects the gesture instead of modulating it",
        )
        self.play_button = widgets.Button(description="perform", icon="play")
        self.param_sliders: dict[str, widgets.FloatSlider] = {}
        self.sliders_box = widgets.HBox(
            layout=widgets.Layout(flex_flow="row wrap", max_width=f"{int(pad_size_px[0]) + 12}px")
        )
        self.status = widgets.HTML("")
        self.select_box = widgets.VBox(
            [
                widgets.HBox([self.gesture_choice, self.pick_by_letter, self.play_button]),
                self.sliders_box,
            ]
        )
        self._suspend_sliders = False
        self._build_sliders()

        self.mode_buttons.observe(self._mode_changed, names="value")
        self.gesture_choice.observe(self._gesture_changed, names="value")
        self.play_button.on_click(lambda _b: self.perform_sliders())
        self.pad.on_ink(self.handle_ink)
        self.pad.on_letter_start(self._letter_started)
        self.panel.on_range_change(self.tune_range)
        clear = widgets.Button(description="clear pad", icon="eraser")
        clear.on_click(lambda _b: self.pad.clear_ink())

        left = widgets.VBox(
            [self.mode_buttons, self.select_box, self.pad, widgets.HBox([clear, self.status])],
            layout=widgets.Layout(min_width=f"{int(pad_size_px[0]) + 12}px", flex="0 0 auto"),
        )
        avatar_widget = getattr(self.avatar, "widget", self.avatar)
        # A class of our own on the avatar's box, so a browser test can find
        # its 3D canvas among the pad's canvases.
        avatar_widget.add_class("gesturelab-avatar")
        top = widgets.HBox([left, avatar_widget])
        children = [top, self.panel]
        if self.plots is not None:
            children.append(self.plots)
        super().__init__(children=children)
        self.add_class("gesturelab-workbench")
        self._mode_changed({"new": mode})

    # ------------------------------------------------------------ construction
    @classmethod
    def from_sample_data(cls, **options: Any) -> Workbench:
        """The workbench on the shipped gesture library and letter templates."""
        return cls(Pipeline.from_sample_data(), **options)

    @classmethod
    def from_profile(
        cls, user: str, *, profiles_root: str | os.PathLike | None = None, **options: Any
    ) -> Workbench:
        """The workbench with a saved writer's calibration and templates.

        Parameters
        ----------
        user : str
        profiles_root : path, optional
            Where the wizard saved it; `gesturelab.display.wizard.default_profiles_root`
            by default.
        """
        from ..profile import load_profile
        from .wizard import default_profiles_root

        root = default_profiles_root() if profiles_root is None else profiles_root
        return cls(Pipeline.from_profile(load_profile(root, user)), **options)

    def _make_plots(self) -> Any:
        return TrajectoryPlots(self.pipeline.library.skeleton)

    # ------------------------------------------------------------ callbacks
    def on_result(self, callback: Callable[[PipelineResult], None]) -> None:
        """Call ``callback(result)`` after each result is shown."""
        self._result_callbacks.append(callback)

    @property
    def mode(self) -> Mode:
        return self.mode_buttons.value

    @mode.setter
    def mode(self, value: Mode) -> None:
        if value not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {value!r}")
        self.mode_buttons.value = value

    @property
    def last_result(self) -> PipelineResult | None:
        return self.results[-1] if self.results else None

    def _mode_changed(self, change: dict) -> None:
        self.select_box.layout.display = "" if change["new"] == "select" else "none"

    def _gesture_changed(self, _change: dict) -> None:
        self._build_sliders()

    def _build_sliders(self) -> None:
        g = self.pipeline.gesture(self.gesture_choice.value)
        self.param_sliders = {}
        for a in g.axes:
            s = widgets.FloatSlider(
                value=0.5,
                min=0.0,
                max=1.0,
                step=0.01,
                description=a,
                continuous_update=False,
                layout=widgets.Layout(width="235px"),
            )
            s.observe(self._slider_moved, names="value")
            self.param_sliders[a] = s
        self.sliders_box.children = list(self.param_sliders.values())

    def _slider_moved(self, _change: dict) -> None:
        if not self._suspend_sliders:
            self.perform_sliders()

    def _set_sliders(self, params: dict[str, float]) -> None:
        self._suspend_sliders = True
        try:
            for a, v in params.items():
                if a in self.param_sliders:
                    self.param_sliders[a].value = round(v, 2)
        finally:
            self._suspend_sliders = False

    # ------------------------------------------------------------ the work
    def handle_ink(self, ink: Ink) -> PipelineResult | None:
        """Run one finished letter through the pipeline and show the result."""
        try:
            if self.mode == "letter":
                result = self.pipeline(ink)
            elif self.pick_by_letter.value:
                result = self.pipeline(ink)
                if result.gesture is not None:
                    self.pick_by_letter.value = False
                    self.gesture_choice.value = result.gesture
                    self._set_sliders(dict(result.params))
            else:
                result = self.pipeline.modulate(ink, gesture=self.gesture_choice.value)
                self._set_sliders(dict(result.params))
        except ValueError as exc:
            # An ink the pipeline cannot read (one point, a dot): say so, keep going.
            self.errors.append(str(exc))
            self.status.value = f"<span style='color:#a33'>{html.escape(str(exc))}</span>"
            return None
        self.show(result)
        return result

    def perform_sliders(self) -> PipelineResult:
        """Perform the selected gesture at the sliders' parameters."""
        params = {a: s.value for a, s in self.param_sliders.items()}
        result = self.pipeline.perform(self.gesture_choice.value, params)
        self.show(result)
        return result

    def select(self, gesture: str) -> None:
        """Select-then-modulate: choose `gesture` (a name or its letter)."""
        self.mode = "select"
        self.gesture_choice.value = self.pipeline.gesture(gesture).name

    def _tuned_letter(self) -> str | None:
        """The letter whose ranges the sliders show: the last gesture's, if calibrated."""
        last = self.last_result
        if last is None or last.gesture is None:
            return None
        letter = self.pipeline.library[last.gesture].letter
        return self.pipeline.stages.tuned_letter(letter)

    def tune_range(self, axis: str, low_high: tuple[float, float]) -> PipelineResult | None:
        """Change a calibration range and redo the last letter with it.

        The range edited is the last gesture's letter's own when the
        calibration has one (that is the range the letter is normalised
        with), the pooled one otherwise.
        """
        self.pipeline.tune_range(axis, low_high, letter=self._tuned_letter())
        last = self.last_result
        if last is None or last.ink is None:
            self.panel.set_ranges({axis: low_high})
            return None
        result = self.pipeline.rerun(last)
        self.show(result)
        return result

    def show(self, result: PipelineResult) -> None:
        """Send a result to the avatar, then the panel and the plots.

        The avatar's messages go first. The panel, status and plots (tens of
        widget messages and about a second of matplotlib on a busy machine)
        wait until the avatar reports the new gesture's first frame, so they
        share neither the transport nor the processor with it; if no report
        comes within `DETAILS_FALLBACK_S` (no page), they are drawn anyway.
        Without an event loop (tests) they are drawn at once. A newer result
        replaces details still waiting: only its panel and plots are drawn
        (the result callbacks still see every result).
        """
        self.results.append(result)
        gesture = None
        if result.motion is not None:
            gesture = self.pipeline.library[result.gesture]
            self._n_shows += 1
            self._up_ms_by_show[self._n_shows] = (
                self.pad.last_up_ms if result.ink is not None else None
            )
            self.avatar.show_motion(result.motion, prototypes=gesture.prototypes, name=gesture.name)
        self._flush_superseded()

        def draw() -> None:
            self._show_details(result, gesture)

        loop = _running_loop()
        if gesture is None or loop is None or not hasattr(self.avatar, "on_first_frame"):
            _later(draw)
            return
        token = self._n_shows
        self._pending_details = (token, result, draw)
        loop.call_later(DETAILS_FALLBACK_S, lambda: self._run_details(token))

    def _flush_superseded(self) -> None:
        """A result whose details still wait is superseded: tell its callbacks only."""
        if self._pending_details is None:
            return
        _token, superseded, _draw = self._pending_details
        self._pending_details = None
        for cb in list(self._result_callbacks):
            cb(superseded)

    def _run_details(self, token: int) -> None:
        if self._pending_details is not None and self._pending_details[0] == token:
            _token, _result, draw = self._pending_details
            self._pending_details = None
            draw()

    def _show_details(self, result: PipelineResult, gesture: Any) -> None:
        self.panel.show(result)
        letter = self._tuned_letter()
        self.panel.set_ranges(self.pipeline.stages.ranges_for(letter))
        whose = f"letter {letter}" if letter else "pooled"
        self.panel.range_title.value = f"<b>calibration range</b> <small>({whose})</small>"
        total = result.timings_s.get("total")
        took = "" if total is None else f" in {total * 1e3:.1f} ms"
        self.status.value = (
            f"{html.escape(result.gesture)}{took}" if result.gesture else html.escape(result.reason)
        )
        if gesture is not None and self.plots is not None:
            self.plots.show_result(result, gesture)
        for cb in list(self._result_callbacks):
            cb(result)

    def _letter_started(self) -> None:
        # A new letter means a new gesture is coming: stop the old one, which
        # also frees the browser (software WebGL draws every playing frame)
        # for the ink and for the reaction at the pen-up.
        if self.pause_while_writing and getattr(self.avatar, "playing", False):
            self.avatar.pause()

    def _first_frame(self, report: dict) -> None:
        token = int(report.get("token", -1))
        # The avatar has drawn the new gesture: now the panel and the plots.
        _later(lambda: self._run_details(token))
        up_ms = self._up_ms_by_show.pop(token, None)
        if up_ms is not None and "frame_ms" in report:
            self.first_frame_latencies_ms.append(
                (str(report.get("name", "")), float(report["frame_ms"]) - up_ms)
            )

    def state(self) -> dict:
        """A JSON-friendly digest of the last result and the pad (for the kernel probe)."""
        ink = self.pad.last_ink
        return {
            "n_results": len(self.results),
            "last": None if self.last_result is None else self.last_result.summary(),
            "mode": self.mode,
            "errors": list(self.errors),
            "pad": {
                "n_letters": self.pad.n_letters,
                "time_origin_ms": self.pad.time_origin_ms,
                "last_t_ms": None if ink is None else ink.t_ms.tolist(),
                "last_pressure": None
                if ink is None or ink.pressure is None
                else ink.pressure.tolist(),
                "last_tilt_deg": None
                if ink is None or ink.tilt_deg is None
                else ink.tilt_deg.tolist(),
                "last_pointer_types": None if ink is None else list(ink.pointer_types),
                "latencies_ms": list(self.pad.latencies_ms),
                "first_frame_latencies_ms": list(self.first_frame_latencies_ms),
                "callback_times_s": list(self.pad.callback_times_s),
            },
        }
