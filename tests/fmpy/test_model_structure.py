"""The ModelStructure states the true direct dependencies of every output (FMU.md,
MILLING.md): probed through the C API by changing one input at a communication point and
reading every output without stepping. PkmFlex: tool.a depends directly on the forces
and the commands (tool.r_cmd, q_cmd), tool.deviation and tool.r_command on the commands,
nothing else on any input; MillingForce: F_tool, h_max and teeth_in_cut on dr[1], dr[2], a_p, f_z
and feed_direction, the power also on n.

A change counts as a dependence above 100 times round-off (1e-10 of the output plus
1e-13 in its unit): PkmFlex recomputes its
outputs after an input is set, and the forward kinematics then starts from a warm start
that earlier reads moved, which changes positions at the 1e-16 level (reading outputs
is not yet free of round-off effects: the configuration cache of issue 10)."""
import numpy as np
import pytest
from fmpy import read_model_description

from pkmfmu import FMU as PKMFLEX, ROOT, Driver

MILLING = ROOT / "target" / "fmu" / "MillingForce.fmu"


def declared(md):
    """output name -> set of input names it depends on directly, from the XML."""
    out = {}
    for u in md.outputs:
        deps = u.dependencies
        assert deps is not None, f"{u.variable.name}: no dependencies attribute"
        out[u.variable.name] = {d.name for d in deps}
    return out


def probed(drv, md, skip=()):
    """output name -> set of input names whose change moves it before any step."""
    outputs = [u.variable.name for u in md.outputs]
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.name not in skip]
    found = {o: set() for o in outputs}
    base = np.array(drv.get(outputs))
    # round-off of a difference of positions of 0.04 m is ~1e-17 m: 1e-15 absolute
    noise = 1e-12 * np.abs(base) + 1e-15
    for v in inputs:
        x0 = drv.get([v.name])[0]
        dx = 1e-3 * abs(x0) if x0 != 0 else 1e-6
        drv.set_named({v.name: x0 + dx})
        moved = np.array(drv.get(outputs))
        drv.set_named({v.name: x0})
        back = np.array(drv.get(outputs))
        assert np.all(np.abs(back - base) <= noise), "setting back restores"
        for o, a, b, e in zip(outputs, base, moved, noise):
            if abs(b - a) > 100 * e:
                found[o].add(v.name)
    return found


@pytest.mark.parametrize("method", [1, 2], ids=["radau", "linearized"])
def test_pkmflex_outputs_depend_directly_only_as_declared(method):
    md = read_model_description(str(PKMFLEX))
    drv = Driver(name="structure").init({"solver.method": method})
    try:
        drv.set_named({"F_tool[1]": 1.0, "F_d[2]": 2.0})
        for k in range(5):
            drv.fmu.doStep(k * 1e-5, 1e-5)
        # With the linearized method the first command switches the linear model to the
        # setpoint inputs (a new linearisation, exact to the method's accuracy, not to
        # round-off): the commands are probed with radau only.
        commands = [v.name for v in md.modelVariables if v.causality == "input"
                    and v.name.startswith(("tool.r_cmd", "q_cmd"))]
        got = probed(drv, md, skip=commands if method == 2 else ())
        want = declared(md)
        tool_a = {f"tool.a[{i}]" for i in (1, 2, 3)}
        commanded = {f"{n}[{i}]" for n in ("tool.deviation", "tool.r_command") for i in (1, 2, 3)}
        assert {o for o, d in want.items() if d} == tool_a | commanded
        for o in want:
            assert got[o] <= want[o], (o, got[o] - want[o])
        for o in tool_a:  # the acceleration sees the forces (some couplings are ~0)
            assert len(got[o]) >= 6, (o, got[o])
        if method == 1:  # the commanded tooltip moves with the commands
            for o in commanded:
                assert got[o] and got[o] <= set(commands), (o, got[o])
    finally:
        drv.free()


def test_milling_force_outputs_depend_directly_only_as_declared():
    md = read_model_description(str(MILLING))
    drv = Driver(fmu=MILLING, name="structure").init({"up_milling": True, "immersion": 0.5})
    try:
        # feed_direction away from 0, so that its probe step turns dr by 5e-4 rad
        drv.set_named({"a_p": 0.2e-3, "dr[1]": 1e-7, "feed_direction": 0.5})
        for k in range(31):  # into the cut, teeth engaged
            drv.fmu.doStep(k * 1e-5, 1e-5)
        got, want = probed(drv, md), declared(md)
        # No dependence that the XML does not declare (what a master's loop check needs);
        # the continuous outputs show every declared one. teeth_in_cut is a count: a
        # small change of an input moves it only when a slice enters or leaves the cut.
        for o in want:
            assert got[o] <= want[o], (o, got[o], want[o])
            if o != "teeth_in_cut":
                assert got[o] == want[o], (o, got[o], want[o])
        assert want["power"] == {"dr[1]", "dr[2]", "a_p", "f_z", "n", "feed_direction"}
    finally:
        drv.free()
