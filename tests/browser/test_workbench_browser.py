"""Notebook 01 in a real JupyterLab and chromium: write letters with a mouse and a pen.

The kernel is asked (through a second client on the page's kernel) what it
received: ink on the browser's clock, pen pressure and tilt, the recognised
letter and the gesture chosen. The avatar's 3D canvas is photographed twice
to check that it moves.
"""

from __future__ import annotations

import time

import harness
import numpy as np
import pytest

pytestmark = pytest.mark.browser

NOTEBOOK = "01_workbench.ipynb"


def _wait_for(predicate, *, timeout_s: float, what: str, interval_s: float = 0.2):
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        last = predicate()
        if last:
            return last
        time.sleep(interval_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; last value {last!r}")


@pytest.fixture(scope="module")
def workbench_page(lab, browser_context):
    page = browser_context.pages[0] if browser_context.pages else browser_context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    harness.open_notebook(page, lab, NOTEBOOK)
    harness.dismiss_news_prompt(page)
    harness.run_all_cells(page)
    page.wait_for_selector(".gesturelab-pad-overlay", timeout=60_000)
    page.wait_for_selector(".gesturelab-avatar canvas", timeout=60_000)
    probe = harness.KernelProbe(lab, NOTEBOOK)
    # Run-all is done when the notebook's last cell has shown the pipeline's demo.
    _wait_for(
        lambda: probe.eval_json("'wb' in globals() and len(wb.results) >= 2"),
        timeout_s=60,
        what="notebook 01 to run",
    )
    harness.wait_kernel_idle(page)
    yield page, probe, errors
    probe.close()


def _avatar_moves(page, shots_dir, name: str, *, gap_s: float = 0.3, tries: int = 10) -> float:
    """Photograph the avatar's canvas until it differs from the first shot.

    Gestures hold still for a while (a bow's deep phase), so two shots close
    together may match; the figure must move within ``gap_s * tries``.
    Returns the largest fraction of pixels that changed.
    """
    from PIL import Image

    canvas = page.locator(".gesturelab-avatar canvas").first
    canvas.scroll_into_view_if_needed()
    first_path = shots_dir / f"{name}-0.png"
    canvas.screenshot(path=str(first_path))
    first = np.asarray(Image.open(first_path).convert("RGB"), dtype=np.int16)
    best = 0.0
    for k in range(1, tries + 1):
        time.sleep(gap_s)
        path = shots_dir / f"{name}-{k}.png"
        canvas.screenshot(path=str(path))
        shot = np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)
        best = max(best, float(np.mean(np.any(np.abs(shot - first) > 8, axis=-1))))
        if best > 0.002:
            break
    return best


def _draw_and_wait(probe, draw) -> dict:
    before = probe.eval_json("len(wb.results)")
    t_page_before = None
    draw()
    _wait_for(
        lambda: probe.eval_json("len(wb.results)") > before,
        timeout_s=20,
        what="the kernel to receive the letter",
    )
    del t_page_before
    return probe.eval_json("wb.state()")


def test_mouse_letter_reaches_the_kernel_on_the_browser_clock(workbench_page, shots_dir):
    page, probe, errors = workbench_page
    letter = "w"
    expected_gesture = probe.eval_json(f"wb.pipeline.library.gesture_for_letter({letter!r}).name")
    path = harness.letter_path_css(page, probe, letter, size=0.7)
    page_origin = page.evaluate("() => performance.timeOrigin")
    t_before = page.evaluate("() => performance.now()")
    state = _draw_and_wait(probe, lambda: harness.draw_with_mouse(page, path))
    t_after = page.evaluate("() => performance.now()")
    pad = state["pad"]
    assert pad["last_pointer_types"] == ["mouse"]
    assert pad["last_pressure"] is None, "a mouse's constant 0.5 must not pass for pressure"
    t = np.array(pad["last_t_ms"])
    assert len(t) >= len(path) - 1
    # Times are the events' own timeStamps: inside the window the page saw.
    assert t_before <= t[0] and t[-1] <= t_after
    assert np.all(np.diff(t) >= 0)
    assert pad["time_origin_ms"] == pytest.approx(page_origin)
    last = state["last"]
    assert last["letter"] == letter, last
    assert last["gesture"] == expected_gesture
    assert last["pointer_types"] == ["mouse"]
    page.screenshot(path=str(shots_dir / "workbench-after-mouse.png"), full_page=True)
    changed = _avatar_moves(page, shots_dir, "avatar-mouse")
    assert changed > 0.002, f"avatar canvas barely changed between shots ({changed:.4%} of pixels)"
    assert not errors, errors


