"""Robot capability profiles."""

from __future__ import annotations

import pytest

from workbench.core import ConfigError
from workbench.features import RobotProfile


def test_the_default_go2_arm_can_slide_a_rock_of_a_few_litres_of_box() -> None:
    robot = RobotProfile()
    assert robot.max_arm_force_n == 20.0
    # 20 N / (0.6 * 9.81 m/s^2) = 3.4 kg of rock; at 2700 kg/m^3 filling half its box: 2.5 litres of box
    assert robot.pushable_box_volume_m3 == pytest.approx(20 / (0.6 * 9.80665) / 2700 / 0.5)


def test_obstacles_too_small_to_matter_or_too_large_to_interact_with_are_filtered() -> None:
    robot = RobotProfile()
    assert robot.admits((0.1, 0.1, 0.12))
    assert not robot.admits((0.3, 0.3, 0.02))  # terrain texture
    assert not robot.admits((1.5, 0.4, 0.3))  # a boulder or a terrain step
    assert not robot.admits((0.5, 0.5, 1.0))


def test_bad_profiles_name_the_parameter() -> None:
    with pytest.raises(ConfigError, match=r"'robot.max_arm_force_n' must be a float in \(0, inf\); got -5"):
        RobotProfile(max_arm_force_n=-5)
