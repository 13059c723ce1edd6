"""MillingForce.fmu through fmpy (MILLING.md Sec. 4): validates, the rigid-tool slotting
oracle of Sec. 3, bad input named and refused without a change, the FMU state with a
non-trivial surface history bit for bit, and the output derivative of F_tool against
finite differences."""
import math
import pathlib

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from pkmfmu import ROOT, Driver

FMU = ROOT / "target" / "fmu" / "MillingForce.fmu"
F = [f"F_tool[{i}]" for i in (1, 2, 3)]
DR = [f"dr[{i}]" for i in (1, 2, 3)]
# MILLING.md defaults (SI)
N, KTC, KTE, KRC, KRE = 2, 767.01e6, 27.7e3, 168.8e6, 26.6e3
FZ, RPM = 5e-6, 30000.0


def driver(params=None, name="mf"):
    return Driver(fmu=FMU, name=name).init(params or {})


def test_the_fmu_validates():
    assert validate_fmu(str(FMU)) == []


def test_rigid_slotting_forces_average_to_the_oracle():
    """Rigid tool, slotting, straight flutes sampled 2000 times per revolution: the
    revolution average of the sampled force is the oracle F_x = -N a (K_rc f_z/4 +
    K_re/pi), F_y = N a (K_tc f_z/4 + K_te/pi) to the sampling error of the rectangle
    rule on a force with jumps at entry and exit (the exact average is a test of the
    milling crate)."""
    a_p = 0.1e-3
    drv = driver({"helix": 0.0, "slices": 1})
    try:
        drv.set_named({"a_p": a_p})
        h = 60.0 / RPM / 2000
        t, rows = 0.0, []
        for k in range(2000):
            rows.append(drv.get(F))
            drv.fmu.doStep(t, h)
            t += h
        mean = np.mean(rows, axis=0)
        fx = -N * a_p * (KRC * FZ / 4 + KRE / math.pi)
        fy = N * a_p * (KTC * FZ / 4 + KTE / math.pi)
        assert mean[0] == pytest.approx(fx, rel=2e-3)
        assert mean[1] == pytest.approx(fy, rel=2e-3)
    finally:
        drv.free()


@pytest.mark.parametrize("name,value,words", [
    ("a_p", -1e-3, ["a_p", "-1"]),
    ("teeth", 0, ["teeth", "0"]),
    ("immersion", 1.5, ["immersion", "1.5"]),
    ("immersion", 0.0, ["immersion", "0"]),
    ("D", -0.002, ["D", "-2"]),
    ("pitch", "180,abc", ["pitch", "abc"]),
])
def test_bad_input_is_refused_with_the_variable_named(name, value, words):
    drv = Driver(fmu=FMU, name="bad")
    try:
        drv.fmu.setupExperiment(startTime=0.0)
        drv.fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            drv.set_named({name: value})
        text = " ".join(m for m in drv.errors())
        for w in words:
            assert w in text, (w, text)
        drv.fmu.exitInitializationMode()  # nothing was changed: the defaults build
    finally:
        drv.free()


def test_non_finite_values_are_refused():
    drv = driver()
    try:
        for bad in (math.nan, math.inf):
            with pytest.raises(FMICallException):
                drv.set_named({"dr[1]": bad})
        assert drv.get(["dr[1]"]) == [0.0]
    finally:
        drv.free()


def vibrating(drv, t0, steps, h=1e-5):
    """A cut with a wavy tool motion: the surface history is not trivial."""
    t, out = t0, []
    for k in range(steps):
        x = 2e-6 * math.sin(2 * math.pi * 731.0 * t)
        drv.fmu.setReal([drv.vr["dr[1]"], drv.vr["dr[2]"]], [x, 0.5 * x])
        out.append(drv.get(F + ["power", "h_max", "teeth_in_cut"]))
        drv.fmu.doStep(t, h)
        t += h
    return t, np.array(out)


def test_the_fmu_state_holds_the_surface_history_bit_for_bit():
    drv = driver()
    try:
        drv.set_named({"a_p": 0.2e-3})
        t, _ = vibrating(drv, 0.0, 300)
        state = drv.fmu.getFMUState()
        data = drv.fmu.serializeFMUstate(state)
        _, first = vibrating(drv, t, 300)
        drv.fmu.setFMUState(state)
        _, again = vibrating(drv, t, 300)
        assert np.array_equal(first.view(np.uint64), again.view(np.uint64))
        fresh = driver(name="fresh")
        fresh.fmu.setFMUState(fresh.fmu.deSerializeFMUstate(data))
        _, third = vibrating(fresh, t, 300)
        assert np.array_equal(first.view(np.uint64), third.view(np.uint64))
        nan = bytearray(data)
        nan[-12:-4] = np.array([np.nan]).tobytes()  # the last value of the surface history
        short = bytes(data[:-12]) + bytes(data[-4:])  # one value missing
        for bad in (bytes(nan), short):
            with pytest.raises(FMICallException):
                fresh.fmu.setFMUState(fresh.fmu.deSerializeFMUstate(bad))
            assert "corrupt FMU state" in fresh.errors()[-1]
        fresh.free()
    finally:
        drv.free()


def test_the_output_derivative_of_the_force_matches_finite_differences():
    drv = driver({"helix": 0.0, "slices": 1})
    try:
        drv.set_named({"a_p": 0.1e-3})
        h = 1e-7
        t = 0.0
        for _ in range(37):  # a tooth well inside the cut
            drv.fmu.doStep(t, 1e-5)
            t += 1e-5
        vr = [drv.vr[n] for n in F]
        rate = drv.fmu.getRealOutputDerivatives(vr, [1, 1, 1])
        f0 = np.array(drv.get(F))
        drv.fmu.doStep(t, h)
        f1 = np.array(drv.get(F))
        fd = (f1 - f0) / h
        assert np.max(np.abs(np.array(rate) - fd)) <= 1e-3 * np.max(np.abs(fd))
    finally:
        drv.free()


def test_two_instances_on_two_threads_give_the_results_of_one_at_a_time():
    import threading

    def cut(drv, out):
        drv.set_named({"a_p": 0.2e-3})
        out.append(vibrating(drv, 0.0, 400)[1])

    alone = []
    for k in range(2):
        d = driver(name=f"alone{k}")
        cut(d, alone)
        d.free()
    drivers = [driver(name=f"thread{k}") for k in range(2)]
    results = [[], []]
    threads = [threading.Thread(target=cut, args=(d, r)) for d, r in zip(drivers, results)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for d in drivers:
        d.free()
    for r in results:
        assert np.array_equal(r[0].view(np.uint64), alone[0].view(np.uint64))
