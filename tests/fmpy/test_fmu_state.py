"""FMU state: get at t1, run to t2, set, run to t2 again: identical outputs to the last
bit; the same through serialize / deserialize into a fresh instance. Two instances on
two threads at once give the results of one at a time."""
import threading

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from pkmfmu import Driver, grid, pulse, require_fmu, run_points
from fmpy import read_model_description

OUTPUTS = [v.name for v in read_model_description(str(require_fmu())).modelVariables
           if v.causality == "output"]


def steps(t1, t2, h=1e-5):
    n = int(round((t2 - t1) / h))
    return [t1 + k * h for k in range(n + 1)]


@pytest.mark.parametrize("method", [1, 2, 3], ids=["radau", "linearized", "auto"])
def test_get_set_state_reproduces_the_run_bit_for_bit(method):
    drv = Driver().init({"solver.method": method})
    t1, t2 = 0.01005, 0.0125  # inside the pulse, then ringing
    run_points(drv, steps(0.0, t1), pulse, OUTPUTS)
    state = drv.fmu.getFMUState()
    first = run_points(drv, steps(t1, t2), pulse, OUTPUTS)
    drv.fmu.setFMUState(state)
    again = run_points(drv, steps(t1, t2), pulse, OUTPUTS)
    assert np.array_equal(first.view(np.uint64), again.view(np.uint64))
    assert drv.fmu.getRealStatus(2) == t2  # fmi2LastSuccessfulTime

    # Serialize, deserialize into a fresh instance (other process-level instance).
    data = drv.fmu.serializeFMUstate(state)
    assert bytes(data[:8]) == b"PKMFLEXS"
    drv.fmu.freeFMUState(state)
    fresh = Driver(name="fresh").init({"solver.method": method})
    s2 = fresh.fmu.deSerializeFMUstate(data)
    fresh.fmu.setFMUState(s2)
    fresh.fmu.freeFMUState(s2)
    third = run_points(fresh, steps(t1, t2), pulse, OUTPUTS)
    assert np.array_equal(first.view(np.uint64), third.view(np.uint64))

    # A state carries its parameters: a fresh instance with other parameters takes them.
    other = Driver(name="other").init({"modes": 3, "mass.platform": 0.5})
    s3 = other.fmu.deSerializeFMUstate(data)
    other.fmu.setFMUState(s3)
    fourth = run_points(other, steps(t1, t2), pulse, OUTPUTS)
    assert np.array_equal(first.view(np.uint64), fourth.view(np.uint64))
    assert other.fmu.getInteger([other.vr["modes"]]) == [2]

    # Corrupt or foreign bytes are refused with a message.
    bad = bytearray(data)
    bad[0] = ord("X")
    try:
        other.fmu.deSerializeFMUstate(bytes(bad))
        raise AssertionError("accepted a corrupt state")
    except FMICallException:
        pass
    assert any("magic" in m for m in other.errors())
    try:
        other.fmu.deSerializeFMUstate(bytes(data[:-20]))
        raise AssertionError("accepted a truncated state")
    except FMICallException:
        pass
    for d in (drv, fresh, other):
        d.free()


def test_failed_step_leaves_the_state_to_restore():
    drv = Driver().init()
    run_points(drv, steps(0.0, 1e-4), pulse, OUTPUTS)
    state = drv.fmu.getFMUState()
    before = drv.get(OUTPUTS)
    try:
        drv.fmu.doStep(0.5, 1e-5)  # wrong communication point
        raise AssertionError("accepted a wrong communication point")
    except FMICallException:
        pass
    assert any("currentCommunicationPoint" in m for m in drv.errors())
    drv.fmu.setFMUState(state)
    assert drv.get(OUTPUTS) == before
    drv.fmu.doStep(1e-4, 1e-5)
    drv.free()


def run_case(params, out, key):
    drv = Driver(name=key).init(params)
    out[key] = run_points(drv, grid(0.015, 1e-5), pulse, OUTPUTS)
    drv.free()


def test_two_instances_on_two_threads():
    cases = {"a": {}, "b": {"mass.platform": 1.0, "modes": 3}}
    alone = {}
    for k, p in cases.items():
        run_case(p, alone, k)
    together = {}
    threads = [threading.Thread(target=run_case, args=(p, together, k)) for k, p in cases.items()]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in cases:
        assert np.array_equal(alone[k].view(np.uint64), together[k].view(np.uint64)), k
    assert not np.array_equal(alone["a"], alone["b"])
