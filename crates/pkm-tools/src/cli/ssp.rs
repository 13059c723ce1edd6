//! `pkm package-ssp`: the milling cell of MILLING.md Sec. 5 as an SSP 1.0 package,
//! `MillingCell.ssp`: a zip with `SystemStructure.ssd` at its root and the two FMUs
//! (`resources/PkmFlex.fmu`, `resources/MillingForce.fmu`) beside it.
//!
//! The system: `MillingForce.F_tool[i] → PkmFlex.F_tool[i]` (the cutting force on the
//! tool) and `PkmFlex.tool.deviation[i] → MillingForce.dr[i]` (the total tooltip
//! deviation that enters the regenerative chip thickness, MILLING.md Sec. 2), i = 1..3,
//! with the parameter values of the default cut as inline SSV parameter sets
//! (ParameterBindings; SSP 1.0 lets them set the start value of any variable with
//! variability ≠ constant, so the unconnected inputs `a_p`, `n`, `f_z` are set there
//! too, and libcosim applies them in initialization mode). Every connector carries the
//! type, kind (= causality) and unit that the FMU's own `modelDescription.xml` declares,
//! read from the FMU at packaging time; the units are copied from its UnitDefinitions.
//!
//! libcosim reads the SSD with fixed element prefixes (`ssd:`, `ssc:`, `ssv:`, `osp:`),
//! refuses Enumeration connectors and parameter values (hence Integer `solver.method`),
//! and takes its fixed step from the OSP annotation of the DefaultExperiment
//! (`osp:FixedStepAlgorithm baseStepSize`): this file is written to that dialect, which
//! is plain SSP 1.0 (annotations are open content).

use super::args::Args;
use fmi_export::instance::Value;
use pkm_core::error::{Error, Result};
use std::fmt::Write as _;
use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};

/// Name of the system and of the package (`MillingCell.ssp`).
pub const SYSTEM_NAME: &str = "MillingCell";

/// The machine FMU (component name = modelIdentifier = file stem).
pub const MACHINE: &str = "PkmFlex";

/// The cutting-force FMU.
pub const PROCESS: &str = "MillingForce";

/// Default axial depth of cut a_p (m) written as the start value of `MillingForce.a_p`:
/// a depth below the stability limit of the default machine and tool at 30,000 rpm
/// (the cell test `test_default_cut_is_stable` checks that its vibration decays).
pub const DEFAULT_DEPTH: f64 = 1.0e-4;

/// Default stop time (s) of the DefaultExperiment: long enough for the servo modes
/// (≈ 35 Hz, ζ ≈ 0.7) and the link modes (ζ = 0.02) to settle into the periodic cut.
pub const DEFAULT_STOP: f64 = 0.1;

/// Default communication step (s): the FMUs' own DefaultExperiment step, 1/100 of the
/// tooth-passing period at the default 30,000 rpm with 2 teeth.
pub const DEFAULT_STEP: f64 = 1.0e-5;

/// Modal damping ratio of the links in the cell (MILLING.md Sec. 5 [choice]).
pub const CELL_DAMPING_ZETA: f64 = 0.02;

/// `solver.method` of the cell: 2 = linearized (the fast path for vibration about a
/// fixed configuration; FMU.md).
pub const CELL_SOLVER_METHOD: i32 = 2;

/// Type of an FMI 2.0 scalar variable (the element inside `<ScalarVariable>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarType {
    /// `<Real>`.
    Real,
    /// `<Integer>`.
    Integer,
    /// `<Boolean>`.
    Boolean,
    /// `<String>`.
    String,
    /// `<Enumeration>`.
    Enumeration,
}

impl ScalarType {
    fn from_tag(tag: &str) -> Option<ScalarType> {
        Some(match tag {
            "Real" => ScalarType::Real,
            "Integer" => ScalarType::Integer,
            "Boolean" => ScalarType::Boolean,
            "String" => ScalarType::String,
            "Enumeration" => ScalarType::Enumeration,
            _ => return None,
        })
    }

    /// The element name (also the SSC/SSV type element name).
    pub fn name(self) -> &'static str {
        match self {
            ScalarType::Real => "Real",
            ScalarType::Integer => "Integer",
            ScalarType::Boolean => "Boolean",
            ScalarType::String => "String",
            ScalarType::Enumeration => "Enumeration",
        }
    }
}

/// One `<ScalarVariable>` of a model description, as the XML states it.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalarVariable {
    /// `name`.
    pub name: String,
    /// `causality` (FMI 2.0 default "local").
    pub causality: String,
    /// `variability` (FMI 2.0 default "continuous").
    pub variability: String,
    /// The type element.
    pub ty: ScalarType,
    /// `unit` of a Real (or of its declared type is not resolved: only the attribute).
    pub unit: Option<String>,
    /// `start`, as written.
    pub start: Option<String>,
}

/// A `<Unit>` of the UnitDefinitions: its name and the attributes of its `<BaseUnit>`
/// (kg, m, s, A, K, mol, cd, rad, factor, offset: the same names in FMI 2.0 and SSC).
#[derive(Debug, Clone, PartialEq)]
pub struct UnitDefinition {
    /// `name`.
    pub name: String,
    /// BaseUnit attributes as written, in document order.
    pub base_unit: Vec<(String, String)>,
}

/// What the SSD needs from an FMU's `modelDescription.xml`.
#[derive(Debug, Clone, PartialEq)]
pub struct FmuInterface {
    /// `modelIdentifier` of `<CoSimulation>`.
    pub model_identifier: String,
    /// `guid`.
    pub guid: String,
    /// The variables in document order.
    pub variables: Vec<ScalarVariable>,
    /// The UnitDefinitions.
    pub units: Vec<UnitDefinition>,
}

