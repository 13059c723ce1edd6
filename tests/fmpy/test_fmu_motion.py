"""The machine that moves, through fmpy: servo setpoints (tool.r_cmd, q_cmd.*) with input
derivatives as velocity feed-forward, tool.deviation relative to the commanded tooltip
(tool.r_command), the FMU state round trip of a commanded run, and a setpoint outside
the workspace (an error, never a crash)."""
import numpy as np
import pytest

from pkmfmu import Driver, grid

R_CMD = [f"tool.r_cmd[{i}]" for i in (1, 2, 3)]
R_COMMAND = [f"tool.r_command[{i}]" for i in (1, 2, 3)]
DEVIATION = [f"tool.deviation[{i}]" for i in (1, 2, 3)]
TOOL_R = [f"tool.r[{i}]" for i in (1, 2, 3)]
METHODS = {"radau": 1, "linearized": 2}


def drive(drv, points, command, rate, outputs):
    """Sets tool.r_cmd = command(t) and its derivative rate(t) at every point."""
    vr = [drv.vr[n] for n in R_CMD]
    rows = [drv.get(outputs)]
    for t, t_next in zip(points[:-1], points[1:]):
        drv.fmu.setReal(vr, list(command(t)))
        drv.fmu.setRealInputDerivatives(vr, [1, 1, 1], list(rate(t)))
        drv.fmu.doStep(t, t_next - t)
        rows.append(drv.get(outputs))
    return np.array(rows)


def test_a_slow_tool_ramp_is_tracked_and_the_deviation_excludes_the_commanded_motion():
    # 1 mm/s along x for 50 ms with the velocity feed-forward: the tooltip follows the
    # command, tool.deviation stays at the static value (a few nm), tool.r_command moves.
    v = 1e-3
    drv = Driver().init({"damping.zeta": 0.02})
    try:
        pts = grid(0.05, 1e-4)
        rows = drive(drv, pts, lambda t: (v * t, 0, 0), lambda t: (v, 0, 0),
                     DEVIATION + R_COMMAND + TOOL_R)
        dev, cmd, r = rows[:, :3], rows[:, 3:6], rows[:, 6:]
        moved = cmd[-1, 0] - cmd[0, 0]
        assert abs(moved - v * pts[-1]) < 1e-12
        np.testing.assert_allclose(dev, r - cmd, atol=1e-15)
        # Velocity-step transient at t = 0 (about v / omega_servo); then the error falls.
        late = np.abs(dev[len(pts) // 2:]).max()
        print(f"slow ramp 1 mm/s: max |tool.deviation| {np.abs(dev).max():.3e} m, "
              f"after 25 ms {late:.3e} m (motion {moved:.3e} m)")
        assert late < 1e-2 * moved
    finally:
        drv.free()


@pytest.mark.parametrize("method", METHODS)
def test_a_commanded_run_and_its_fmu_state_round_trip(method):
    w, radius = 5.0, 1e-3
    command = lambda t: (radius * (np.cos(w * t) - 1), radius * np.sin(w * t), 0.0)  # noqa
    rate = lambda t: (-radius * w * np.sin(w * t), radius * w * np.cos(w * t), 0.0)  # noqa
    outs = DEVIATION + R_COMMAND + TOOL_R
    drv = Driver().init({"solver.method": METHODS[method]})
    try:
        pts = grid(0.004, 1e-4)
        drive(drv, pts[:21], command, rate, outs)
        state = drv.fmu.getFMUstate()
        blob = drv.fmu.serializeFMUstate(state)
        first = drive(drv, pts[20:], command, rate, outs)
        drv.fmu.setFMUstate(state)
        again = drive(drv, pts[20:], command, rate, outs)
        diff = np.abs(first - again).max()
        print(f"{method}: restored run differs by {diff:.3e} m")
        if method == "linearized":
            assert np.array_equal(first, again)
        else:
            # Radau: round-off only. The forward-kinematics cache of the workspace is not
            # part of the FMU state, and reading outputs before fmi2GetFMUstate leaves it
            # warm in the original run only (also without a commanded motion).
            assert diff < 1e-15
        fresh = Driver().init({"solver.method": METHODS[method]})
        try:
            fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
            fresh_run = drive(fresh, pts[20:], command, rate, outs)
            assert np.abs(first - fresh_run).max() < (0 if method == "linearized" else 1e-15) \
                or np.array_equal(first, fresh_run)
        finally:
            fresh.free()
        drv.fmu.freeFMUstate(state)
    finally:
        drv.free()


def test_a_setpoint_outside_the_workspace_is_an_error_not_a_crash():
    from fmpy.fmi1 import FMICallException
    drv = Driver().init()
    try:
        drv.fmu.setReal([drv.vr["tool.r_cmd[1]"]], [0.3])
        with pytest.raises(FMICallException):
            drv.fmu.doStep(0.0, 1e-4)
        # fmi2DoStep reports the failure as fmi2Discard with the reason in logStatusError.
        assert any("leaves the workspace" in m for s, c, m in drv.messages
                   if c == "logStatusError"), drv.messages
    finally:
        drv.free()


@pytest.mark.parametrize("name, value, words", [
    ("tool.r_cmd[3]", 0.14, "slider 1 would be at d = 0.30"),       # 0.164 + 0.14 > 0.3
    ("q_cmd.d[2]", 0.2, "q_cmd.d[2] = 2.000000e-1 m leaves the workspace: slider 2"),
    ("q_cmd.d[3]", -0.17, "slider 3 would be at d = -0.007"),        # below the base
])
def test_a_setpoint_beyond_the_slider_travel_is_discarded_with_the_command_named(
        name, value, words):
    from fmpy.fmi1 import FMICallException
    drv = Driver().init()
    try:
        drv.fmu.setReal([drv.vr[name]], [value])
        with pytest.raises(FMICallException):
            drv.fmu.doStep(0.0, 1e-4)
        text = " ".join(m for s, c, m in drv.messages if c == "logStatusError")
        assert words in text and "slider.d_max" in text and "tool.r_cmd = (" in text, text
    finally:
        drv.free()
    if name != "tool.r_cmd[3]":
        return
    # with the travel raised to 0.35 m the same command is a move
    drv = Driver().init({"slider.d_max": 0.35})
    try:
        z0 = drv.get(R_COMMAND)[2]
        drv.fmu.setReal([drv.vr[name]], [value])
        drv.fmu.doStep(0.0, 1e-4)
        assert drv.get(R_COMMAND)[2] - z0 == pytest.approx(value, abs=1e-12)
    finally:
        drv.free()


def test_a_slider_travel_below_the_initial_pose_is_a_parameter_error():
    from fmpy.fmi1 import FMICallException
    drv = Driver()
    with pytest.raises(FMICallException):
        drv.init({"slider.d_max": 0.1})
    text = " ".join(m for _, _, m in drv.messages)
    assert "slider.d_max" in text and "0.1" in text and "q0.d" in text, text
    drv.free()
