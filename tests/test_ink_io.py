"""Ink files: JSON collections, InkML and the $1 logs; round trips and bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gesturelab._files import FileFormatError
from gesturelab.ink import Ink, Stroke
from gesturelab.ink_io import (
    INKS_FORMAT,
    InkCollection,
    ink_from_dict,
    ink_to_dict,
    load_dollar1,
    read_dollar1,
    read_dollar1_xml,
    read_ink_collection,
    read_inkml,
    read_inks_json,
    write_inkml,
    write_inks_json,
)

RICH = Ink(
    (
        Stroke(
            [[0, 0], [10.5, 0.25]],
            [1000.0, 1016.5],
            pressure=[0.2, 0.4],
            tilt_deg=[[10, -5], [3, 3]],
            pointer_type="pen",
        ),
        Stroke([[5, 5]], [1100.0], pointer_type="touch"),
    ),
    label="k",
    pad_size_px=(400, 300),
)
PLAIN = Ink.from_points([[(1, 2, 3), (4, 5, 6)]])


@st.composite
def inks(draw: st.DrawFn) -> Ink:
    strokes = []
    for _ in range(draw(st.integers(1, 3))):
        n = draw(st.integers(1, 5))
        num = st.floats(-1e5, 1e5, allow_nan=False, allow_subnormal=False)
        xy = draw(st.lists(st.tuples(num, num), min_size=n, max_size=n))
        t = draw(st.lists(num, min_size=n, max_size=n))
        p = draw(st.one_of(st.none(), st.lists(st.floats(0, 1), min_size=n, max_size=n)))
        tilt = draw(
            st.one_of(
                st.none(),
                st.lists(st.tuples(st.floats(-90, 90), st.floats(-90, 90)), min_size=n, max_size=n),
            )
        )
        ptype = draw(st.sampled_from(["mouse", "pen", "touch", "unknown"]))
        strokes.append(Stroke(np.array(xy), np.array(t), p, tilt, ptype))
    label = draw(st.one_of(st.none(), st.sampled_from(["a", "Z", "star", "é"])))
    pad = draw(st.one_of(st.none(), st.just((640.0, 480.0))))
    return Ink(tuple(strokes), label=label, pad_size_px=pad)


# ---------------------------------------------------------------- JSON


def test_json_round_trip_with_tags_and_meta(tmp_path: Path) -> None:
    path = write_inks_json(
        tmp_path / "inks.json",
        [RICH, PLAIN],
        tags=[{"condition": "fast"}, {}],
        meta={"user": "ada"},
    )
    obj = json.loads(path.read_text())
    assert obj["format"] == INKS_FORMAT and obj["version"] == 1
    coll = read_ink_collection(path)
    assert coll.inks == (RICH, PLAIN)
    assert coll.tags == ({"condition": "fast"}, {})
    assert coll.meta == {"user": "ada"}
    assert read_inks_json(path) == [RICH, PLAIN]


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(inks(), min_size=0, max_size=3))
def test_json_round_trip_any_inks(tmp_path: Path, items: list[Ink]) -> None:
    path = write_inks_json(tmp_path / "any.json", items)
    assert read_inks_json(path) == items


def test_dict_round_trip() -> None:
    assert ink_from_dict(ink_to_dict(RICH)) == RICH
    with pytest.raises(TypeError, match="expected an Ink"):
        ink_to_dict("x")


def test_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = write_inks_json(tmp_path / "inks.json", [PLAIN])
    before = path.read_bytes()
    with pytest.raises(ValueError):
        write_inks_json(path, [RICH], meta={"bad": float("nan")})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["inks.json"]


def _write(tmp_path: Path, obj: object) -> Path:
    p = tmp_path / "f.json"
    p.write_text(json.dumps(obj))
    return p


def _good() -> dict:
    return {"format": INKS_FORMAT, "version": 1, "meta": {}, "inks": [ink_to_dict(PLAIN)]}


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.update(format="other"), "expected format 'gesturelab.inks'"),
        (lambda d: d.update(version=2), "version 2 is newer"),
        (lambda d: d.update(inks={}), "expected 'inks' as a list"),
        (lambda d: d.update(meta=[]), "expected 'meta' as an object"),
        (lambda d: d["inks"][0].update(strokes=[]), "ink 0: an ink needs at least one stroke"),
        (lambda d: d["inks"][0].update(strokes={}), "ink 0: expected 'strokes' as a list"),
        (lambda d: d["inks"][0]["strokes"][0].pop("t_ms"), "ink 0, stroke 0: expected 't_ms'"),
        (
            lambda d: d["inks"][0]["strokes"][0].update(x_px=[1, "2"]),
            "'x_px' must hold only numbers",
        ),
        (
            lambda d: d["inks"][0]["strokes"][0].update(y_px=[1]),
            "'x_px' has 2 values but 'y_px' has 1",
        ),
        (
            lambda d: d["inks"][0]["strokes"][0].update(pressure=[0.5, 2.0]),
            r"ink 0, stroke 0: pressure must lie in \[0, 1\]",
        ),
        (
            lambda d: d["inks"][0]["strokes"][0].update(pointer_type="pencil"),
            "pointer_type must be one of",
        ),
        (
            lambda d: d["inks"][0]["strokes"][0].update(tilt_x_deg=[0, 0]),
            "expected 'tilt_y_deg'",
        ),
        (lambda d: d["inks"][0].update(label=""), "ink 0: label must be a non-empty string"),
        (lambda d: d["inks"][0].update(tags={"a": 1}), "'tags' must map strings to strings"),
        (lambda d: d["inks"].append(3), "ink 1: expected an object, got int"),
    ],
)
def test_json_bad_files_name_the_problem(tmp_path: Path, mutate, message: str) -> None:
    d = _good()
    mutate(d)
    with pytest.raises(FileFormatError, match=message):
        read_ink_collection(_write(tmp_path, d))


def test_json_missing_and_not_json(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        read_inks_json(tmp_path / "none.json")
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(FileFormatError, match="not valid JSON"):
        read_inks_json(p)


def test_collection_validation() -> None:
    with pytest.raises(ValueError, match=r"one tag dict per ink \(1\), got 2"):
        InkCollection((PLAIN,), ({}, {}))
    with pytest.raises(TypeError, match="item 0 is a str, not an Ink"):
        InkCollection(("x",))
    with pytest.raises(ValueError, match="must map strings to strings"):
        InkCollection((PLAIN,), ({"a": 1},))


# ---------------------------------------------------------------- InkML


def test_inkml_round_trip_one_ink(tmp_path: Path) -> None:
    path = write_inkml(tmp_path / "k.inkml", RICH)
    text = path.read_text()
    assert 'xmlns="http://www.w3.org/2003/InkML"' in text
    assert '<annotation type="truth">k</annotation>' in text
    assert 'name="F"' in text and 'name="OTx"' in text
    assert read_inkml(path) == [RICH]


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(inks(), min_size=1, max_size=3))
def test_inkml_round_trip_any_inks(tmp_path: Path, items: list[Ink]) -> None:
    path = write_inkml(tmp_path / "any.inkml", items)
    assert read_inkml(path) == items


def test_inkml_write_rejects_nothing_and_non_inks(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least one Ink"):
        write_inkml(tmp_path / "x.inkml", [])
    with pytest.raises(TypeError, match="item 0 is a int"):
        write_inkml(tmp_path / "x.inkml", [1])


HANDWRITTEN = """<?xml version="1.0"?>
<ink xmlns="http://www.w3.org/2003/InkML">
  <traceFormat>
    <channel name="X" type="decimal" units="mm"/>
    <channel name="Y" type="decimal" units="mm"/>
    <channel name="T" type="decimal" units="s"/>
    <channel name="F" type="integer" max="1024"/>
  </traceFormat>
  <annotation type="truth">z</annotation>
  <trace>10 0 0 512, '1 '2 '0.5 '0, "1 "0 "0 "256</trace>
