"""fmpy validate reports nothing; fmpy info lists the variables of FMU.md."""
import pathlib
import subprocess
import sys

from fmpy import read_model_description
from fmpy.validation import validate_fmu

from pkmfmu import require_fmu

FMU_MD_INPUTS = ["F_theta", "F_d", "F_tool"]
FMU_MD_OUTPUTS = ["tool.r", "tool.dr", "tool.v", "tool.a", "theta", "d", "theta_dot", "d_dot",
                  "phi", "platform.r", "platform.angles"]
FMU_MD_SCALARS = ["energy.total", "energy.kinetic", "energy.potential"]
FMU_MD_PARAMETERS = [
    "link.D_outer", "link.D_inner", "link.L", "link.E", "link.rho", "base.R", "platform.R",
    "platform.thickness", "tool.L", "mass.carriage", "mass.slider", "mass.column",
    "mass.platform", "modes", "shape.out_of_plane", "shape.in_plane", "shape.out_of_plane_set",
    "shape.in_plane_set", "shape.tip_inertia", "shape.J_in", "shape.J_out", "damping.zeta",
    "gravity", "servo.enabled", "servo.Kp_theta", "servo.Kd_theta", "servo.Kp_d",
    "servo.Kd_d", "init.static_equilibrium", "solver.rtol", "solver.atol", "solver.max_step",
    "solver.method"]


def test_fmpy_validate_reports_nothing():
    assert validate_fmu(str(require_fmu())) == []
    out = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(require_fmu())],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "No problems found" in out.stdout


def test_fmpy_info_lists_the_variables_of_fmu_md():
    out = subprocess.run([sys.executable, "-m", "fmpy.cli", "info", str(require_fmu())],
                         capture_output=True, text=True, check=True).stdout
    assert "Co-Simulation" in out and "PkmFlex" in out
    for base in FMU_MD_INPUTS + FMU_MD_OUTPUTS:
        for i in (1, 2, 3):
            assert f"{base}[{i}]" in out, base
    for name in FMU_MD_SCALARS:
        assert name in out

    md = read_model_description(str(require_fmu()))
    by = {v.name: v for v in md.modelVariables}
    for base in FMU_MD_INPUTS:
        for i in (1, 2, 3):
            v = by[f"{base}[{i}]"]
            assert (v.causality, v.variability, v.unit, float(v.start)) == \
                ("input", "continuous", "N", 0.0)
    for name in FMU_MD_PARAMETERS + [f"q0.theta[{i}]" for i in (1, 2, 3)] + \
            [f"q0.d[{i}]" for i in (1, 2, 3)] + [f"platform.joint_angle[{i}]" for i in (1, 2, 3)]:
        assert by[name].causality == "parameter", name
    assert by["q0.theta[1]"].unit == "rad" and by["q0.theta[1]"].displayUnit == "deg"
    assert by["theta[1]"].displayUnit == "deg" and by["phi[2]"].displayUnit == "deg"
    assert by["modes"].type == "Integer" and by["modes"].start == "2"
    for name in ["mass_ratio"] + [f"link.f_in[{k}]" for k in range(1, 7)] + \
            [f"link.f_out[{k}]" for k in range(1, 7)]:
        assert by[name].causality == "calculatedParameter", name
    # The choices are Integer codes (libcosim ignores Enumeration variables); their
    # descriptions list the meaning of each value.
    choices = {
        "shape.out_of_plane": ["recommended", "fixed_free", "fixed_pinned", "fixed_fixed",
                               "fixed_mass"],
        "shape.in_plane": ["recommended", "pinned_free", "pinned_pinned", "pinned_fixed",
                           "pinned_mass"],
        "solver.method": ["radau", "linearized", "auto"],
        "shape.tip_inertia": ["zero", "platform", "explicit"],
    }
    # Defaults: the first item, but auto for the solver method.
    starts = {"solver.method": "3"}
    for name, items in choices.items():
        v = by[name]
        assert v.type == "Integer" and v.start == starts.get(name, "1"), name
        assert (v.min, v.max) == ("1", str(len(items))), name
        for k, item in enumerate(items, start=1):
            assert f"{k} = {item}" in v.description, (name, item)
    assert not [v.name for v in md.modelVariables if v.type == "Enumeration"]
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate
    assert cs.canSerializeFMUstate and cs.canInterpolateInputs
    assert cs.canNotUseMemoryManagementFunctions and not cs.canBeInstantiatedOnlyOncePerProcess
    assert not cs.needsExecutionTool
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize), float(de.tolerance)) \
        == (0.0, 0.05, 1e-5, 1e-6)
    assert [c.name for c in md.logCategories] == ["logEvents", "logStatusWarning", "logStatusError",
                                              "logAll"]


def test_archive_layout_documentation_and_self_contained_binary():
    import html
    import re
    import zipfile

    from pkmfmu import ROOT, tmpdir

    with zipfile.ZipFile(require_fmu()) as z:
        names = z.namelist()
        assert {"modelDescription.xml", "binaries/linux64/PkmFlex.so",
                "documentation/index.html", "documentation/tooltip.png"} <= set(names)
        assert z.read("modelDescription.xml") == (ROOT / "modelDescription.xml").read_bytes()
        doc = html.unescape(z.read("documentation/index.html").decode())
        md = read_model_description(str(require_fmu()))
        for v in md.modelVariables:
            assert f"<code>{v.name}</code>" in doc, v.name
        assert '<img src="tooltip.png"' in doc
        assert z.read("documentation/tooltip.png")[:8] == b"\x89PNG\r\n\x1a\n"
        so = pathlib.Path(tmpdir()) / "PkmFlex.so"
        so.write_bytes(z.read("binaries/linux64/PkmFlex.so"))
    libs = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout
    needed = [line.split()[0] for line in libs.strip().splitlines()]
    print("ldd PkmFlex.so:", needed)
    for lib in needed:
        assert re.match(r"(linux-vdso\.so|libc\.so|libm\.so|libpthread\.so|libdl\.so"
                        r"|/lib64/ld-linux)", lib), lib