/// One tag of an XML document.
struct Tag {
    name: String,
    attrs: Vec<(String, String)>,
    /// `</name>`.
    end: bool,
    /// `<name/>`.
    empty: bool,
}

/// Resolves the five predefined entities and character references.
fn unescape(s: &str) -> std::result::Result<String, String> {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find('&') {
        out += &rest[..i];
        let j = rest[i..]
            .find(';')
            .ok_or_else(|| format!("unterminated entity in '{s}'"))?;
        let ent = &rest[i + 1..i + j];
        let c = match ent {
            "lt" => '<',
            "gt" => '>',
            "amp" => '&',
            "quot" => '"',
            "apos" => '\'',
            _ => {
                let code = if let Some(h) = ent.strip_prefix("#x") {
                    u32::from_str_radix(h, 16).ok()
                } else if let Some(d) = ent.strip_prefix('#') {
                    d.parse().ok()
                } else {
                    None
                };
                code.and_then(char::from_u32)
                    .ok_or_else(|| format!("unknown entity '&{ent};'"))?
            }
        };
        out.push(c);
        rest = &rest[i + j + 1..];
    }
    out += rest;
    Ok(out)
}

/// Escapes text for an XML attribute value.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// What [`tags`] skips, (opening, closing): comments, processing instructions, CDATA
/// sections, then the DOCTYPE (`<!`, last).
const SKIPPED: [(&str, &str); 4] = [
    ("<!--", "-->"),
    ("<?", "?>"),
    ("<![CDATA[", "]]>"),
    ("<!", ">"),
];

/// The tags of `xml` in document order (comments, processing instructions, the DOCTYPE
/// and CDATA sections skipped; text content ignored: a model description keeps
/// everything in attributes).
fn tags(xml: &str) -> std::result::Result<Vec<Tag>, String> {
    let mut out = Vec::new();
    let mut pos = 0;
    let b = xml.as_bytes();
    while let Some(off) = xml[pos..].find('<') {
        let start = pos + off;
        let rest = &xml[start..];
        let skip_to = |close: &str| {
            rest.find(close)
                .map(|e| start + e + close.len())
                .ok_or_else(|| format!("unterminated '{}' at byte {start}", &rest[..2]))
        };
        if let Some((_, close)) = SKIPPED.iter().find(|(open, _)| rest.starts_with(open)) {
            pos = skip_to(close)?;
            continue;
        }
        // A tag: scan to the '>' outside quotes.
        let mut i = start + 1;
        let mut quote = None;
        while i < b.len() {
            match (quote, b[i]) {
                (None, b'"') | (None, b'\'') => quote = Some(b[i]),
                (Some(q), c) if c == q => quote = None,
                (None, b'>') => break,
                _ => {}
            }
            i += 1;
        }
        if i >= b.len() {
            return Err(format!("unterminated tag at byte {start}"));
        }
        let inner = &xml[start + 1..i];
        pos = i + 1;
        if let Some(name) = inner.strip_prefix('/') {
            out.push(Tag {
                name: name.trim().to_string(),
                attrs: Vec::new(),
                end: true,
                empty: false,
            });
            continue;
        }
        let (inner, empty) = match inner.strip_suffix('/') {
            Some(s) => (s, true),
            None => (inner, false),
        };
        let name_end = inner
            .find(|c: char| c.is_whitespace())
            .unwrap_or(inner.len());
        let name = inner[..name_end].to_string();
        let mut attrs = Vec::new();
        let mut a = inner[name_end..].trim_start();
        while !a.is_empty() {
            let eq = a
                .find('=')
                .ok_or_else(|| format!("attribute without value in <{name}>"))?;
            let key = a[..eq].trim().to_string();
            let v = a[eq + 1..].trim_start();
            let q = v
                .chars()
                .next()
                .filter(|c| *c == '"' || *c == '\'')
                .ok_or_else(|| format!("unquoted attribute {key} in <{name}>"))?;
            let close = v[1..]
                .find(q)
                .ok_or_else(|| format!("unterminated attribute {key} in <{name}>"))?;
            attrs.push((key, unescape(&v[1..1 + close])?));
            a = v[close + 2..].trim_start();
        }
        out.push(Tag {
            name,
            attrs,
            end: false,
            empty,
        });
    }
    Ok(out)
}

fn attr<'a>(t: &'a Tag, key: &str) -> Option<&'a str> {
    t.attrs
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

