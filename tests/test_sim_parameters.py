"""The simulation's parameters that need no Drake: the robot's reaction-wheel limits and the
whole-body controller's gains (these run where pydrake is not installed)."""

import math
import subprocess
import sys

import pytest

from psp_opt.errors import InvalidParameterError
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.sim.controller_gains import REPLACEMENT_RULES, ControllerGains


@pytest.mark.parametrize(
    "field", ["flywheel_inertia_kgm2", "flywheel_speed_max_radps", "flywheel_torque_max_nm"]
)
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_wheel_limits_must_be_positive_and_finite(field, value):
    with pytest.raises(InvalidParameterError, match=field):
        RobotDescription(**{field: value})


def test_default_wheel_is_the_models_thin_ring():
    # 1 kg ring of radius 0.25 m (biped_model's budget): I = m r^2.
    assert DEFAULT_ROBOT.flywheel_inertia_kgm2 == pytest.approx(1.0 * 0.25**2)
    assert DEFAULT_ROBOT.flywheel_speed_max_radps == 400.0


def test_a_misspelt_replacement_rule_is_refused():
    """ControllerGains.replacement names a rule; a typo used to become the DCM rule."""
    for rule in REPLACEMENT_RULES:
        assert ControllerGains(replacement=rule).replacement == rule
    with pytest.raises(InvalidParameterError, match="'eq16'"):
        ControllerGains(replacement="eq16")


def test_the_gains_and_the_robot_import_without_drake():
    """With pydrake made unimportable, the modules of this file still import."""
    code = (
        "import sys; sys.modules['pydrake'] = None\n"
        "import psp_opt.robot, psp_opt.sim.controller_gains\n"
        "assert 'pydrake' not in {m.split('.')[0] for m in sys.modules if sys.modules[m]}\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
