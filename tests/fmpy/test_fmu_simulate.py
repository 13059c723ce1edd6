"""fmpy.simulate_fmu runs the default experiment; the paper's impulse as an fmpy input
signal gives the tooltip response of `pkm simulate`; communication step sizes converge;
input derivatives bring a coarse-step ramp response close to a fine-step reference."""
import numpy as np
import pytest
import fmpy

from pkmfmu import (TOOL_DR, TOOL_R, Driver, grid, impulse_signal, pkm, pulse, read_csv,
                    require_fmu, run_points, tmpdir)


def test_default_experiment_runs_and_stays_at_rest():
    r = fmpy.simulate_fmu(str(require_fmu()), output=TOOL_DR + ["energy.total"])
    assert r["time"][-1] == 0.05
    # No input: the machine starts in its static equilibrium and stays there.
    for name in TOOL_DR:
        assert np.ptp(r[name]) < 1e-12, (name, np.ptp(r[name]))
    assert np.ptp(r["energy.total"]) < 1e-9


def test_impulse_through_fmpy_matches_pkm_simulate():
    out = tmpdir()
    # Defaults: impulse (1,1,10) N at 10 ms, 1e-5 to 0.05 s; the FMU's default method.
    pkm("simulate", "--method", "auto", "--out", out)
    ref = read_csv(f"{out}/case1.csv")
    r = fmpy.simulate_fmu(str(require_fmu()), input=impulse_signal(), output_interval=1e-5,
                          output=TOOL_DR + TOOL_R)
    assert len(r) == len(ref) == 5001
    assert np.max(np.abs(r["time"] - ref["time_s"])) < 1e-12
    worst = 0.0
    for k, axis in enumerate("xyz"):
        worst = max(worst, np.max(np.abs(r[TOOL_DR[k]] - ref[f"tool_dr_{axis}"])),
                    np.max(np.abs(r[TOOL_R[k]] - ref[f"tool_r_{axis}"])))
    print(f"max |fmpy - pkm simulate| of tool.r, tool.dr: {worst:.3e} m")
    assert worst <= 1e-9
    # The pulse really excites the links (about 0.26 um peak to peak in x).
    assert np.ptp(r[TOOL_DR[0]]) > 1e-7


METHODS = pytest.mark.parametrize("method", [1, 2, 3], ids=["radau", "linearized", "auto"])


@METHODS
def test_communication_step_sizes_converge(method):
    stop = 0.03
    runs = {}
    for label, points in [("1e-5", grid(stop, 1e-5)), ("1e-4", grid(stop, 1e-4))]:
        drv = Driver().init({"solver.method": method})
        runs[label] = (np.array(points), run_points(drv, points, pulse, TOOL_DR))
        drv.free()
    # Mixed: in every 1e-4 block steps of 1e-5, 2e-5, 3e-5 and 4e-5, so that every
    # multiple of 1e-4 (and the pulse edges) are communication points.
    mixed = [0.0]
    for k in range(int(round(stop / 1e-4))):
        mixed += [k * 1e-4 + off for off in (1e-5, 3e-5, 6e-5)] + [(k + 1) * 1e-4]
    drv = Driver().init({"solver.method": method})
    runs["mixed"] = (np.array(mixed), run_points(drv, mixed, pulse, TOOL_DR))
    drv.free()
    t_fine, fine = runs["1e-5"]
    common = np.arange(0, stop + 1e-12, 1e-4)
    def at(tt, yy):
        idx = [int(np.argmin(np.abs(tt - c))) for c in common]
        assert np.max(np.abs(tt[idx] - common)) < 1e-12
        return yy[idx]
    ref = at(t_fine, fine)
    amplitude = np.max(np.ptp(ref, axis=0))
    for label in ("1e-4", "mixed"):
        d = np.max(np.abs(at(*runs[label]) - ref))
        print(f"step {label} vs 1e-5: max |d tool.dr| = {d:.3e} m "
              f"({d / amplitude:.2e} of the peak-to-peak {amplitude:.3e} m)")
        # Integrator tolerance rtol = 1e-6 (atol 1e-10 on the integration variables).
        assert d < 1e-5 * amplitude


@METHODS
def test_input_derivatives_follow_a_ramp(method):
    stop, coarse = 0.02, 1e-3
    slope = np.array([50.0, 50.0, 500.0])  # N/s: F_tool reaches (1, 1, 10) N at 20 ms
    ramp = lambda t: tuple(slope * t)
    drv = Driver().init({"solver.method": method})
    ref = run_points(drv, grid(stop, 1e-5), ramp, TOOL_DR)[::100]
    drv.free()
    errors = {}
    for label, deriv in [("without", None), ("with", lambda t: tuple(slope))]:
        drv = Driver().init({"solver.method": method})
        y = run_points(drv, grid(stop, coarse), ramp, TOOL_DR, derivative=deriv)
        drv.free()
        errors[label] = np.max(np.abs(y - ref))
    print("ramped F_tool, h = 1e-3 against h = 1e-5 (zero-order hold): "
          f"max error without derivatives {errors['without']:.3e} m, "
          f"with derivatives {errors['with']:.3e} m")
    assert errors["with"] < 0.2 * errors["without"]


def test_linearized_indicator_warns_through_the_logger():
    """Outside its range (a 200 N slider force moves the machine) the linearized
    method's indicator logs a warning in logStatusWarning that names radau; the paper's
    impulse logs none."""
    drv = Driver().init({"solver.method": 2})
    vr = drv.vr["F_d[1]"]
    drv.fmu.setReal([vr], [200.0])
    for t in grid(0.03, 1e-4)[:-1]:
        drv.fmu.doStep(t, 1e-4)
    warnings = [m for (s, c, m) in drv.messages if c == "logStatusWarning"]
    drv.free()
    print(f"{len(warnings)} warnings; first: {warnings[0] if warnings else None}")
    assert warnings and all("radau" in w for w in warnings)
    quiet = Driver().init({"solver.method": 2})
    run_points(quiet, grid(0.03, 1e-4), pulse, TOOL_DR)
    assert not [m for (s, c, m) in quiet.messages if c == "logStatusWarning"]
    quiet.free()
