"""The VPP score, its classes and the target obstacle."""

from __future__ import annotations

import math

import pytest

from workbench.features import select_target, vpp_class, vpp_score


def test_the_score_follows_the_study_formula_and_maps_into_the_unit_interval() -> None:
    g_raw, g = vpp_score(volume_m3=0.002, shape=0.1, theta_rad=math.pi / 2, delta=0.0004)
    assert g_raw == pytest.approx(0.0004 / (0.002 * 0.1) * 0.5)
    assert g == pytest.approx(g_raw / (1 + g_raw))
    assert g == pytest.approx(1 / (1 + math.exp(-math.log(g_raw))))  # the study's form of the map


def test_bigger_less_round_rocks_uphill_score_lower() -> None:
    base = vpp_score(0.002, 0.1, math.pi / 2, 0.0003)[1]
    assert vpp_score(0.004, 0.1, math.pi / 2, 0.0003)[1] < base
    assert vpp_score(0.002, 0.2, math.pi / 2, 0.0003)[1] < base
    assert vpp_score(0.002, 0.1, math.pi / 2 + 0.2, 0.0003)[1] < base


def test_degenerate_scores() -> None:
    assert vpp_score(0.0, 0.1, 1.0, 0.1) == (math.inf, 1.0)
    assert all(math.isnan(v) for v in vpp_score(math.nan, 0.1, 1.0, 0.1))


@pytest.mark.parametrize(("g", "cls"), [(0.1, "S"), (0.3, "S"), (0.31, "P"), (0.79, "P"), (0.8, "O"),
                                        (0.99, "O"), (math.nan, "S")])
def test_classes_split_at_the_two_thresholds(g: float, cls: str) -> None:
    assert vpp_class(g, 0.3, 0.8) == cls


def test_the_target_is_the_nearest_obstacle_inside_the_forward_corridor() -> None:
    centroids = [[3.5, 0.0, 0], [2.0, 0.1, 0], [1.0, 0.6, 0], [1.5, -0.3, 0], [-1.0, 0.0, 0]]
    assert select_target(centroids, corridor_width_m=0.8, max_range_m=3.0) == 3
    assert select_target(centroids[:3], corridor_width_m=0.1, max_range_m=3.0) is None
    assert select_target([], corridor_width_m=0.8, max_range_m=3.0) is None
