"""Illegal call sequences, a wrong GUID, bad parameters, NaN or infinite inputs: fmi2Error
(or NULL from fmi2Instantiate) with a logged message naming the cause; the instance can
still be reset or freed; nothing crashes."""
import math

import pytest
from fmpy.fmi1 import FMICallException

from pkmfmu import Driver, TOOL_DR


def refused(drv, call, *words):
    """`call` fails with fmi2Error and the last error message contains every word."""
    n = len(drv.errors())
    with pytest.raises(FMICallException) as e:
        call()
    assert "status 3" in str(e.value), e.value
    new = drv.errors()[n:]
    assert new, "no message logged"
    for w in words:
        assert any(w in m for m in new), (w, new)
    return new[-1]


def test_wrong_guid_and_model_exchange_are_refused():
    with pytest.raises(Exception, match="Failed to instantiate"):
        Driver(guid="{00000000-0000-0000-0000-000000000000}")
    # The refusal is logged: re-run with our own logger kept.
    d = Driver.__new__(Driver)
    try:
        Driver.__init__(d, guid="{bad}")
    except Exception:
        pass
    assert any("GUID" in m and "{bad}" in m for _, _, m in d.messages)


def test_illegal_call_sequences():
    drv = Driver()
    f = drv.fmu
    refused(drv, lambda: f.doStep(0.0, 1e-5), "fmi2DoStep", "illegal call sequence")
    refused(drv, lambda: drv.get(TOOL_DR), "fmi2GetReal", "illegal call sequence")
    refused(drv, lambda: f.exitInitializationMode(), "illegal call sequence")
    refused(drv, lambda: f.terminate(), "illegal call sequence")
    drv.init()
    refused(drv, lambda: f.setupExperiment(startTime=0.0), "illegal call sequence")
    refused(drv, lambda: f.enterInitializationMode(), "illegal call sequence")
    refused(drv, lambda: drv.set_named({"link.E": 1e11}), "link.E", "fixed parameter")
    refused(drv, lambda: f.setReal([drv.vr["tool.r[1]"]], [0.0]), "tool.r[1]", "output")
    refused(drv, lambda: f.setReal([9999], [0.0]), "unknown value reference 9999")
    refused(drv, lambda: f.getInteger([drv.vr["link.E"]]), "link.E", "Real")
    f.doStep(0.0, 1e-5)
    f.terminate()
    refused(drv, lambda: f.doStep(1e-5, 1e-5), "illegal call sequence")
    f.reset()
    drv.init()
    f.doStep(0.0, 1e-5)
    f.reset()
    f.setupExperiment(startTime=0.0, stopTime=2e-5)
    f.enterInitializationMode()
    f.exitInitializationMode()
    f.doStep(0.0, 2e-5)
    refused(drv, lambda: f.doStep(2e-5, 1e-5), "stopTime")
    drv.free()


@pytest.mark.parametrize("params, words", [
    ({"mass.platform": -1.0}, ["mass.platform", "-1"]),
    ({"link.D_inner": 0.02}, ["link.D_inner", "0.02", "link.D_outer"]),
    ({"link.L": 0.0}, ["link.L", "0"]),
    ({"q0.d[1]": 1.0}, ["q0", "1.000000"]),
    ({"shape.in_plane": 2, "shape.in_plane_set": "fixed-mass:1"}, ["shape.in_plane_set", "fixed-mass:1"]),
    ({"damping.zeta": 1.5}, ["damping.zeta", "1.5"]),
    ({"solver.rtol": 0.0}, ["solver.rtol", "0"]),
])
def test_bad_parameters_at_exit_initialization(params, words):
    drv = Driver()
    f = drv.fmu
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    drv.set_named(params)
    refused(drv, f.exitInitializationMode, "fmi2ExitInitializationMode", *words)
    # The instance is in the error state: it can be reset and used again, or freed.
    refused(drv, lambda: f.doStep(0.0, 1e-5), "illegal call sequence")
    f.reset()
    drv.init()
    f.doStep(0.0, 1e-5)
    drv.free()


@pytest.mark.parametrize("name, value, words", [
    ("modes", 7, ["modes", "7", "1..=6"]),
    ("modes", 0, ["modes", "0"]),
    ("shape.out_of_plane", 9, ["shape.out_of_plane", "9", "fixed_mass"]),
    ("shape.out_of_plane_set", "fixed-mass:one", ["shape.out_of_plane_set", "fixed-mass:one"]),
    ("shape.in_plane_set", "100% %s%n", ["shape.in_plane_set", "100% %s%n"]),
    ("link.E", math.nan, ["link.E", "NaN"]),
])
def test_bad_parameters_at_the_set_call(name, value, words):
    drv = Driver()
    refused(drv, lambda: drv.set_named({name: value}), *words)
    drv.init()  # the refused value was not taken
    drv.fmu.doStep(0.0, 1e-5)
    drv.free()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_are_refused_and_change_nothing(value):
    drv = Driver().init()
    f = drv.fmu
    tool = drv.vr["F_tool[3]"]
    f.setReal([tool], [5.0])
    f.doStep(0.0, 1e-5)
    before = drv.get(TOOL_DR)
    refused(drv, lambda: f.setReal([tool], [value]), "F_tool[3]", "finite")
    refused(drv, lambda: f.setRealInputDerivatives([tool], [1], [value]), "F_tool[3]", "finite")
    refused(drv, lambda: f.setRealInputDerivatives([tool], [2], [1.0]), "order 2")
    assert drv.get(TOOL_DR) == before
    assert f.getReal([tool]) == [5.0]
    f.doStep(1e-5, 1e-5)  # still usable
    drv.free()


def test_debug_logging_categories():
    drv = Driver(logging_on=True).init()
    assert any(c == "logEvents" and "initialized" in m for _, c, m in drv.messages)
    drv.fmu.setDebugLogging(False, [])
    n = len(drv.messages)
    drv.fmu.doStep(0.0, 1e-5)
    with pytest.raises(FMICallException):
        drv.fmu.doStep(3.0, 1e-5)
    assert len(drv.messages) == n  # everything off, errors too
    drv.fmu.reset()
    drv.fmu.setDebugLogging(True, ["logAll", "logStatusError"])
    drv.init()
    drv.fmu.doStep(0.0, 1e-5)
    assert any(c == "logAll" and "fmi2DoStep" in m and "rhs" in m for _, c, m in drv.messages)
    with pytest.raises(FMICallException):
        drv.fmu.setDebugLogging(True, ["logNothing"])
    assert any("logNothing" in m for m in drv.errors())
    drv.free()


def test_forces_beyond_the_declared_range_are_refused_without_a_change():
    """min/max of the model description: |F| <= 1 MN (a force of 1e200 N was accepted and
    gave NaN energies after fmi2OK)."""
    drv = Driver().init({"solver.method": 2})
    try:
        vr = drv.vr["F_tool[1]"]
        drv.fmu.setReal([vr], [3.0])
        for bad in (1e200, -2e6):
            try:
                drv.fmu.setReal([vr], [bad])
                raise AssertionError(f"accepted F_tool[1] = {bad}")
            except FMICallException:
                pass
            assert "F_tool[1]" in drv.errors()[-1] and "outside" in drv.errors()[-1]
            assert drv.get(["F_tool[1]"]) == [3.0]
    finally:
        drv.free()
