"""Synthetic frames: the seeded camera noise a replay adds to noise-free frames."""

import numpy as np
import pytest

from pdmap.hardware import render

GREY = np.full((48, 64, 3), 128, np.uint8)
DEPTH = np.full((48, 64), 900, np.uint16)


def test_noise_has_the_requested_spread_and_no_bias():
    color, depth = render.CameraNoise(seed=0, grey_sigma=4.0, depth_sigma_mm=1.0)(GREY, DEPTH, 7)
    grey = color.astype(float) - 128
    mm = depth.astype(float) - 900
    assert abs(grey.mean()) < 0.1
    assert grey.std() == pytest.approx(4.0, rel=0.03)
    # rounding N(0, 1) to whole millimetres: variance 1 + 1/12
    assert abs(mm.mean()) < 0.05
    assert mm.std() == pytest.approx(np.sqrt(1 + 1 / 12), rel=0.05)


def test_noise_is_set_by_seed_and_frame_number_whatever_the_order():
    noise = render.CameraNoise(seed=3)
    first = noise(GREY, DEPTH, 1)
    second = noise(GREY, DEPTH, 2)
    again = render.CameraNoise(seed=3)(GREY, DEPTH, 1)  # a fresh replay, frame 1 first or not
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    assert np.mean(first[0] != second[0]) > 0.5  # another frame, other noise
    other_seed = render.CameraNoise(seed=4)(GREY, DEPTH, 1)
    assert np.mean(first[0] != other_seed[0]) > 0.5


def test_noise_saturates_at_the_ends_of_the_ranges_and_leaves_the_input_alone():
    black, white = np.zeros_like(GREY), np.full_like(GREY, 255)
    near = np.zeros_like(DEPTH)
    noise = render.CameraNoise(seed=0, grey_sigma=20.0)
    dark, zero = noise(black, near, 1)
    bright, _ = noise(white, near, 1)
    assert dark.dtype == np.uint8
    assert zero.dtype == np.uint16
    assert dark.min() == 0
    assert 0 < dark.max() < 100
    assert bright.max() == 255
    assert bright.min() > 155
    assert zero.min() == 0
    assert zero.max() < 10
    assert black.max() == 0
    assert near.max() == 0


def test_noise_refuses_negative_levels():
    with pytest.raises(ValueError, match="noise levels"):
        render.CameraNoise(seed=0, grey_sigma=-1.0)


def test_noise_is_the_same_deviates_added_and_clipped_at_every_level():
    noise = render.CameraNoise(seed=5, grey_sigma=30.0, depth_sigma_mm=3.0)
    mid_color, mid_depth = noise(GREY, DEPTH, 4)
    grey = mid_color.astype(int) - 128  # |deviate| < 128 here: the deviates themselves
    mm = mid_depth.astype(int) - 900
    assert abs(grey).max() < 128
    for level in (0, 40, 250, 255):
        color, _ = noise(np.full_like(GREY, level), DEPTH, 4)
        np.testing.assert_array_equal(color, np.clip(level + grey, 0, 255))
    for level in (0, 2, 65534):
        _, depth = noise(GREY, np.full_like(DEPTH, level), 4)
        np.testing.assert_array_equal(depth, np.clip(level + mm, 0, 65535))
