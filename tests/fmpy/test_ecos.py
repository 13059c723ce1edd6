"""Both FMUs in a third co-simulation engine, ecos (ecospy from PyPI; its native library
needs Debian's libtbb12, which .ci/setup --tests installs): every parameter kind set by
name and read back, and the paper's impulse through ecos against the same calls through
fmpy. ecos once warned "No variable named 'solver.method' of type int registered" and
ran radau (the choices were Enumerations then)."""
import ecospy

from pkmfmu import FMU, Driver, pulse, require_fmu

MILLING = FMU.with_name("MillingForce.fmu")
STEP, STOP = 1e-5, 0.02


def ecos_simulation(models, params):
    ss = ecospy.EcosSimulationStructure()
    for name, path in models.items():
        ss.add_model(name, str(path))
    sim = ecospy.EcosSimulation(structure=ss, step_size=STEP)
    for name, value in params.items():
        setter = {bool: sim.set_bool, int: sim.set_integer, float: sim.set_real,
                  str: sim.set_string}[type(value)]
        setter(name, value)
    sim.init()
    return sim


def test_every_parameter_kind_is_set_by_name_in_ecos():
    require_fmu()
    params = {
        "pkm::solver.method": 2,          # Integer choice code: linearized
        "pkm::modes": 2,                  # Integer
        "pkm::solver.rtol": 1e-7,         # Real
        "pkm::servo.enabled": True,       # Boolean
        "pkm::shape.in_plane_set": "pinned-pinned:1,pinned-pinned:2",  # String
        "mf::a_p": 2e-4,                  # Real
        "mf::up_milling": True,           # Boolean
    }
    sim = ecos_simulation({"pkm": FMU, "mf": MILLING}, params)
    try:
        getters = {bool: sim.get_bool, int: sim.get_integer, float: sim.get_real,
                   str: sim.get_string}
        for name, value in params.items():
            assert getters[type(value)](name) == value, name
        sim.step_until(1e-3)
        # ecos accumulates its time (t += h) and stops one step short of 1e-3.
        assert abs(sim.get_time() - 1e-3) <= 1.01 * STEP
        assert all(abs(sim.get_real(f"pkm::tool.dr[{k}]")) < 1e-3 for k in (1, 2, 3))
    finally:
        sim.terminate()
        sim.free()


def test_the_paper_impulse_through_ecos_agrees_with_fmpy():
    require_fmu()
    outputs = [f"tool.dr[{k}]" for k in (1, 2, 3)]
    sim = ecos_simulation({"pkm": FMU}, {"pkm::solver.method": 2})
    ecos_rows = []
    try:
        for k in range(round(STOP / STEP)):
            f = pulse(k * STEP)
            for i in range(3):
                sim.set_real(f"pkm::F_tool[{i + 1}]", f[i])
            sim.step()
            ecos_rows.append([sim.get_real(f"pkm::{n}") for n in outputs])
    finally:
        sim.terminate()
        sim.free()

    drv = Driver().init({"solver.method": 2})
    tool = [drv.vr[f"F_tool[{i}]"] for i in (1, 2, 3)]
    fmpy_rows = []
    try:
        for k in range(round(STOP / STEP)):
            drv.fmu.setReal(tool, list(pulse(k * STEP)))
            drv.fmu.doStep(k * STEP, STEP)
            fmpy_rows.append(drv.get(outputs))
    finally:
        drv.free()

    peak = max(abs(x) for row in fmpy_rows for x in row)
    assert peak > 1e-8
    err = max(abs(a - b) for ra, rb in zip(ecos_rows, fmpy_rows) for a, b in zip(ra, rb))
    # ecos accumulates its time (t += h), fmpy's driver steps from k h; the FMU takes
    # the step size h either way, so the responses are the same to the last bit.
    print(f"ecos against fmpy: {len(ecos_rows)} steps, largest difference {err:.2e} m, "
          f"peak {peak:.2e} m")
    assert err == 0.0
