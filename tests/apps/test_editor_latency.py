"""The frame marker's colour code and the input-to-picture meter (no window)."""

from __future__ import annotations

import numpy as np
import pytest

from sdeform_apps.editor.latency import MARKER_CODES, LatencyMeter, marker_code, marker_colours


def test_every_frame_number_reads_back_as_its_code_through_a_transfer_curve():
    for serial in range(80):
        colours = marker_colours(serial)
        for curve in (lambda c: c, lambda c: c ** (1 / 2.2), lambda c: 0.9 * c + 0.04):  # linear, sRGB-ish, dimmed
            screen = np.round(255 * curve(colours)).astype(int)
            assert marker_code(screen) == serial % MARKER_CODES
    # the last 35 frames never share a code with the newest: a picture that many frames behind
    # (the software renderer was seen six behind in a drag) is never taken for it
    codes = [marker_code(255 * marker_colours(s)) for s in range(200)]
    assert MARKER_CODES >= 36 and all(codes[s] not in codes[s - MARKER_CODES + 1:s] for s in range(MARKER_CODES, 200))


@pytest.mark.parametrize("rgb", [(6, 6, 8), (200, 190, 170), (100, 100, 100), (255, 255, 255), (0, 0, 0)])
def test_background_model_and_grey_pixels_carry_no_code(rgb):
    assert marker_code([rgb, (255, 0, 0)]) is None and marker_code([(255, 0, 0), rgb]) is None
    assert marker_code([(255, 0, 0), None]) is None  # a square not read


def test_a_picture_seen_on_screen_measures_from_its_oldest_input():
    meter = LatencyMeter()
    meter.input(1.00)
    meter.input(1.05)  # coalesced into frame 1: the older input counts
    meter.handed(1)
    meter.input(1.20)
    meter.handed(2)
    assert meter.backlog == 2
    assert meter.presented(1, 1.50) == pytest.approx([500.0])
    assert meter.backlog == 1 and meter.measured
    (ms,) = meter.presented(3, 1.60)  # a newer frame on screen shows the older ones' input too
    assert ms == pytest.approx(400.0) and meter.backlog == 0
    assert meter.median_ms() == pytest.approx(450.0)
    assert meter.latest_ms() == pytest.approx(400.0)  # the status line's figure: the latest picture's
    meter.handed(4)  # a frame with no new input measures nothing
    assert meter.backlog == 0
