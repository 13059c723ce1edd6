"""tool.deviation (FMU.md): the tooltip minus its commanded position, servo compliance and
link elasticity together, the displacement a cutting-force model regenerates on."""
import numpy as np
import pytest

from pkmfmu import Driver, TOOL_DR, TOOL_R, grid, run_points

DEVIATION = [f"tool.deviation[{i}]" for i in (1, 2, 3)]


@pytest.mark.parametrize("method", [1, 2])
def test_deviation_is_the_tooltip_minus_its_initial_position(method):
    drv = Driver().init({"solver.method": method})
    try:
        assert drv.get(DEVIATION) == [0.0, 0.0, 0.0]
        r0 = np.array(drv.get(TOOL_R))
        rows = run_points(drv, grid(0.01, 1e-4), lambda t: (1.0, -2.0, 3.0),
                          DEVIATION + TOOL_R)
        dev, r = rows[:, :3], rows[:, 3:]
        # The same subtraction in the FMU and here: equal to rounding of the difference.
        assert np.max(np.abs(dev - (r - r0))) <= 1e-15
        assert np.max(np.abs(dev)) > 1e-6
    finally:
        drv.free()


def test_static_deviation_under_a_unit_tool_load_is_servo_plus_link_compliance():
    """MILLING.md Sec. 2: with the default servo, 1 N along x moves the tooltip 10.4 um
    statically, of which 1.7 um is link elasticity (tool.dr). The links are damped here
    (damping.zeta = 0.05) so that the response settles within the run."""
    drv = Driver().init({"solver.method": 2, "damping.zeta": 0.05})
    try:
        dr0 = np.array(drv.get(TOOL_DR))
        rows = run_points(drv, grid(0.4, 1e-4), lambda t: (1.0, 0.0, 0.0), DEVIATION + TOOL_DR)
        dev, dr = rows[-1, :3], rows[-1, 3:] - dr0
        assert dev[0] == pytest.approx(10.4e-6, rel=0.01)
        assert dr[0] == pytest.approx(1.7e-6, rel=0.03)
        # settled: the last 50 ms stay within 0.1 % of the final value
        tail = rows[-500:, 0]
        assert np.ptp(tail) < 1e-3 * abs(dev[0])
    finally:
        drv.free()
