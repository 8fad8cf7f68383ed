"""Axis-aligned boxes."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core import FeatureError
from workbench.features import bounding_box


def test_the_box_spans_the_points_and_its_volume_is_the_product_of_its_sides() -> None:
    box = bounding_box(np.array([[1.0, 2.0, 3.0], [1.5, 2.2, 3.4], [1.2, 2.1, 3.1]]))
    assert box.size_m == pytest.approx((0.5, 0.2, 0.4))
    assert box.center_m == pytest.approx((1.25, 2.1, 3.2))
    assert box.volume_m3 == pytest.approx(0.04)


def test_scaling_a_box_keeps_its_centre() -> None:
    box = bounding_box(np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])).scaled(1.5)
    assert box.center_m == pytest.approx((0.5, 1.0, 1.5))
    assert box.size_m == pytest.approx((1.5, 3.0, 4.5))


def test_an_empty_box_is_an_error() -> None:
    with pytest.raises(FeatureError):
        bounding_box(np.zeros((0, 3)))