impl FmuInterface {
    /// Reads the variables, units, GUID and co-simulation modelIdentifier of an FMI 2.0
    /// `modelDescription.xml`.
    pub fn parse(xml: &str) -> std::result::Result<FmuInterface, String> {
        let mut stack: Vec<String> = Vec::new();
        let mut fmu = FmuInterface {
            model_identifier: String::new(),
            guid: String::new(),
            variables: Vec::new(),
            units: Vec::new(),
        };
        let mut var: Option<(ScalarVariable, bool)> = None;
        for t in tags(xml)? {
            if t.end {
                if stack.pop().as_deref() != Some(t.name.as_str()) {
                    return Err(format!("unbalanced </{}>", t.name));
                }
                if t.name == "ScalarVariable" {
                    let (v, typed) = var.take().ok_or("</ScalarVariable> without start")?;
                    if !typed {
                        return Err(format!("variable {} has no type element", v.name));
                    }
                    fmu.variables.push(v);
                }
                continue;
            }
            let parent = stack.last().map(String::as_str);
            match (parent, t.name.as_str()) {
                (None, "fmiModelDescription") => {
                    if attr(&t, "fmiVersion") != Some("2.0") {
                        return Err(format!(
                            "fmiVersion {:?} is not 2.0",
                            attr(&t, "fmiVersion")
                        ));
                    }
                    fmu.guid = attr(&t, "guid").unwrap_or_default().to_string();
                }
                (None, other) => return Err(format!("root element <{other}>")),
                (Some("fmiModelDescription"), "CoSimulation") => {
                    fmu.model_identifier = attr(&t, "modelIdentifier")
                        .ok_or("<CoSimulation> without modelIdentifier")?
                        .to_string();
                }
                (Some("UnitDefinitions"), "Unit") => fmu.units.push(UnitDefinition {
                    name: attr(&t, "name").ok_or("<Unit> without name")?.to_string(),
                    base_unit: Vec::new(),
                }),
                (Some("Unit"), "BaseUnit") => {
                    if let Some(u) = fmu.units.last_mut() {
                        u.base_unit = t.attrs.clone();
                    }
                }
                (Some("ModelVariables"), "ScalarVariable") => {
                    let name = attr(&t, "name").ok_or("<ScalarVariable> without name")?;
                    let v = ScalarVariable {
                        name: name.to_string(),
                        causality: attr(&t, "causality").unwrap_or("local").to_string(),
                        variability: attr(&t, "variability").unwrap_or("continuous").to_string(),
                        ty: ScalarType::Real,
                        unit: None,
                        start: None,
                    };
                    if t.empty {
                        return Err(format!("variable {name} has no type element"));
                    }
                    var = Some((v, false));
                }
                (Some("ScalarVariable"), tag) => {
                    if let (Some(ty), Some((v, typed))) = (ScalarType::from_tag(tag), &mut var) {
                        if *typed {
                            return Err(format!("variable {} has two type elements", v.name));
                        }
                        v.ty = ty;
                        v.unit = attr(&t, "unit").map(str::to_string);
                        v.start = attr(&t, "start").map(str::to_string);
                        *typed = true;
                    }
                }
                _ => {}
            }
            if !t.empty {
                stack.push(t.name);
            }
        }
        if !stack.is_empty() {
            return Err(format!("unclosed <{}>", stack.join("> <")));
        }
        if fmu.model_identifier.is_empty() {
            return Err("no <CoSimulation> element: not a co-simulation FMU".into());
        }
        Ok(fmu)
    }

    /// Reads `modelDescription.xml` from the FMU (a zip) at `path`.
    pub fn from_fmu(path: &Path) -> Result<FmuInterface> {
        let file = std::fs::File::open(path)
            .map_err(|e| Error::Io(format!("cannot read the FMU {}: {e}", path.display())))?;
        let mut zip = zip::ZipArchive::new(file)
            .map_err(|e| Error::Io(format!("{} is not a zip file: {e}", path.display())))?;
        let mut xml = String::new();
        zip.by_name("modelDescription.xml")
            .map_err(|e| Error::Io(format!("{}: no modelDescription.xml: {e}", path.display())))?
            .read_to_string(&mut xml)
            .map_err(|e| Error::Io(format!("{}: modelDescription.xml: {e}", path.display())))?;
        FmuInterface::parse(&xml)
            .map_err(|e| Error::Io(format!("{}: modelDescription.xml: {e}", path.display())))
    }

    /// The variable called `name`.
    pub fn variable(&self, name: &str) -> Option<&ScalarVariable> {
        self.variables.iter().find(|v| v.name == name)
    }
}

/// The start value of `v` as its type's value (None without a start).
fn start_value(v: &ScalarVariable) -> std::result::Result<Option<Value>, String> {
    let Some(s) = v.start.as_deref() else {
        return Ok(None);
    };
    let bad = || format!("start '{s}' of {} is not a {}", v.name, v.ty.name());
    Ok(Some(match v.ty {
        ScalarType::Real => Value::Real(s.trim().parse().map_err(|_| bad())?),
        ScalarType::Integer => Value::Integer(s.trim().parse().map_err(|_| bad())?),
        ScalarType::Boolean => Value::Boolean(match s.trim() {
            "true" | "1" => true,
            "false" | "0" => false,
            _ => return Err(bad()),
        }),
        ScalarType::String => Value::String(s.to_string()),
        ScalarType::Enumeration => return Err(enumeration_refused(&v.name)),
    }))
}

/// The variable type that holds `value`.
fn value_type(value: &Value) -> ScalarType {
    match value {
        Value::Real(_) => ScalarType::Real,
        Value::Integer(_) => ScalarType::Integer,
        Value::Boolean(_) => ScalarType::Boolean,
        Value::String(_) => ScalarType::String,
    }
}

/// The SSV element of a parameter value, e.g. `<ssv:Real value="0.02"/>` (reals in the
/// shortest text that reads back to the same f64).
fn ssv_element(value: &Value) -> String {
    let text = match value {
        Value::Real(x) => format!("{x:?}"),
        Value::Integer(i) => i.to_string(),
        Value::Boolean(b) => b.to_string(),
        Value::String(s) => esc(s),
    };
    format!("<ssv:{} value=\"{text}\"/>", value_type(value).name())
}

fn enumeration_refused(name: &str) -> String {
    format!(
        "{name} is an Enumeration: libcosim ignores Enumeration variables, so the cell \
         needs it as an Integer (rebuild the FMU)"
    )
}

