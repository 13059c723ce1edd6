"""MillingCell.ssp (`pkm package-ssp`, MILLING.md Sec. 5): valid SSP 1.0 against the
standard's own XML schemas, the two FMUs inside, the six connections, connectors that
agree with the FMUs' model descriptions (read by fmpy, not by our packager), the cell's
parameter values, and that libcosim reads it as intended.
"""
import pathlib
import subprocess
import zipfile

import pytest
from fmpy import read_model_description
from lxml import etree

from cell import FMU_DIR, MACHINE_PARAMETERS, package_ssp, require_fmus
from pkmfmu import PKM, tmpdir

SCHEMA_DIR = pathlib.Path(__file__).resolve().parent / "ssp_schema"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
COMPONENTS = ("PkmFlex", "MillingForce")
EXPECTED_CONNECTIONS = (
    {("MillingForce", f"F_tool[{i}]", "PkmFlex", f"F_tool[{i}]") for i in (1, 2, 3)}
    | {("PkmFlex", f"tool.deviation[{i}]", "MillingForce", f"dr[{i}]") for i in (1, 2, 3)})


@pytest.fixture(scope="module")
def ssp():
    """MillingCell.ssp packaged from the built FMUs into a fresh directory."""
    return package_ssp(tmpdir())


@pytest.fixture(scope="module")
def ssd(ssp):
    with zipfile.ZipFile(ssp) as z:
        return etree.fromstring(z.read("SystemStructure.ssd"))


def ssd_schema():
    """The SSP 1.0 SSD schema with the SSV schema loaded beside it, so that the inline
    ssv:ParameterSet (open content, processContents="lax") is validated too."""
    wrapper = f"""<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema">
      <xs:import namespace="{NS['ssd']}"
                 schemaLocation="{(SCHEMA_DIR / 'SystemStructureDescription.xsd').as_uri()}"/>
      <xs:import namespace="{NS['ssv']}"
                 schemaLocation="{(SCHEMA_DIR / 'SystemStructureParameterValues.xsd').as_uri()}"/>
    </xs:schema>"""
    return etree.XMLSchema(etree.fromstring(wrapper.encode()))


def test_ssd_validates_against_the_ssp10_schema(ssd):
    schema = ssd_schema()
    assert schema.validate(ssd), schema.error_log
    # Each inline parameter set on its own against the SSV schema.
    ssv = etree.XMLSchema(etree.parse(str(SCHEMA_DIR / "SystemStructureParameterValues.xsd")))
    sets = ssd.findall(".//ssv:ParameterSet", NS)
    assert len(sets) == 2
    for s in sets:
        assert ssv.validate(etree.ElementTree(s)), ssv.error_log
    # The validation can fail: a connector kind outside SSP's list, a connection without
    # its end connector and a misspelt parameter type are refused.
    for xpath, change in [
        (".//ssd:Connector", lambda e: e.set("kind", "sensor")),
        (".//ssd:Connection", lambda e: e.attrib.pop("endConnector")),
        (".//ssv:Real", lambda e: e.set("value", "two")),
    ]:
        bad = etree.fromstring(etree.tostring(ssd))
        change(bad.find(xpath, NS))
        assert not schema.validate(bad), xpath


def test_package_holds_the_two_fmus(ssp, ssd):
    with zipfile.ZipFile(ssp) as z:
        names = z.namelist()
        assert names[0] == "SystemStructure.ssd"
        assert sorted(names) == sorted(["SystemStructure.ssd"]
                                       + [f"resources/{n}.fmu" for n in COMPONENTS])
        for n in COMPONENTS:
            assert z.read(f"resources/{n}.fmu") == (FMU_DIR / f"{n}.fmu").read_bytes()
    comps = ssd.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [c.get("name") for c in comps] == list(COMPONENTS)
    for c in comps:
        assert c.get("source") == f"resources/{c.get('name')}.fmu"
        assert c.get("type") == "application/x-fmu-sharedlibrary"
        md = read_model_description(str(FMU_DIR / f"{c.get('name')}.fmu"))
        assert md.coSimulation.modelIdentifier == c.get("name")
    assert ssd.get("version") == "1.0"


def test_connections_are_force_to_machine_and_deviation_to_force(ssd):
    conns = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
              c.get("endConnector"))
             for c in ssd.findall("ssd:System/ssd:Connections/ssd:Connection", NS)}
    assert conns == EXPECTED_CONNECTIONS
    assert len(ssd.findall(".//ssd:Connection", NS)) == 6


