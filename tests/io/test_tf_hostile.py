"""Hostile /tf samples: bad numbers are skipped with a note, cycles of any length are one InputError."""

from __future__ import annotations

import math

import numpy as np
import pytest

from p2ag.errors import InputError
from p2ag.io.rosbag import TfBuffer

S = 1_000_000_000
GOOD_Q = (0.0, 0.0, math.sin(math.pi / 8), math.cos(math.pi / 8))


@pytest.mark.parametrize("t, q", [((0, 0, 1), (math.nan, 0, 0, 1)), ((0, 0, 1), (0, 0, 0, 0)),
                                  ((math.inf, 0, 1), (0, 0, 0, 1)), ((0, 0, 1e300), (0, 0, 0, 1)),
                                  ((0, 0, 1), (0, 0, 0, math.inf))])
def test_a_bad_sample_is_skipped_and_the_edge_keeps_its_good_ones(t, q):
    tf = TfBuffer()
    tf.add("base_link", "cam", 0, t, q)  # the only sample of a new edge: no edge without samples is left
    assert tf.lookup("base_link", "cam", 0) is None
    tf.add("base_link", "cam", S, (0, 0, 1), GOOD_Q)
    tf.add("base_link", "cam", 2 * S, t, q)
    T = tf.lookup("base_link", "cam", S)
    assert T is not None and np.all(np.isfinite(T))
    np.testing.assert_allclose(T[:3, 3], [0, 0, 1])
    assert sum(tf.skipped.values()) == 2 and tf.notes()


def test_huge_but_finite_quaternion_gives_the_right_rotation():
    tf = TfBuffer()
    tf.add("base_link", "cam", 0, (0, 0, 0), [1e200 * c for c in GOOD_Q])
    T = tf.lookup("base_link", "cam", 0)
    np.testing.assert_allclose(T[:2, :2], [[math.cos(math.pi / 4), -math.sin(math.pi / 4)],
                                           [math.sin(math.pi / 4), math.cos(math.pi / 4)]], atol=1e-12)


def test_a_frame_that_is_its_own_parent_is_skipped():
    tf = TfBuffer()
    tf.add("cam", "cam", 0, (0, 0, 0), (0, 0, 0, 1))
    tf.add("base_link", "cam", 0, (0, 0, 1), (0, 0, 0, 1))
    assert tf.lookup("base_link", "cam", 0) is not None
    assert any("to itself ('cam')" in n for n in tf.notes())


@pytest.mark.parametrize("length", [2, 3, 7])
def test_a_cycle_of_any_length_is_one_error_naming_it(length):
    tf = TfBuffer()
    frames = [f"f{i}" for i in range(length)]
    for i, child in enumerate(frames):  # f0 <- f1 <- ... <- f{n-1} <- f0
        tf.add(frames[(i + 1) % length], child, 0, (0.1, 0, 0), (0, 0, 0, 1), static=True)
    with pytest.raises(InputError, match=r"TF tree has a cycle \(.*f0.*\)") as err:
        tf.lookup("base_link", "f0", 0)
    assert str(err.value).count(" -> ") == length