/// The cut the package is parametrised with.
#[derive(Debug, Clone, PartialEq)]
pub struct Cut {
    /// Axial depth of cut a_p (m): start value of `MillingForce.a_p`.
    pub depth: f64,
    /// Spindle speed (rpm): start value of `MillingForce.n`; None keeps the FMU's start.
    pub speed: Option<f64>,
    /// DefaultExperiment stop time (s).
    pub stop: f64,
    /// Fixed communication step of the OSP annotation (s).
    pub step: f64,
}

impl Default for Cut {
    fn default() -> Self {
        Cut {
            depth: DEFAULT_DEPTH,
            speed: None,
            stop: DEFAULT_STOP,
            step: DEFAULT_STEP,
        }
    }
}

/// The connections of MILLING.md Sec. 5 as (start element, start connector, end element,
/// end connector): the force on the tool into the machine, the tooltip deviation into
/// the chip thickness.
pub fn connections() -> Vec<(&'static str, String, &'static str, String)> {
    let mut c = Vec::new();
    for i in 1..=3 {
        c.push((
            PROCESS,
            format!("F_tool[{i}]"),
            MACHINE,
            format!("F_tool[{i}]"),
        ));
    }
    for i in 1..=3 {
        c.push((
            MACHINE,
            format!("tool.deviation[{i}]"),
            PROCESS,
            format!("dr[{i}]"),
        ));
    }
    c
}

/// One component of the system: its connectors (variables of the FMU) and the values
/// of its parameter set, checked against the FMU.
struct Component<'a> {
    name: &'static str,
    fmu: &'a FmuInterface,
    connectors: Vec<&'a ScalarVariable>,
    values: Vec<(&'a ScalarVariable, Value)>,
}

impl<'a> Component<'a> {
    fn new(name: &'static str, fmu: &'a FmuInterface) -> Result<Self> {
        if fmu.model_identifier != name {
            return Err(Error::Io(format!(
                "{name}.fmu has modelIdentifier '{}', expected '{name}'",
                fmu.model_identifier
            )));
        }
        Ok(Component {
            name,
            fmu,
            connectors: Vec::new(),
            values: Vec::new(),
        })
    }

    fn var(&self, name: &str) -> Result<&'a ScalarVariable> {
        self.fmu.variable(name).ok_or_else(|| {
            Error::Io(format!(
                "{}.fmu has no variable '{name}' (the milling cell needs it: rebuild the FMU)",
                self.name
            ))
        })
    }

    /// Adds the connector `name`, which must have `causality` and be a Real if `real`.
    fn connector(&mut self, name: &str, causality: &[&str], real: bool) -> Result<()> {
        let v = self.var(name)?;
        if !causality.contains(&v.causality.as_str()) {
            return Err(Error::Io(format!(
                "{}.fmu: {name} has causality {}, the cell needs {}",
                self.name,
                v.causality,
                causality.join(" or ")
            )));
        }
        if real && v.ty != ScalarType::Real {
            return Err(Error::Io(format!(
                "{}.fmu: {name} is {}, the cell connects it as Real",
                self.name,
                v.ty.name()
            )));
        }
        if v.ty == ScalarType::Enumeration {
            return Err(Error::Io(format!(
                "{}.fmu: {}",
                self.name,
                enumeration_refused(name)
            )));
        }
        if !self.connectors.iter().any(|c| c.name == name) {
            self.connectors.push(v);
        }
        Ok(())
    }

    /// Sets `name` (a parameter or an input) to `value` (converted to its type).
    fn set(&mut self, name: &str, value: Value) -> Result<()> {
        self.connector(name, &["parameter", "input"], false)?;
        let v = self.var(name)?;
        if v.variability == "constant" {
            return Err(Error::Io(format!(
                "{}.fmu: {name} is a constant and cannot be set",
                self.name
            )));
        }
        if value_type(&value) != v.ty {
            return Err(Error::Io(format!(
                "{}.fmu: {name} is {}, not {}",
                self.name,
                v.ty.name(),
                value_type(&value).name()
            )));
        }
        self.values.retain(|(w, _)| w.name != name);
        self.values.push((v, value));
        Ok(())
    }

    fn ssd(&self, out: &mut String) {
        let _ = writeln!(
            out,
            "      <ssd:Component name=\"{n}\" type=\"application/x-fmu-sharedlibrary\" \
             source=\"resources/{n}.fmu\" implementation=\"CoSimulation\">\n        <ssd:Connectors>",
            n = self.name
        );
        for v in &self.connectors {
            let ty = match (v.ty, &v.unit) {
                (ScalarType::Real, Some(u)) => format!("<ssc:Real unit=\"{}\"/>", esc(u)),
                (t, _) => format!("<ssc:{}/>", t.name()),
            };
            let _ = writeln!(
                out,
                "          <ssd:Connector name=\"{}\" kind=\"{}\">{ty}</ssd:Connector>",
                esc(&v.name),
                v.causality
            );
        }
        out.push_str("        </ssd:Connectors>\n");
        if !self.values.is_empty() {
            let _ = writeln!(
                out,
                "        <ssd:ParameterBindings>\n          <ssd:ParameterBinding type=\"application/x-ssp-parameter-set\">\n            <ssd:ParameterValues>\n              <ssv:ParameterSet version=\"1.0\" name=\"{}\">\n                <ssv:Parameters>",
                self.name
            );
            for (v, value) in &self.values {
                let _ = writeln!(
                    out,
                    "                  <ssv:Parameter name=\"{}\">{}</ssv:Parameter>",
                    esc(&v.name),
                    ssv_element(value)
                );
            }
            out.push_str(
                "                </ssv:Parameters>\n              </ssv:ParameterSet>\n            </ssd:ParameterValues>\n          </ssd:ParameterBinding>\n        </ssd:ParameterBindings>\n",
            );
        }
        out.push_str("      </ssd:Component>\n");
    }
}