</ink>
"""


def test_inkml_hand_written_file_with_difference_encoding(tmp_path: Path) -> None:
    p = tmp_path / "hand.inkml"
    p.write_text(HANDWRITTEN)
    (ink,) = read_inkml(p)
    assert ink.label == "z"
    mm = 96.0 / 25.4
    # Explicit (10, 0), then first differences (+1, +2), then second
    # differences: velocity (1, 2) + (1, 0) = (2, 2), so (13, 4).
    np.testing.assert_allclose(ink.xy_px, np.array([[10, 0], [11, 2], [13, 4]]) * mm)
    np.testing.assert_allclose(ink.t_ms, [0, 500, 1000])
    np.testing.assert_allclose(ink.pressure, [0.5, 0.5, 0.75])
    assert ink.strokes[0].pointer_type == "unknown"


REFERENCED = """<ink xmlns="http://www.w3.org/2003/InkML">
  <definitions>
    <inkSource xml:id="tablet" description="pen">
      <traceFormat>
        <channel name="X"/><channel name="Y"/><channel name="T"/><channel name="F" max="4"/>
      </traceFormat>
      <activeArea width="2" height="1" units="in"/>
    </inkSource>
    <traceFormat xml:id="xyt">
      <channel name="X"/><channel name="Y"/><channel name="T"/>
    </traceFormat>
    <context xml:id="c1" inkSourceRef="#tablet"/>
    <context xml:id="c2" inkSourceRef="#tablet" traceFormatRef="#xyt"/>
  </definitions>
  <traceGroup>
    <annotation type="truth">q</annotation>
    <trace contextRef="#c1">0 0 0 1, 1 1 10 2</trace>
    <trace contextRef="#c2">5 5 20</trace>
  </traceGroup>
  <context inkSourceRef="#tablet" traceFormatRef="#xyt"/>
  <traceGroup><trace>7 7 30, 8 8 40</trace></traceGroup>