def test_pen_letter_carries_pressure_and_tilt(workbench_page, shots_dir):
    page, probe, errors = workbench_page
    letter = "b"
    expected_gesture = probe.eval_json(f"wb.pipeline.library.gesture_for_letter({letter!r}).name")
    path = harness.letter_path_css(page, probe, letter, size=0.6)
    pressures = list(np.linspace(0.35, 0.85, len(path)))
    cdp = page.context.new_cdp_session(page)
    state = _draw_and_wait(
        probe, lambda: harness.draw_with_pen(cdp, path, pressures=pressures, tilt_deg=(25, -15))
    )
    pad = state["pad"]
    assert pad["last_pointer_types"] == ["pen"]
    p = np.array(pad["last_pressure"])
    assert p is not None and len(p) == len(pad["last_t_ms"])
    # The browser sends force as pressure (float32): the range we pressed.
    assert p[1:-1].min() == pytest.approx(0.35, abs=0.03)
    assert p.max() == pytest.approx(0.85, abs=0.03)
    tilt = np.array(pad["last_tilt_deg"])
    np.testing.assert_allclose(tilt[1:-1], np.tile([25, -15], (len(tilt) - 2, 1)), atol=1)
    last = state["last"]
    assert last["letter"] == letter, last
    assert last["gesture"] == expected_gesture
    assert last["raw_features"]["pressure_mean"] == pytest.approx(np.mean(p), abs=1e-6)
    if "force" in last["params"]:
        assert last["params"]["force"] == pytest.approx(np.mean(p), abs=1e-6)
    page.screenshot(path=str(shots_dir / "workbench-after-pen.png"), full_page=True)
    for part in ("panel", "plots"):
        element = page.locator(f".gesturelab-{part}").first
        element.scroll_into_view_if_needed()
        element.screenshot(path=str(shots_dir / f"{part}-after-pen.png"))
    changed = _avatar_moves(page, shots_dir, "avatar-pen")
    assert changed > 0.002, f"avatar canvas barely changed between shots ({changed:.4%} of pixels)"
    # The avatar reported the first frame of each new motion on the page clock.
    lat = _wait_for(
        lambda: probe.eval_json("wb.first_frame_latencies_ms"),
        timeout_s=10,
        what="first-frame reports",
    )
    assert all(0 < ms < 5_000 for _name, ms in lat), lat
    assert not errors, errors


def test_letter_gap_joins_strokes_into_one_ink(workbench_page):
    page, probe, errors = workbench_page
    probe.eval_json("setattr(wb.pad, 'letter_gap_ms', 400.0) or 0")
    try:
        box = page.locator(".gesturelab-pad-overlay").bounding_box()
        x, y = box["x"], box["y"]
        before = probe.eval_json("wb.pad.n_letters")
        harness.draw_with_mouse(page, [(x + 100, y + 100 + 10 * k) for k in range(8)])
        harness.draw_with_mouse(page, [(x + 80 + 10 * k, y + 130) for k in range(6)])
        n_strokes = _wait_for(
            lambda: probe.eval_json(
                f"wb.pad.n_letters > {before} and wb.pad.last_ink.n_strokes"
            ),
            timeout_s=15,
            what="the letter to end after the gap",
        )
        assert n_strokes == 2
        assert probe.eval_json("wb.pad.n_letters") == before + 1
    finally:
        probe.eval_json("setattr(wb.pad, 'letter_gap_ms', 0.0) or 0")
    assert not errors, errors


def test_select_then_modulate_from_the_page(workbench_page, shots_dir):
    page, probe, errors = workbench_page
    workbench = page.locator(".gesturelab-workbench")
    workbench.get_by_text("select, then modulate").click()
    _wait_for(lambda: probe.eval_json("wb.mode") == "select", timeout_s=10, what="select mode")
    workbench.locator("select").first.select_option(label="n · nod")
    _wait_for(
        lambda: probe.eval_json("wb.gesture_choice.value") == "nod",
        timeout_s=10,
        what="the dropdown to reach the kernel",
    )
    try:
        path = harness.letter_path_css(page, probe, "w", size=0.5)
        state = _draw_and_wait(probe, lambda: harness.draw_with_mouse(page, path))
        last = state["last"]
        # The w only modulates the selected nod: nothing is recognised.
        assert last["gesture"] == "nod" and last["letter"] is None, last
        assert set(last["params"]) == {"size", "speed", "force"}
        page.screenshot(path=str(shots_dir / "workbench-select-mode.png"))
    finally:
        workbench.get_by_text("letter picks gesture").click()
    _wait_for(lambda: probe.eval_json("wb.mode") == "letter", timeout_s=10, what="letter mode")
    assert not errors, errors