/// `SystemStructure.ssd` of the milling cell for the two FMU interfaces and the cut.
///
/// PkmFlex: connectors `F_tool[1..3]`, `tool.deviation[1..3]`, and the parameters
/// `damping.zeta` = 0.02, `solver.method` = 2 (linearized). MillingForce: every input,
/// output and parameter, the parameters at the FMU's own defaults written out, the
/// inputs `a_p` = `cut.depth`, `n` = `cut.speed` (or its start), `f_z` at its start.
pub fn system_structure(
    machine: &FmuInterface,
    process: &FmuInterface,
    cut: &Cut,
) -> Result<String> {
    pkm_core::error::require_non_negative("--depth", cut.depth)?;
    pkm_core::error::require_positive("--stop", cut.stop)?;
    pkm_core::error::require_positive("--step", cut.step)?;
    if let Some(n) = cut.speed {
        pkm_core::error::require_positive("--speed", n)?;
    }
    let mut pkm = Component::new(MACHINE, machine)?;
    let mut mf = Component::new(PROCESS, process)?;
    for (from, fc, to, tc) in connections() {
        for (el, name, causality) in [(from, &fc, "output"), (to, &tc, "input")] {
            let c = if el == MACHINE { &mut pkm } else { &mut mf };
            c.connector(name, &[causality], true)?;
        }
    }
    pkm.set("damping.zeta", Value::Real(CELL_DAMPING_ZETA))?;
    pkm.set("solver.method", Value::Integer(CELL_SOLVER_METHOD))?;
    for v in &process.variables {
        match v.causality.as_str() {
            "parameter" => {
                let value = start_value(v)
                    .map_err(|e| Error::Io(format!("{PROCESS}.fmu: {e}")))?
                    .ok_or_else(|| {
                        Error::Io(format!("{PROCESS}.fmu: parameter {} has no start", v.name))
                    })?;
                mf.set(&v.name, value)?;
            }
            "input" | "output" => {
                let causality = [v.causality.as_str()];
                mf.connector(&v.name, &causality, false)?;
            }
            _ => {}
        }
    }
    mf.set("a_p", Value::Real(cut.depth))?;
    let n = mf.var("n")?;
    match cut.speed {
        Some(speed) => mf.set("n", Value::Real(speed))?,
        None => {
            let start = start_value(n)
                .map_err(|e| Error::Io(format!("{PROCESS}.fmu: {e}")))?
                .ok_or_else(|| Error::Io(format!("{PROCESS}.fmu: n has no start")))?;
            mf.set("n", start)?;
        }
    }
    let f_z = mf.var("f_z")?;
    if let Some(start) = start_value(f_z).map_err(|e| Error::Io(format!("{PROCESS}.fmu: {e}")))? {
        mf.set("f_z", start)?;
    }

    // The units the connectors use, defined once (from the FMUs' UnitDefinitions).
    let mut units: Vec<&UnitDefinition> = Vec::new();
    for c in [&pkm, &mf] {
        for v in &c.connectors {
            let Some(u) = &v.unit else { continue };
            let Some(def) = c.fmu.units.iter().find(|d| &d.name == u) else {
                return Err(Error::Io(format!(
                    "{}.fmu: unit '{u}' of {} has no UnitDefinition",
                    c.name, v.name
                )));
            };
            match units.iter().find(|d| d.name == def.name) {
                Some(d) if d.base_unit != def.base_unit => {
                    return Err(Error::Io(format!(
                        "unit '{u}' is defined differently in {MACHINE}.fmu and {PROCESS}.fmu"
                    )));
                }
                Some(_) => {}
                None => units.push(def),
            }
        }
    }
    units.sort_by(|a, b| a.name.cmp(&b.name));

    let mut s = String::new();
    let _ = writeln!(
        s,
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
<ssd:SystemStructureDescription\n  xmlns:ssc=\"http://ssp-standard.org/SSP1/SystemStructureCommon\"\n  \
xmlns:ssd=\"http://ssp-standard.org/SSP1/SystemStructureDescription\"\n  \
xmlns:ssv=\"http://ssp-standard.org/SSP1/SystemStructureParameterValues\"\n  \
xmlns:osp=\"http://opensimulationplatform.com/SSP/OSPAnnotations\"\n  \
version=\"1.0\" name=\"{SYSTEM_NAME}\"\n  \
description=\"Milling cell of PKM-Flex (MILLING.md Sec. 5): the flexible-link 3-PPRS machine (PkmFlex) cutting with the mechanistic force model (MillingForce)\"\n  \
generationTool=\"PKM-Flex {} (pkm package-ssp)\">\n  \
<ssd:System name=\"{SYSTEM_NAME}\" description=\"MillingForce.F_tool to PkmFlex.F_tool; PkmFlex.tool.deviation to MillingForce.dr; a_p = {:?} m\">\n    \
<ssd:Elements>",
        env!("CARGO_PKG_VERSION"),
        cut.depth
    );
    pkm.ssd(&mut s);
    mf.ssd(&mut s);
    s.push_str("    </ssd:Elements>\n    <ssd:Connections>\n");
    for (from, fc, to, tc) in connections() {
        let _ = writeln!(
            s,
            "      <ssd:Connection startElement=\"{from}\" startConnector=\"{}\" endElement=\"{to}\" endConnector=\"{}\"/>",
            esc(&fc),
            esc(&tc)
        );
    }
    s.push_str("    </ssd:Connections>\n  </ssd:System>\n");
    if !units.is_empty() {
        s.push_str("  <ssd:Units>\n");
        for u in &units {
            let attrs: String = u
                .base_unit
                .iter()
                .map(|(k, v)| format!(" {k}=\"{}\"", esc(v)))
                .collect();
            let _ = writeln!(
                s,
                "    <ssc:Unit name=\"{}\"><ssc:BaseUnit{attrs}/></ssc:Unit>",
                esc(&u.name)
            );
        }
        s.push_str("  </ssd:Units>\n");
    }
    let _ = write!(
        s,
        "  <ssd:DefaultExperiment startTime=\"0.0\" stopTime=\"{:?}\">\n    <ssd:Annotations>\n      \
<ssc:Annotation type=\"com.opensimulationplatform\">\n        <osp:Algorithm>\n          \
<osp:FixedStepAlgorithm baseStepSize=\"{:?}\"/>\n        </osp:Algorithm>\n      </ssc:Annotation>\n    \
</ssd:Annotations>\n  </ssd:DefaultExperiment>\n</ssd:SystemStructureDescription>\n",
        cut.stop, cut.step
    );
    Ok(s)
}

