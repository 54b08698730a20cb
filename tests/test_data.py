"""The sample-data registry: shipped library by name, user folders by path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import gesturelab
from gesturelab import Synthesizer
from gesturelab.data import (
    gesture_names,
    load_gesture,
    load_library,
    load_skeleton,
    sample_data_dir,
    save_gesture,
    shipped_library_dir,
)
from gesturelab.skeleton import UPPER_BODY_JOINTS, upper_body_skeleton

REQUIRED = {"wave": "w", "bow": "b", "shrug": "s", "point": "p", "nod": "n"}


def test_sample_data_is_found_from_the_package_not_shared():
    assert sample_data_dir() == Path(gesturelab.__file__).resolve().parents[1] / "sample_data"
    assert shipped_library_dir().is_dir()
    assert "shared" not in shipped_library_dir().parts


def test_shipped_library_has_the_required_gestures_bound_to_their_letters():
    lib = load_library()
    for name, letter in REQUIRED.items():
        assert lib.gesture_for_letter(letter).name == name
        assert lib.gesture_for_letter(letter.upper()).name == name
    assert set(REQUIRED) <= set(gesture_names())
    assert any(len(g.axes) == 3 for g in lib)
    assert all(len(g.prototypes.prototypes) == 2 ** len(g.axes) for g in lib)


def test_shipped_prototypes_are_50_hz_on_the_shipped_skeleton():
    lib = load_library()
    assert lib.skeleton.joint_names == UPPER_BODY_JOINTS
    np.testing.assert_array_equal(lib.skeleton.offsets_m, upper_body_skeleton().offsets_m)
    for g in lib:
        assert g.frame_time_s == 0.02
        assert g.joint_names == lib.skeleton.joint_names


def test_load_gesture_and_load_skeleton_match_the_library():
    lib = load_library()
    wave = load_gesture("wave")
    assert wave.letter == "w"
    assert wave.axes == ("size", "speed", "force")
    assert wave.description
    for v in wave.vertices:
        np.testing.assert_array_equal(wave[v].rotations, lib["wave"][v].rotations)
    assert load_skeleton().joint_names == lib.skeleton.joint_names


def test_unknown_names_and_letters_say_what_exists():
    with pytest.raises(KeyError, match=r"no gesture named 'juggle'.*'wave'"):
        load_gesture("juggle")
    with pytest.raises(KeyError, match=r"no gesture is bound to letter 'q'; bound letters"):
        load_library().gesture_for_letter("q")


def test_a_user_folder_loads_through_the_same_registry(tmp_path):
    save_gesture(tmp_path, load_gesture("nod"))
    lib = load_library(tmp_path)
    assert lib.names == ["nod"]
    assert load_gesture("nod", path=tmp_path).axes == load_gesture("nod").axes
    assert load_skeleton(tmp_path).joint_names == UPPER_BODY_JOINTS


def test_shipped_gestures_synthesize_between_their_vertices():
    g = load_gesture("wave")
    synth = Synthesizer(g.prototypes)
    mid = synth({"size": 0.5, "speed": 0.5, "force": 0.5})
    slow, fast = g[(0, 0, 0)].duration_s, g[(0, 1, 0)].duration_s
    assert fast < mid.duration_s < slow