def test_connectors_agree_with_the_model_descriptions(ssd):
    units = {u.get("name"): u.find("ssc:BaseUnit", NS)
             for u in ssd.findall("ssd:Units/ssc:Unit", NS)}
    for comp in ssd.findall(".//ssd:Component", NS):
        md = read_model_description(str(FMU_DIR / f"{comp.get('name')}.fmu"))
        fmu_vars = {v.name: v for v in md.modelVariables}
        fmu_units = {u.name: u.baseUnit for u in md.unitDefinitions}
        for con in comp.findall("ssd:Connectors/ssd:Connector", NS):
            v = fmu_vars[con.get("name")]
            assert con.get("kind") == v.causality, v.name
            (ty,) = list(con)
            assert etree.QName(ty).localname == v.type, v.name
            assert ty.get("unit") == v.unit, v.name
            if v.unit is not None:
                # A Unit without BaseUnit in the FMU (fmpy: None) is dimensionless.
                base, fmu_base = units[v.unit], fmu_units[v.unit]
                for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                    assert int(base.get(k, "0")) == getattr(fmu_base, k, 0), (v.unit, k)
                for k, default in (("factor", 1.0), ("offset", 0.0)):
                    assert float(base.get(k, default)) == getattr(fmu_base, k, default)
    # libcosim refuses Enumeration connectors and parameter values.
    assert not ssd.findall(".//ssc:Enumeration", NS)
    assert not ssd.findall(".//ssv:Enumeration", NS)


def parameter_values(ssd, component):
    comp = ssd.find(f".//ssd:Component[@name='{component}']", NS)
    (pset,) = comp.findall(".//ssv:ParameterSet", NS)
    out = {}
    for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
        (v,) = list(p)
        out[p.get("name")] = (etree.QName(v).localname, v.get("value"))
    return out


def typed(kind, text):
    return {"Real": float, "Integer": int, "String": str,
            "Boolean": lambda s: s in ("true", "1")}[kind](text)


def test_parameter_values_are_the_default_cut(ssd):
    pkm = parameter_values(ssd, "PkmFlex")
    assert {k: typed(*v) for k, v in pkm.items()} == MACHINE_PARAMETERS
    assert pkm["solver.method"][0] == "Integer"
    mf = parameter_values(ssd, "MillingForce")
    md = read_model_description(str(FMU_DIR / "MillingForce.fmu"))
    for v in md.modelVariables:
        if v.causality == "parameter":
            kind, text = mf.pop(v.name)
            assert kind == v.type, v.name
            assert typed(kind, text) == typed(v.type, v.start if v.start is not None else ""), v.name
    # What remains are the inputs: n, f_z at their starts, a_p a positive depth.
    starts = {v.name: float(v.start) for v in md.modelVariables if v.name in ("n", "f_z")}
    assert {k: typed(*v) for k, v in mf.items() if k != "a_p"} == starts
    assert set(mf) == {"a_p", "n", "f_z"}
    assert 0 < typed(*mf["a_p"]) < 2e-3


def test_default_experiment_has_the_fixed_step(ssd):
    de = ssd.find("ssd:DefaultExperiment", NS)
    assert float(de.get("startTime")) == 0.0
    assert float(de.get("stopTime")) > 0.0
    algo = de.find("ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']"
                   "/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(algo.get("baseStepSize")) == 1e-5


def test_a_missing_fmu_is_named():
    require_fmus()
    d = pathlib.Path(tmpdir())
    (d / "PkmFlex.fmu").write_bytes((FMU_DIR / "PkmFlex.fmu").read_bytes())
    r = subprocess.run([str(PKM), "package-ssp", "--fmu-dir", str(d)], capture_output=True,
                       text=True)
    assert r.returncode != 0
    assert "MillingForce.fmu not found" in r.stderr, r.stderr
    assert not (d / "MillingCell.ssp").exists()


def test_libcosim_reads_the_ssp_as_written(ssp, ssd):
    """The OSP step annotation, both components, and every parameter value (read back
    from the FMUs through libcosim's observer after one step)."""
    import cell_libcosim
    cell_libcosim.quiet()
    ex = cell_libcosim.Execution(ssp)   # no step given: the SSD's baseStepSize
    ex.step()
    assert ex.ex.status().current_time == 10_000     # ns: 1e-5 s
    for comp in COMPONENTS:
        for name, (kind, text) in parameter_values(ssd, comp).items():
            idx, ref = ex.index[comp], ex.ref(comp, name)
            if kind == "Real":
                got = ex.observer.last_real_values(idx, [ref])[0]
            elif kind == "Integer":
                got = ex.observer.last_integer_values(idx, [ref])[0]
            elif kind == "Boolean":
                got = ex.observer.last_boolean_values(idx, [ref])[0]
            else:
                got = ex.observer.last_string_values(idx, [ref])[0].decode()
            assert got == typed(kind, text), f"{comp}.{name}"
