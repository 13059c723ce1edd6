"""The C boundary against hostile callers (FMU.md Behaviour): handles that are never
reused, a stale handle refused, a call from inside the logger callback refused, one
instance used from two threads refused call by call without corrupting it, a failed step
discarded with fmi2LastSuccessfulTime, and the experiment restored with an FMU state."""
import ctypes
import threading

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from pkmfmu import Driver, grid, run_points

OK, DISCARD, ERROR = 0, 2, 3


def c_api(drv):
    """The raw C functions of the loaded library, with their FMI 2.0 signatures."""
    dll = drv.fmu.dll
    do_step = dll.fmi2DoStep
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    do_step.restype = ctypes.c_int
    get_real = dll.fmi2GetReal
    get_real.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                         ctypes.POINTER(ctypes.c_double)]
    get_real.restype = ctypes.c_int
    return do_step, get_real


def read(get_real, handle, vr):
    vrs = (ctypes.c_uint * 1)(vr)
    out = (ctypes.c_double * 1)()
    return get_real(handle, vrs, 1, out), out[0]


def test_handles_are_never_reused_and_a_stale_handle_is_refused():
    # One loaded copy of the library (each extraction would load a copy of its own): the
    # keeper holds it loaded while instances come and go.
    keeper = Driver(name="keeper")
    handles = []
    for k in range(4):
        drv = Driver(name=f"h{k}", unzipdir=keeper.dir).init()
        handles.append(drv.fmu.component)
        drv.fmu.freeInstance()
    assert len(set(handles)) == len(handles)
    live = Driver(name="live", unzipdir=keeper.dir).init()
    do_step, get_real = c_api(live)
    assert live.fmu.component not in handles
    for stale in handles:  # freed handles: refused, the live instance untouched
        assert do_step(stale, 0.0, 1e-5, 1) == ERROR
        assert read(get_real, stale, live.vr["tool.r[1]"])[0] == ERROR
    assert do_step(live.fmu.component, 0.0, 1e-5, 1) == OK
    assert live.fmu.getRealStatus(2) == 1e-5
    live.fmu.freeInstance()
    keeper.free()


def test_a_call_from_inside_the_logger_callback_is_refused():
    drv = Driver(name="reentrant", logging_on=True)
    do_step, get_real = c_api(drv)
    answers = []
    logged = drv.messages
    inner = logged.append

    inside = []

    class Reenter(list):
        def append(self, m):
            inner(m)
            if len(answers) < 3 and not inside:  # the refusal is logged too: no recursion
                inside.append(1)
                answers.append(read(get_real, drv.fmu.component, drv.vr["modes"])[0])
                inside.pop()
    drv.messages = Reenter()
    drv.init()  # logs events, each of which tries to call back in
    assert answers and all(a == ERROR for a in answers), answers
    assert any("another call on this instance is running" in m for _, _, m in logged)
    assert do_step(drv.fmu.component, 0.0, 1e-5, 1) == OK  # still usable
    drv.free()


def test_one_instance_on_two_threads_is_refused_call_by_call_and_not_corrupted():
    points = grid(0.02, 1e-5)
    ref = Driver(name="ref").init({"solver.method": 2})
    expected = run_points(ref, points, lambda t: (1.0, 0.5, 2.0), ["tool.r[1]"])
    ref.free()

    drv = Driver(name="shared").init({"solver.method": 2})
    do_step, get_real = c_api(drv)
    handle, vr = drv.fmu.component, drv.vr["tool.r[1]"]
    statuses, stop = [], threading.Event()

    def reader():
        while not stop.is_set():
            statuses.append(read(get_real, handle, vr)[0])

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        got = run_points(drv, points, lambda t: (1.0, 0.5, 2.0), ["tool.r[1]"])
    except FMICallException:
        got = None  # a step refused because the reader held the instance: allowed
    finally:
        stop.set()
        thread.join()
    assert set(statuses) <= {OK, ERROR} and statuses
    if got is not None:
        assert np.array_equal(got.view(np.uint64), expected.view(np.uint64))
    drv.free()


def test_a_failed_step_is_discarded_and_the_last_successful_time_is_known():
    """1 MN on slider 1 (the largest force the FMU takes) drives the machine into a
    singular pose within a 1 ms step (after 0.19 ms): the integrator fails; the step is
    discarded, the state stays at the start of the step."""
    drv = Driver(name="fail").init({"solver.method": 1})
    do_step, _ = c_api(drv)
    run_points(drv, grid(1e-4, 1e-5), lambda t: (0.0, 0.0, 0.0), ["tool.r[1]"])
    t = drv.fmu.getRealStatus(2)
    before = drv.get(["tool.r[1]", "d[1]"])
    saved = drv.fmu.getFMUState()
    drv.fmu.setReal([drv.vr["F_d[1]"]], [1e6])
    assert do_step(drv.fmu.component, t, 1e-3, 1) == DISCARD
    assert drv.fmu.getRealStatus(2) == t
    # The state at the start of the step (outputs re-evaluated from it: equal up to the
    # round-off of the forward-kinematics warm start, which reading outputs moves).
    assert drv.get(["tool.r[1]", "d[1]"]) == pytest.approx(before, rel=1e-12, abs=0)
    assert do_step(drv.fmu.component, t, 1e-3, 1) == ERROR  # step failed: restore first
    drv.fmu.setFMUState(saved)
    drv.fmu.setReal([drv.vr["F_d[1]"]], [0.0])
    assert do_step(drv.fmu.component, t, 1e-4, 1) == OK
    drv.free()


def test_the_experiment_is_part_of_the_fmu_state():
    long = Driver(name="long")
    long.fmu.setupExperiment(tolerance=1e-6, startTime=0.0, stopTime=1.0)
    long.fmu.enterInitializationMode()
    long.fmu.exitInitializationMode()
    data = long.fmu.serializeFMUstate(long.fmu.getFMUState())
    short = Driver(name="short")
    short.fmu.setupExperiment(tolerance=1e-6, startTime=0.0, stopTime=1e-4)
    short.fmu.enterInitializationMode()
    short.fmu.exitInitializationMode()
    do_step, _ = c_api(short)
    assert do_step(short.fmu.component, 0.0, 1e-3, 1) == ERROR  # past its own stopTime
    short.fmu.setFMUState(short.fmu.deSerializeFMUstate(data))
    assert do_step(short.fmu.component, 0.0, 1e-3, 1) == OK  # the restored experiment
    long.free()
    short.free()
