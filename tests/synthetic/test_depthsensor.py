"""The depth sensor's occlusion shadow, against a hand-computed band."""

from __future__ import annotations

import numpy as np

from depthbench.synthetic.native.depthsensor import sensor_depth_mm


def test_occlusion_shadow_is_the_disparity_step_wide():
    # background 2 m, a foreground board at 1 m from column 40 on; fx 420 px, baseline 5 cm:
    # disparities 10.5 and 21 px, so the 10 background columns left of the board (k = 1..10 < 10.5)
    # are hidden from the second imager
    z = np.full((8, 64), 2.0, np.float32)
    z[:, 40:] = 1.0
    out = sensor_depth_mm(z, 420.0, np.random.default_rng(0), noise_c_per_m=0.0, edge_dropout=0.0, speckle=0.0)
    assert out.dtype == np.uint16
    np.testing.assert_array_equal(out[:, :30], 2000)
    np.testing.assert_array_equal(out[:, 30:40], 0)
    np.testing.assert_array_equal(out[:, 40:], 1000)
    # a flat scene has a disparity span of 0: no band, nothing dropped
    flat = sensor_depth_mm(np.full((4, 16), 3.0, np.float32), 420.0, np.random.default_rng(0), noise_c_per_m=0.0,
                           edge_dropout=0.0, speckle=0.0)
    np.testing.assert_array_equal(flat, 3000)