/// Writes `out` (the SSP) from `fmu_dir/PkmFlex.fmu` and `fmu_dir/MillingForce.fmu`;
/// returns a summary.
pub fn write_ssp(fmu_dir: &Path, out: &Path, cut: &Cut) -> Result<String> {
    let path = |name: &str| fmu_dir.join(format!("{name}.fmu"));
    for name in [MACHINE, PROCESS] {
        if !path(name).is_file() {
            return Err(Error::Io(format!(
                "{} not found: the milling cell needs {name}.fmu in {} (build the FMUs \
                 first: `pkm package-fmu` writes both; or give --fmu-dir)",
                path(name).display(),
                fmu_dir.display()
            )));
        }
    }
    let machine = FmuInterface::from_fmu(&path(MACHINE))?;
    let process = FmuInterface::from_fmu(&path(PROCESS))?;
    let ssd = system_structure(&machine, &process, cut)?;
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let file = std::fs::File::create(out)
        .map_err(|e| Error::Io(format!("cannot create {}: {e}", out.display())))?;
    let mut zip = zip::ZipWriter::new(file);
    let z = |e: zip::result::ZipError| Error::Io(format!("writing {}: {e}", out.display()));
    let deflated = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    // The FMUs are zips already: stored as they are.
    let stored = deflated.compression_method(zip::CompressionMethod::Stored);
    zip.start_file("SystemStructure.ssd", deflated).map_err(z)?;
    zip.write_all(ssd.as_bytes())?;
    let mut sizes = Vec::new();
    for name in [MACHINE, PROCESS] {
        let bytes = std::fs::read(path(name))?;
        zip.start_file(format!("resources/{name}.fmu"), stored)
            .map_err(z)?;
        zip.write_all(&bytes)?;
        sizes.push(bytes.len());
    }
    zip.finish().map_err(z)?;
    Ok(format!(
        "wrote {} (SSP 1.0: SystemStructure.ssd, resources/{MACHINE}.fmu {} bytes, \
         resources/{PROCESS}.fmu {} bytes; {} connections; a_p = {} mm, DefaultExperiment \
         0 to {} s, fixed step {} s)\n",
        out.display(),
        sizes[0],
        sizes[1],
        connections().len(),
        cut.depth * 1e3,
        cut.stop,
        cut.step
    ))
}