</ink>
"""


def test_inkml_references_between_sources_formats_and_contexts(tmp_path: Path) -> None:
    p = tmp_path / "ref.inkml"
    p.write_text(REFERENCED)
    first, second = read_inkml(p)
    assert first.label == "q" and second.label is None
    np.testing.assert_allclose(first.strokes[0].pressure, [0.25, 0.5])
    assert first.strokes[1].pressure is None  # c2 takes its own format
    assert first.strokes[0].pointer_type == "pen"
    assert first.pad_size_px == (192.0, 96.0)
    # The context given under <ink> is the current one for traces without a ref.
    assert second.n_points == 2 and second.strokes[0].pointer_type == "pen"
    bad = REFERENCED.replace(
        'inkSourceRef="#tablet"/>\n    <context xml:id="c2"',
        'inkSourceRef="#nope"/>\n    <context xml:id="c2"',
    )
    p.write_text(bad)
    with pytest.raises(FileFormatError, match="reference to unknown inkSource '#nope'"):
        read_inkml(p)


def test_inkml_without_time_channel(tmp_path: Path) -> None:
    p = tmp_path / "xy.inkml"
    p.write_text(
        '<ink xmlns="http://www.w3.org/2003/InkML"><trace>0 0, 1 1</trace>'
        "<trace>5 5, 6 6, 7 7</trace></ink>"
    )
    with pytest.raises(FileFormatError, match=r"no T channel.*pass sample_interval_ms"):
        read_inkml(p)
    (ink,) = read_inkml(p, sample_interval_ms=10)
    np.testing.assert_array_equal(ink.t_ms, [0, 10, 20, 30, 40])
    assert ink.n_strokes == 2


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("<notink/>", "expected an <ink> root element, got <notink>"),
        ("<ink", "not well-formed XML"),
        ('<ink xmlns="http://www.w3.org/2003/InkML"></ink>', "no <trace> elements"),
        (
            '<ink xmlns="http://www.w3.org/2003/InkML"><trace>0 0 0</trace></ink>',
            "ink 0, trace 0, point 0: expected 2 values for the trace format, got 3",
        ),
        (
            '<ink xmlns="http://www.w3.org/2003/InkML"><trace>0 zz</trace></ink>',
            "cannot read 'zz'",
        ),
        (
            '<ink xmlns="http://www.w3.org/2003/InkML"><trace contextRef="#nope">0 0</trace></ink>',
            "unknown context '#nope'",
        ),
        (
            '<ink xmlns="http://www.w3.org/2003/InkML"><traceFormat><channel name="X" units="km"/>'
            '<channel name="Y"/></traceFormat><trace>0 0</trace></ink>',
            "channel X has units 'km'",
        ),
        (
            '<ink xmlns="http://www.w3.org/2003/InkML"><traceFormat><channel name="X"/>'
            '<channel name="Y"/><channel name="T"/><channel name="F" max="1"/></traceFormat>'
            "<trace>0 0 0 2</trace></ink>",
            r"trace 0: pressure must lie in \[0, 1\]",
        ),
    ],
)
def test_inkml_bad_files_name_the_problem(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "bad.inkml"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=message):
        read_inkml(p)


def test_inkml_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no InkML file"):
        read_inkml(tmp_path / "none.inkml")


# ---------------------------------------------------------------- $1 logs

GESTURE = (
    '\ufeff<?xml version="1.0" encoding="utf-8" standalone="yes"?>\r\n'
    '<Gesture Name="left_sq_bracket07" Subject="4" Speed="fast" Number="7" NumPts="3" '
    'Millseconds="20" AppName="Gestures">\r\n'
    '  <Point X="66" Y="252" T="11462293" />\r\n'
    '  <Point X="66" Y="252" T="11462293" />\r\n'
    '  <Point X="60" Y="270" T="11462313" />\r\n'
    "</Gesture>\r\n"
)


def test_dollar1_synthetic_file(tmp_path: Path) -> None:
    p = tmp_path / "g.xml"
    p.write_bytes(GESTURE.encode("utf-8"))
    g = read_dollar1(p)
    assert (g.name, g.subject, g.speed, g.number) == ("left_sq_bracket07", 4, "fast", 7)
    assert g.shape == g.ink.label == "left_sq_bracket"
    assert g.declared_duration_ms == 20
    np.testing.assert_array_equal(g.ink.t_ms, [11462293, 11462293, 11462313])
    np.testing.assert_array_equal(g.ink.xy_px[-1], [60, 270])
    assert g.ink.strokes[0].pointer_type == "pen" and g.ink.pressure is None
    assert read_dollar1_xml(p) == g.ink


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('Speed="fast"', 'Speed="quick"', r"expected Speed in \['slow', 'medium', 'fast'\]"),
        ('Subject="4"', 'Subject="four"', "attribute Subject='four' is not an integer"),
        ('Number="7" ', "", "lacks the 'Number' attribute"),
        ('Name="left_sq_bracket07"', 'Name="07"', "has no shape before its digits"),
        ('X="60"', 'X="sixty"', "point 2 needs numeric X, Y and T"),
        ("<Gesture ", "<Gesturo ", "not well-formed XML"),
    ],
)
def test_dollar1_bad_files_name_the_problem(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    p = tmp_path / "g.xml"
    p.write_text(GESTURE.replace(old, new))
    with pytest.raises(FileFormatError, match=message):
        read_dollar1(p)


def test_dollar1_without_points_or_wrong_root(tmp_path: Path) -> None:
    p = tmp_path / "g.xml"
    p.write_text('<Gesture Name="v01" Subject="2" Speed="slow" Number="1"></Gesture>')
    with pytest.raises(FileFormatError, match="has no <Point> elements"):
        read_dollar1(p)
    p.write_text("<Other/>")
    with pytest.raises(FileFormatError, match="expected a <Gesture> root element, got <Other>"):
        read_dollar1(p)
    with pytest.raises(FileNotFoundError, match=r"no \$1 log file"):
        read_dollar1(tmp_path / "none.xml")


def test_dollar1_real_file(shared_dir: Path) -> None:
    p = shared_dir / "datasets" / "dollar1" / "s02" / "slow" / "arrow01.xml"
    g = read_dollar1(p)
    assert (g.shape, g.subject, g.speed, g.number) == ("arrow", 2, "slow", 1)
    assert g.ink.n_points == 85  # NumPts
    assert g.ink.t_ms[-1] - g.ink.t_ms[0] == g.declared_duration_ms == 2933
    np.testing.assert_array_equal(g.ink.xy_px[0], [43, 230])


def test_load_dollar1_filters_and_sorts(shared_dir: Path) -> None:
    root = shared_dir / "datasets" / "dollar1"
    gs = load_dollar1(root, subjects=[3], shapes=["v", "x"], speeds=["fast", "slow"])
    assert len(gs) == 2 * 2 * 10
    assert [g.speed for g in gs[:20]] == ["slow"] * 20
    assert {g.subject for g in gs} == {3}
    assert [g.number for g in gs[:10]] == list(range(1, 11))
    with pytest.raises(ValueError, match="speeds must be among"):
        load_dollar1(root, speeds=["brisk"])
    with pytest.raises(FileNotFoundError, match="no \\$1 log matched"):
        load_dollar1(root, shapes=["heart"])


def test_load_dollar1_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"no \$1 log folder"):
        load_dollar1(tmp_path / "nothing")
