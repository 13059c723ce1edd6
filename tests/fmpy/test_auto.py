"""solver.method = auto through the C API (issue 10): the default; on the chattering
regenerative cut (the cell master of cell.py with MillingForce) its error against Radau
at rtol 1e-10 is within the linearized method's; logEvents says when it switches; an FMU
state saved before a switch and restored (also serialized into a fresh instance)
replays across the switch bit for bit; reading the outputs at every step or never gives
identical trajectories (radau, linearized, auto)."""
import numpy as np
import pytest

import cell
from pkmfmu import Driver

SLIDER = [f"F_d[{i}]" for i in (1, 2, 3)]
COORDS = [f"theta[{i}]" for i in (1, 2, 3)] + [f"d[{i}]" for i in (1, 2, 3)] + \
    [f"theta_dot[{i}]" for i in (1, 2, 3)] + [f"d_dot[{i}]" for i in (1, 2, 3)]
OUTPUTS = ["tool.r[1]", "tool.r[2]", "tool.r[3]", "tool.dr[1]", "energy.total"] + COORDS


def kick(t):
    """200 N on slider 1 for 2 ms: auto goes to radau, then back once it rings down."""
    return [200.0, 0.0, 0.0] if t < 2e-3 - 1e-12 else [0.0, 0.0, 0.0]


def points():
    """Steps of 1e-4 s to 3 ms, then of 2e-3 s to 0.1 s."""
    ts = [k * 1e-4 for k in range(31)]
    ts += [3e-3 + k * 2e-3 for k in range(1, 49)]
    return ts


def drive(drv, ts, read=True, state_at=None):
    """Steps through ts under kick(); the outputs OUTPUTS after every step (read=False:
    only at the end); with state_at, also the FMU state got at that point."""
    slider = [drv.vr[n] for n in SLIDER]
    rows, state = [], None
    for t, t_next in zip(ts[:-1], ts[1:]):
        if state_at is not None and t == state_at:
            state = drv.fmu.getFMUState()
        drv.fmu.setReal(slider, kick(t))
        drv.fmu.doStep(t, t_next - t)
        if read:
            rows.append(drv.get(OUTPUTS))
    if not read:
        rows.append(drv.get(OUTPUTS))
    return np.array(rows), state


def test_auto_is_the_default_and_logs_its_switches():
    drv = Driver(logging_on=True).init()
    assert drv.fmu.getInteger([drv.vr["solver.method"]]) == [3]
    drive(drv, points())
    events = [m for s, c, m in drv.messages if c == "logEvents" and "auto switches" in m]
    print("\n".join(events))
    assert any("switches to radau" in m for m in events), drv.messages[-5:]
    assert any("switches to linearized" in m for m in events), drv.messages[-5:]
    # No indicator warning in auto: it acts on the indicator instead.
    assert not [m for s, c, m in drv.messages if c == "logStatusWarning"]


def test_state_saved_before_a_switch_replays_across_it_bit_for_bit():
    ts = points()
    drv = Driver().init({"solver.method": 3})
    first, state = drive(drv, ts, state_at=ts[2])
    data = drv.fmu.serializeFMUstate(state)
    drv.fmu.setFMUState(state)
    again, _ = drive(drv, ts[2:])
    assert np.array_equal(first[2:].view(np.uint64), again.view(np.uint64))
    fresh = Driver(name="fresh").init({"solver.method": 1})
    s2 = fresh.fmu.deSerializeFMUstate(data)
    fresh.fmu.setFMUState(s2)
    third, _ = drive(fresh, ts[2:])
    assert np.array_equal(first[2:].view(np.uint64), third.view(np.uint64))


@pytest.mark.parametrize("method", [1, 2, 3], ids=["radau", "linearized", "auto"])
def test_reading_outputs_every_step_or_never_gives_the_same_trajectory(method):
    ts = points()[:20]
    every, _ = drive(Driver(name="every").init({"solver.method": method}), ts)
    never, _ = drive(Driver(name="never").init({"solver.method": method}), ts, read=False)
    assert np.array_equal(every[-1].view(np.uint64), never[-1].view(np.uint64))


def test_auto_on_the_chattering_cut_is_within_the_linearized_methods_error_and_the_cells_own():
    """On the chattering cut auto's error against tight radau (same communication step)
    equals the linearized method's, and stays below the error of the cell itself at that
    step: tight radau at h against tight radau at h / 8 (the cutting force is held over
    a communication step, so the cell converges in h at first order)."""
    stop, h = 0.02, 1e-5
    tight = {"solver.method": 1, "solver.rtol": 1e-10, "solver.atol": 1e-14}
    runs = {}
    for name, params, step in [("tight", tight, h), ("tight h/8", tight, h / 8),
                               ("linearized", {"solver.method": 2}, h),
                               ("auto", {"solver.method": 3}, h)]:
        p = dict(cell.MACHINE_PARAMETERS)
        p.update(params)
        runs[name] = cell.run_cell(depth=0.6e-3, stop=stop, step=step, machine_parameters=p)
    ref = runs["tight"].deviation
    peak = np.abs(ref - ref[0]).max()
    err = {k: np.abs(runs[k].deviation - ref).max() / peak for k in ("linearized", "auto")}
    # The cell's own step error: h against h/8 at the communication points of h.
    fine = cell.deviation_at(runs["tight h/8"], runs["tight"], h / 8)
    cell_error = np.abs(fine - ref).max() / peak
    print(f"chattering cut (0.6 mm, {stop} s): peak {peak:.3e} m; error/peak {err}; "
          f"the cell's own error at h = {h:g} (against h/8): {cell_error:.2e}")
    # The cut chatters: the deviation grows to tens of µm.
    assert peak > 2e-5
    assert err["auto"] <= 1.01 * err["linearized"], err
    assert err["auto"] < cell_error, (err, cell_error)