/// `pkm package-ssp [--fmu-dir DIR] [--out PATH] [--depth M] [--speed RPM] [--stop S]
/// [--step S]`.
pub fn package_ssp_cmd(mut args: Args) -> Result<String> {
    let fmu_dir: PathBuf = match args.take::<String>("--fmu-dir")? {
        Some(d) => PathBuf::from(d),
        None => {
            let exe = std::env::current_exe()?;
            let dir = exe
                .parent()
                .ok_or_else(|| Error::Io("cannot locate the pkm executable".into()))?;
            dir.join("..").join("fmu")
        }
    };
    let out = args
        .take::<String>("--out")?
        .map(PathBuf::from)
        .unwrap_or_else(|| fmu_dir.join(format!("{SYSTEM_NAME}.ssp")));
    let d = Cut::default();
    let cut = Cut {
        depth: args.take_f64("--depth")?.unwrap_or(d.depth),
        speed: args.take_f64("--speed")?,
        stop: args.take_f64("--stop")?.unwrap_or(d.stop),
        step: args.take_f64("--step")?.unwrap_or(d.step),
    };
    args.finish()?;
    write_ssp(&fmu_dir, &out, &cut)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model description with the traps of real ones: comments, a processing
    /// instruction, single quotes, entities, `>` inside an attribute, attributes on
    /// several lines, an open and a self-closing type element.
    const SMALL: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<!-- a <comment> with a ScalarVariable name="fake" -->
<fmiModelDescription fmiVersion="2.0" modelName="M" guid='{g&amp;1}'>
  <CoSimulation modelIdentifier="M" canInterpolateInputs="true"/>
  <UnitDefinitions>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="rpm"><BaseUnit s="-1" rad="1" factor="0.10471975511965977"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="a&lt;b" valueReference="0"
        description="x > y" causality="input">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="k" valueReference="1" causality="parameter" variability="fixed">
      <Integer start="2"></Integer>
    </ScalarVariable>
    <ScalarVariable name="s" valueReference="2" causality="parameter" variability="fixed"><String start=""/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure>
</fmiModelDescription>
"#;

    #[test]
    fn scanner_reads_the_traps_of_a_model_description() {
        let m = FmuInterface::parse(SMALL).unwrap();
        assert_eq!(m.model_identifier, "M");
        assert_eq!(m.guid, "{g&1}");
        let names: Vec<&str> = m.variables.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["a<b", "k", "s", "y"]);
        let a = &m.variables[0];
        assert_eq!((a.causality.as_str(), a.ty), ("input", ScalarType::Real));
        assert_eq!(a.unit.as_deref(), Some("N"));
        assert_eq!(m.variables[1].ty, ScalarType::Integer);
        assert_eq!(m.variables[1].start.as_deref(), Some("2"));
        assert_eq!(m.variables[2].start.as_deref(), Some(""));
        // FMI 2.0 defaults.
        assert_eq!(m.variables[3].causality, "local");
        assert_eq!(m.variables[3].variability, "continuous");
        assert_eq!(m.units[1].name, "rpm");
        assert_eq!(
            m.units[1].base_unit[2],
            ("factor".into(), "0.10471975511965977".into())
        );
        // Broken documents are refused with a reason.
        assert!(FmuInterface::parse(&SMALL.replace("</ModelVariables>", "")).is_err());
        assert!(
            FmuInterface::parse(&SMALL.replace("<Integer start=\"2\"></Integer>", "")).is_err()
        );
        assert!(
            FmuInterface::parse(&SMALL.replace("fmiVersion=\"2.0\"", "fmiVersion=\"3.0\""))
                .is_err()
        );
    }

    /// The scanner against the build script's roxmltree parse of the repository's
    /// modelDescription.xml (the generated variable table): every variable, in order,
    /// with its causality, type, unit and start.
    #[test]
    fn scanner_agrees_with_the_generated_table_of_pkmflex() {
        use pkm_flex::fmi::variables::{Start, VARIABLES, VarType};
        let xml = include_str!("../../../../modelDescription.xml");
        let m = FmuInterface::parse(xml).unwrap();
        assert_eq!(m.model_identifier, "PkmFlex");
        assert_eq!(m.variables.len(), VARIABLES.len());
        for (ours, table) in m.variables.iter().zip(VARIABLES) {
            assert_eq!(ours.name, table.name);
            assert_eq!(ours.causality, table.causality.name(), "{}", table.name);
            assert_eq!(ours.ty.name(), table.ty.name(), "{}", table.name);
            assert_eq!(ours.unit.as_deref(), table.unit, "{}", table.name);
            let start = match table.start {
                None => None,
                Some(Start::Real(x)) => Some(Value::Real(x)),
                Some(Start::Integer(i)) if table.ty == VarType::Enumeration => {
                    assert_eq!(ours.start.as_deref(), Some(i.to_string().as_str()));
                    continue;
                }
                Some(Start::Integer(i)) => Some(Value::Integer(i)),
                Some(Start::Boolean(b)) => Some(Value::Boolean(b)),
                Some(Start::String(s)) => Some(Value::String(s.to_string())),
            };
            assert_eq!(start_value(ours).unwrap(), start, "{}", table.name);
        }
    }

    fn machine() -> FmuInterface {
        let mut xml = include_str!("../../../../modelDescription.xml").to_string();
        if !xml.contains("tool.deviation[1]") {
            // The PkmFlex interface before the cell's output was added: add it.
            let var = |i: usize| {
                format!(
                    "<ScalarVariable name=\"tool.deviation[{i}]\" valueReference=\"{}\" causality=\"output\"><Real unit=\"m\"/></ScalarVariable>\n",
                    9000 + i
                )
            };
            xml = xml.replace(
                "</ModelVariables>",
                &format!("{}{}{}</ModelVariables>", var(1), var(2), var(3)),
            );
        }
        let mut m = FmuInterface::parse(&xml).unwrap();
        if let Some(v) = m.variables.iter_mut().find(|v| v.name == "solver.method") {
            v.ty = ScalarType::Integer;
        }
        m
    }

    fn process() -> FmuInterface {
        let real = |name: &str, causality: &str, unit: &str, start: Option<&str>| ScalarVariable {
            name: name.into(),
            causality: causality.into(),
            variability: if causality == "parameter" {
                "fixed"
            } else {
                "continuous"
            }
            .into(),
            ty: ScalarType::Real,
            unit: Some(unit.into()),
            start: start.map(str::to_string),
        };
        let mut vars = Vec::new();
        for i in 1..=3 {
            vars.push(real(&format!("dr[{i}]"), "input", "m", Some("0")));
        }
        vars.push(real("a_p", "input", "m", Some("0")));
        vars.push(real("n", "input", "rpm", Some("30000")));
        vars.push(real("f_z", "input", "m", Some("5e-6")));
        for i in 1..=3 {
            vars.push(real(&format!("F_tool[{i}]"), "output", "N", None));
        }
        vars.push(real("D", "parameter", "m", Some("0.002")));
        vars.push(ScalarVariable {
            name: "teeth".into(),
            causality: "parameter".into(),
            variability: "fixed".into(),
            ty: ScalarType::Integer,
            unit: None,
            start: Some("2".into()),
        });
        vars.push(ScalarVariable {
            name: "pitch".into(),
            causality: "parameter".into(),
            variability: "fixed".into(),
            ty: ScalarType::String,
            unit: None,
            start: Some("".into()),
        });
        vars.push(ScalarVariable {
            name: "up_milling".into(),
            causality: "parameter".into(),
            variability: "fixed".into(),
            ty: ScalarType::Boolean,
            unit: None,
            start: Some("false".into()),
        });
        let unit = |name: &str, attrs: &[(&str, &str)]| UnitDefinition {
            name: name.into(),
            base_unit: attrs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
        };
        FmuInterface {
            model_identifier: PROCESS.into(),
            guid: "{x}".into(),
            variables: vars,
            units: vec![
                unit("m", &[("m", "1")]),
                unit("N", &[("kg", "1"), ("m", "1"), ("s", "-2")]),
                unit(
                    "rpm",
                    &[("s", "-1"), ("rad", "1"), ("factor", "0.10471975511965977")],
                ),
            ],
        }
    }

    #[test]
    fn the_system_connects_force_and_deviation_and_sets_the_cut() {
        let cut = Cut {
            depth: 2e-4,
            ..Cut::default()
        };
        let ssd = system_structure(&machine(), &process(), &cut).unwrap();
        // The document reads back with the same scanner as balanced XML.
        let t = tags(&ssd).unwrap();
        let conns: Vec<Vec<String>> = t
            .iter()
            .filter(|t| t.name == "ssd:Connection")
            .map(|t| t.attrs.iter().map(|(_, v)| v.clone()).collect())
            .collect();
        assert_eq!(conns.len(), 6);
        assert!(conns.contains(&vec![
            "MillingForce".into(),
            "F_tool[2]".into(),
            "PkmFlex".into(),
            "F_tool[2]".into()
        ]));
        assert!(conns.contains(&vec![
            "PkmFlex".into(),
            "tool.deviation[3]".into(),
            "MillingForce".into(),
            "dr[3]".into()
        ]));
        for needle in [
            "<ssv:Parameter name=\"damping.zeta\"><ssv:Real value=\"0.02\"/>",
            "<ssv:Parameter name=\"solver.method\"><ssv:Integer value=\"2\"/>",
            "<ssv:Parameter name=\"a_p\"><ssv:Real value=\"0.0002\"/>",
            "<ssv:Parameter name=\"n\"><ssv:Real value=\"30000.0\"/>",
            "<ssv:Parameter name=\"f_z\"><ssv:Real value=\"5e-6\"/>",
            "<ssv:Parameter name=\"teeth\"><ssv:Integer value=\"2\"/>",
            "<ssv:Parameter name=\"pitch\"><ssv:String value=\"\"/>",
            "<ssv:Parameter name=\"up_milling\"><ssv:Boolean value=\"false\"/>",
            "<ssd:Connector name=\"tool.deviation[1]\" kind=\"output\"><ssc:Real unit=\"m\"/>",
            "<ssd:Connector name=\"teeth\" kind=\"parameter\"><ssc:Integer/>",
            "<ssc:Unit name=\"rpm\"><ssc:BaseUnit s=\"-1\" rad=\"1\" factor=\"0.10471975511965977\"/>",
            "<osp:FixedStepAlgorithm baseStepSize=\"1e-5\"/>",
            "stopTime=\"0.1\"",
        ] {
            assert!(ssd.contains(needle), "missing {needle} in\n{ssd}");
        }
        // Balanced: every start tag closed.
        let mut depth = 0i32;
        for t in &t {
            depth += match (t.end, t.empty) {
                (true, _) => -1,
                (false, true) => 0,
                (false, false) => 1,
            };
            assert!(depth >= 0);
        }
        assert_eq!(depth, 0);
    }

    #[test]
    fn missing_or_mistyped_variables_are_named() {
        let mut p = process();
        p.variables.retain(|v| v.name != "dr[2]");
        let e = system_structure(&machine(), &p, &Cut::default()).unwrap_err();
        assert!(
            e.to_string()
                .contains("MillingForce.fmu has no variable 'dr[2]'"),
            "{e}"
        );
        let mut m = machine();
        m.variables.retain(|v| v.name != "tool.deviation[1]");
        let e = system_structure(&m, &process(), &Cut::default()).unwrap_err();
        assert!(
            e.to_string()
                .contains("PkmFlex.fmu has no variable 'tool.deviation[1]'"),
            "{e}"
        );
        let mut m = machine();
        m.variables
            .iter_mut()
            .find(|v| v.name == "solver.method")
            .unwrap()
            .ty = ScalarType::Enumeration;
        let e = system_structure(&m, &process(), &Cut::default()).unwrap_err();
        assert!(
            e.to_string().contains("solver.method is an Enumeration"),
            "{e}"
        );
        let mut m = machine();
        m.units.retain(|u| u.name != "N");
        m.units.push(UnitDefinition {
            name: "N".into(),
            base_unit: vec![("kg".into(), "1".into())],
        });
        let e = system_structure(&m, &process(), &Cut::default()).unwrap_err();
        assert!(
            e.to_string().contains("unit 'N' is defined differently"),
            "{e}"
        );
        let e = system_structure(
            &machine(),
            &process(),
            &Cut {
                depth: -1e-3,
                ..Cut::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("--depth"), "{e}");
    }

    #[test]
    fn a_missing_fmu_is_named() {
        let dir = std::env::temp_dir().join(format!("pkm-ssp-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A PkmFlex.fmu (only its model description) but no MillingForce.fmu.
        let file = std::fs::File::create(dir.join("PkmFlex.fmu")).unwrap();
        let mut zip = zip::ZipWriter::new(file);
        zip.start_file(
            "modelDescription.xml",
            zip::write::SimpleFileOptions::default(),
        )
        .unwrap();
        zip.write_all(include_str!("../../../../modelDescription.xml").as_bytes())
            .unwrap();
        zip.finish().unwrap();
        let e = write_ssp(&dir, &dir.join("cell.ssp"), &Cut::default()).unwrap_err();
        let _ = std::fs::remove_dir_all(&dir);
        let msg = e.to_string();
        assert!(msg.contains("MillingForce.fmu not found"), "{msg}");
        assert!(!dir.join("cell.ssp").exists());
    }
}
