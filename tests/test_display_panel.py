"""The features panel, driven with pipeline results."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ipywidgets")

from gesturelab.calibration import DEFAULT_AXES, POOLED, Calibration, Range
from gesturelab.data import load_library
from gesturelab.display.panel import FeaturesPanel, vertex_label
from gesturelab.ink import Ink
from gesturelab.pipeline import Pipeline, default_stages
from gesturelab.recognition import Recognizer


def zigzag(scale=100.0, dt_ms=10.0):
    u = np.linspace(0.0, 1.0, 41)
    return Ink.from_points(
        [np.stack([scale * u, scale * 0.5 * np.abs((u * 4) % 2 - 1), dt_ms * np.arange(41)], 1)]
    )


def arch():
    a = np.linspace(np.pi, 0.0, 41)
    return Ink.from_points(
        [np.stack([50 * (1 + np.cos(a)), -100 * np.sin(a), 10.0 * np.arange(41)], 1)]
    )


@pytest.fixture(scope="module")
def pipe():
    cal = Calibration(
        DEFAULT_AXES,
        {POOLED: {"size": Range(1000.0, 8000.0, 32000.0), "speed": Range(1.0, 0.4, 0.2)}},
    )
    rec = Recognizer([zigzag().with_label("w"), arch().with_label("n")])
    return Pipeline(load_library(), recognizer=rec, stages=default_stages(cal))


@pytest.fixture
def panel(pipe):
    st = pipe.stages
    return FeaturesPanel(st.axes, st.ranges, display_features=st.display_features)


def test_shows_letter_score_runner_up_params_and_weights(pipe, panel):
    res = pipe(zigzag())
    panel.show(res)
    snap = panel.snapshot()
    assert ">w</b>" in snap["letter_html"] and "runner-up <b>n</b>" in snap["letter_html"]
    assert f"({res.recognition.score:.2f})" in snap["letter_html"]
    assert "wave" in snap["letter_html"]
    assert snap["axes"]["size"]["normalised"] == pytest.approx(res.normalised["size"])
    assert snap["axes"]["size"]["raw"] == "5000"
    assert snap["params"] == pytest.approx(dict(res.params))
    np.testing.assert_allclose(snap["weights"], res.weights)
    assert len(snap["weights"]) == 8
    assert snap["display"]["pressure_mean"] == "—"  # a mouse ink has no pressure


def test_rejected_letter_says_not_recognised(pipe, panel):
    strict = Pipeline(
        pipe.library, recognizer=pipe.recognizer.with_threshold(1.0), stages=pipe.stages
    )
    res = strict(arch().with_label(None))
    panel.show(res)
    snap = panel.snapshot()
    assert "not recognised" in snap["letter_html"]
    assert snap["weights"] == [] or all(w == 0 for w in snap["weights"])


def test_axes_change_rebuilds_bars(pipe, panel):
    panel.show(pipe(zigzag()))
    assert len(panel.snapshot()["weights"]) == 8
    panel.show(pipe.perform("bow", {"size": 0.25, "speed": 0.5}))
    snap = panel.snapshot()
    assert list(snap["params"]) == ["size", "speed"]
    np.testing.assert_allclose(snap["weights"], [0.375, 0.375, 0.125, 0.125])
    assert "selected gesture <b>bow</b>" in snap["letter_html"]


def test_range_slider_calls_back_with_axis_and_range(panel):
    got = []
    panel.on_range_change(lambda axis, rng: got.append((axis, rng)))
    panel.range_sliders["size"].value = (2000.0, 30000.0)
    assert got == [("size", (2000.0, 30000.0))]
    panel.set_ranges({"size": (1500.0, 20000.0)})  # from code: no callback
    assert len(got) == 1 and panel.ranges["size"] == (1500.0, 20000.0)


def test_bad_ranges_and_vertices_are_named():
    with pytest.raises(ValueError, match="no calibration range given for axis 'size'"):
        FeaturesPanel({"size": "area_px2"}, {})
    with pytest.raises(ValueError, match=r"range of 'size' must be finite with low < high"):
        FeaturesPanel({"size": "area_px2"}, {"size": (5.0, 1.0)})
    assert vertex_label(("size", "speed"), (1, 0)) == "size+ speed-"
    with pytest.raises(ValueError, match=r"expected a vertex of 2 coordinates, got \(1,\)"):
        vertex_label(("size", "speed"), (1,))
