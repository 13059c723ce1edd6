//! The build-time half of the generic FMI 2.0 layer: reads an FMU's
//! `modelDescription.xml` (the one source of truth of its interface), checks it, and
//! turns it into the Rust variable table that the FMU crate includes (see
//! `fmi_export::description`). Each FMU crate's `build.rs` calls [`build_script`].
//!
//! Every variable becomes an entry of `VARIABLES` (value reference, type, causality,
//! variability, start value, unit, description) and a variant of the enum `Var`
//! (structured names `a.b[i]` share one variant `a_b(i - 1)`). The model adapter matches
//! `Var` exhaustively, so a variable of the XML that the code does not serve, or one the
//! code serves that the XML lacks, is a compile error.
//!
//! The build fails when the XML is inconsistent: duplicate names or value references,
//! array indices that are not 1..n, an unknown declared type or unit, a missing start
//! value, or a ModelStructure whose Outputs / InitialUnknowns are not complete and in
//! index order. [`parse`] is also used at run time by the packaging tool, to document the
//! variables.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::PathBuf;

/// One ScalarVariable of the XML.
#[derive(Debug, Clone)]
pub struct Var {
    pub index: usize,
    pub name: String,
    pub vr: u32,
    pub ty: &'static str,
    pub causality: String,
    pub variability: String,
    pub initial: Option<String>,
    pub start: Option<String>,
    pub unit: Option<String>,
    pub display_unit: Option<String>,
    /// `min` of a Real or Integer.
    pub min: Option<f64>,
    /// `max` of a Real or Integer.
    pub max: Option<f64>,
    pub declared_type: Option<String>,
    pub description: String,
    pub base: String,
    pub element: Option<usize>,
}

/// Stops the build with a message about the XML.
pub fn fail(msg: impl AsRef<str>) -> ! {
    panic!("modelDescription.xml: {}", msg.as_ref());
}

/// `tool.r[2]` → ("tool.r", Some(2)); `energy.total` → ("energy.total", None).
fn split_name(name: &str) -> (String, Option<usize>) {
    if let Some(open) = name.rfind('[')
        && name.ends_with(']')
    {
        let idx: usize = name[open + 1..name.len() - 1]
            .parse()
            .unwrap_or_else(|_| fail(format!("bad array index in '{name}'")));
        return (name[..open].to_string(), Some(idx));
    }
    (name.to_string(), None)
}

/// `tool.r` → `tool_r`, `platform.R` → `platform_R`, `F_theta` → `F_theta`: the XML
/// name with `.` as `_`, so that names differing in case stay distinct.
fn variant(base: &str) -> String {
    base.replace('.', "_")
}

fn child<'a, 'i>(n: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

fn elements<'a, 'i>(n: roxmltree::Node<'a, 'i>, tag: &str) -> Vec<roxmltree::Node<'a, 'i>> {
    n.children()
        .filter(|c| c.is_element() && c.tag_name().name() == tag)
        .collect()
}

fn quote(s: &str) -> String {
    format!("{s:?}")
}

/// An optional f64 as Rust source, bit-exact.
fn bits(x: Option<f64>) -> String {
    match x {
        Some(v) => format!("Some(f64::from_bits({:#x}))", v.to_bits()),
        None => "None".into(),
    }
}

fn opt(s: &Option<String>) -> String {
    match s {
        Some(v) => format!("Some({})", quote(v)),
        None => "None".into(),
    }
}

/// Links the unwinder statically (libgcc_eh) instead of libgcc_s.so.1, so that the FMU's
/// shared library depends on the C runtime only (`ldd`: libc, libm, ld-linux, vdso).
/// Rust asks for `-lgcc_s`; a linker script of that name in a directory searched first
/// redirects it to the static archive. Panics are still caught at every FMI entry
/// point, and no unwinding crosses the library boundary.
pub fn static_unwinder() {
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let env = std::env::var("CARGO_CFG_TARGET_ENV").unwrap_or_default();
    if os != "linux" || env != "gnu" {
        return;
    }
    let dir = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("static-unwinder");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("libgcc_s.so"), "INPUT(-lgcc_eh)\n").unwrap();
    println!("cargo:rustc-link-search=native={}", dir.display());
}

/// The DefaultExperiment of the XML: the generic layer's, which the generated table holds.
pub use fmi_export::description::DefaultExperiment;

/// A parsed and checked model description.
#[derive(Debug, Clone)]
pub struct Description {
    /// `guid`.
    pub guid: String,
    /// `modelName`.
    pub model_name: String,
    /// `modelIdentifier` of CoSimulation.
    pub model_identifier: String,
    /// `description`.
    pub description: String,
    /// `generationTool`.
    pub generation_tool: String,
    /// DefaultExperiment.
    pub default_experiment: DefaultExperiment,
    /// LogCategories (name, description).
    pub log_categories: Vec<(String, String)>,
    /// Enumeration types: name → items (name, value, description).
    pub enumerations: BTreeMap<String, Vec<(String, i32, String)>>,
    /// Units: name → display units (name, factor).
    pub units: BTreeMap<String, Vec<(String, f64)>>,
    /// ScalarVariables in XML order.
    pub variables: Vec<Var>,
    /// Base names (`tool.r` of `tool.r[1]`) in order of first appearance.
    pub order: Vec<String>,
    /// Base name → (is an array, element count).
    pub groups: BTreeMap<String, (bool, usize)>,
}

/// Parses and checks a model description; panics (stopping the build) with a message
/// naming the problem.
pub fn parse(text: &str) -> Description {
    let doc = roxmltree::Document::parse(text).unwrap_or_else(|e| fail(e.to_string()));
    let root = doc.root_element();
    if root.tag_name().name() != "fmiModelDescription" {
        fail("root element must be fmiModelDescription");
    }
    let attr = |n: roxmltree::Node, a: &str| n.attribute(a).map(str::to_string);
    let need = |n: roxmltree::Node, a: &str| {
        n.attribute(a)
            .map(str::to_string)
            .unwrap_or_else(|| fail(format!("<{}> needs attribute {a}", n.tag_name().name())))
    };
    if need(root, "fmiVersion") != "2.0" {
        fail("fmiVersion must be 2.0");
    }
    let cs = child(root, "CoSimulation").unwrap_or_else(|| fail("no <CoSimulation>"));
    let model_identifier = need(cs, "modelIdentifier");

    // Units.
    let mut units = BTreeMap::new();
    if let Some(ud) = child(root, "UnitDefinitions") {
        for u in elements(ud, "Unit") {
            let displays: Vec<(String, f64)> = elements(u, "DisplayUnit")
                .into_iter()
                .map(|d| {
                    let f = attr(d, "factor").unwrap_or_else(|| "1".into());
                    (
                        need(d, "name"),
                        f.parse::<f64>().unwrap_or_else(|_| fail(f)),
                    )
                })
                .collect();
            units.insert(need(u, "name"), displays);
        }
    }

    // Enumeration types.
    let mut enums: BTreeMap<String, Vec<(String, i32, String)>> = BTreeMap::new();
    if let Some(td) = child(root, "TypeDefinitions") {
        for st in elements(td, "SimpleType") {
            let name = need(st, "name");
            let Some(e) = child(st, "Enumeration") else {
                continue;
            };
            let items = elements(e, "Item")
                .into_iter()
                .map(|it| {
                    let v = need(it, "value");
                    (
                        need(it, "name"),
                        v.parse::<i32>().unwrap_or_else(|_| fail(v)),
                        attr(it, "description").unwrap_or_default(),
                    )
                })
                .collect();
            enums.insert(name, items);
        }
    }

    let categories: Vec<(String, String)> = child(root, "LogCategories")
        .map(|lc| {
            elements(lc, "Category")
                .into_iter()
                .map(|c| (need(c, "name"), attr(c, "description").unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    let de = child(root, "DefaultExperiment").unwrap_or_else(|| fail("no <DefaultExperiment>"));
    let de_num = |a: &str| {
        need(de, a)
            .parse::<f64>()
            .unwrap_or_else(|_| fail(format!("DefaultExperiment {a}")))
    };

    // Variables.
    let mv = child(root, "ModelVariables").unwrap_or_else(|| fail("no <ModelVariables>"));
    let mut vars = Vec::new();
    for (k, sv) in elements(mv, "ScalarVariable").into_iter().enumerate() {
        let name = need(sv, "name");
        let vr: u32 = need(sv, "valueReference")
            .parse()
            .unwrap_or_else(|_| fail(format!("valueReference of {name}")));
        let elem = sv
            .children()
            .find(|c| c.is_element())
            .unwrap_or_else(|| fail(format!("{name} has no type element")));
        let ty = match elem.tag_name().name() {
            "Real" => "Real",
            "Integer" => "Integer",
            "Boolean" => "Boolean",
            "String" => "String",
            "Enumeration" => "Enumeration",
            other => fail(format!("{name}: unknown type {other}")),
        };
        let causality = attr(sv, "causality").unwrap_or_else(|| "local".into());
        let variability = attr(sv, "variability").unwrap_or_else(|| "continuous".into());
        let unit = attr(elem, "unit");
        let display_unit = attr(elem, "displayUnit");
        if let Some(u) = &unit {
            let Some(displays) = units.get(u) else {
                fail(format!("{name}: unit {u} is not in UnitDefinitions"));
            };
            if let Some(d) = &display_unit
                && !displays.iter().any(|(n, _)| n == d)
            {
                fail(format!(
                    "{name}: displayUnit {d} is not defined for unit {u}"
                ));
            }
        }
        let declared_type = attr(elem, "declaredType");
        if ty == "Enumeration" {
            match &declared_type {
                Some(t) if enums.contains_key(t) => {}
                _ => fail(format!(
                    "{name}: Enumeration needs a declaredType of TypeDefinitions"
                )),
            }
        }
        let start = attr(elem, "start");
        if matches!(causality.as_str(), "parameter" | "input") && start.is_none() {
            fail(format!("{name}: a {causality} needs a start value"));
        }
        if let Some(s) = &start {
            let ok = match ty {
                "Real" => s.parse::<f64>().is_ok(),
                "Integer" | "Enumeration" => s.parse::<i32>().is_ok(),
                "Boolean" => matches!(s.as_str(), "true" | "false"),
                _ => true,
            };
            if !ok {
                fail(format!("{name}: start '{s}' is not a {ty}"));
            }
        }
        let bound = |a: &str| -> Option<f64> {
            let text = attr(elem, a)?;
            if !matches!(ty, "Real" | "Integer") {
                fail(format!("{name}: {a} is only taken for Real and Integer"));
            }
            Some(
                text.parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .unwrap_or_else(|| fail(format!("{name}: {a} '{text}' is not a number"))),
            )
        };
        let (min, max) = (bound("min"), bound("max"));
        if let (Some(lo), Some(hi)) = (min, max)
            && lo > hi
        {
            fail(format!("{name}: min {lo} > max {hi}"));
        }
        if let Some(x) = start.as_deref().and_then(|s| s.parse::<f64>().ok())
            && (min.is_some_and(|lo| x < lo) || max.is_some_and(|hi| x > hi))
        {
            fail(format!("{name}: start {x} is outside [min, max]"));
        }
        let (base, element) = split_name(&name);
        vars.push(Var {
            index: k + 1,
            name,
            vr,
            ty,
            causality,
            variability,
            initial: attr(sv, "initial"),
            start,
            unit,
            display_unit,
            min,
            max,
            declared_type,
            description: attr(sv, "description").unwrap_or_default(),
            base,
            element,
        });
    }

    // Uniqueness and arrays 1..n with one type and causality.
    let mut names = BTreeSet::new();
    let mut vrs = BTreeSet::new();
    let mut groups: BTreeMap<String, Vec<&Var>> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for v in &vars {
        if !names.insert(v.name.clone()) {
            fail(format!("duplicate name {}", v.name));
        }
        if !vrs.insert(v.vr) {
            fail(format!("duplicate valueReference {} ({})", v.vr, v.name));
        }
        if !groups.contains_key(&v.base) {
            order.push(v.base.clone());
        }
        groups.entry(v.base.clone()).or_default().push(v);
    }
    let mut variants = BTreeSet::new();
    for base in &order {
        let g = &groups[base];
        let arr = g[0].element.is_some();
        if g.len() > 1 || arr {
            for (k, v) in g.iter().enumerate() {
                if v.element != Some(k + 1) {
                    fail(format!(
                        "{}: elements of {base} must be [1]..[n] in order",
                        v.name
                    ));
                }
                if v.ty != g[0].ty || v.causality != g[0].causality {
                    fail(format!(
                        "{}: elements of {base} differ in type or causality",
                        v.name
                    ));
                }
            }
        }
        if !variants.insert(variant(base)) {
            fail(format!("{base}: its Rust name {} is taken", variant(base)));
        }
    }

    // ModelStructure: Outputs and InitialUnknowns complete and in index order.
    let ms = child(root, "ModelStructure").unwrap_or_else(|| fail("no <ModelStructure>"));
    let unknowns = |tag: &str| -> Vec<usize> {
        child(ms, tag)
            .map(|l| {
                elements(l, "Unknown")
                    .into_iter()
                    .map(|u| need(u, "index").parse().unwrap_or_else(|_| fail("index")))
                    .collect()
            })
            .unwrap_or_default()
    };
    let outputs: Vec<usize> = vars
        .iter()
        .filter(|v| v.causality == "output")
        .map(|v| v.index)
        .collect();
    if unknowns("Outputs") != outputs {
        fail(format!(
            "ModelStructure/Outputs must list exactly the outputs in index order: {outputs:?}"
        ));
    }
    let initial: Vec<usize> = vars
        .iter()
        .filter(|v| {
            v.causality == "calculatedParameter"
                || (v.causality == "output"
                    && v.initial.as_deref().unwrap_or("calculated") != "exact")
        })
        .map(|v| v.index)
        .collect();
    if unknowns("InitialUnknowns") != initial {
        fail(format!(
            "ModelStructure/InitialUnknowns must list the outputs and calculated parameters in index order: {initial:?}"
        ));
    }
    let groups = order
        .iter()
        .map(|b| (b.clone(), (groups[b][0].element.is_some(), groups[b].len())))
        .collect();
    Description {
        guid: need(root, "guid"),
        model_name: need(root, "modelName"),
        model_identifier,
        description: attr(root, "description").unwrap_or_default(),
        generation_tool: attr(root, "generationTool").unwrap_or_default(),
        default_experiment: DefaultExperiment {
            start: de_num("startTime"),
            stop: de_num("stopTime"),
            step: de_num("stepSize"),
            tolerance: de_num("tolerance"),
        },
        log_categories: categories,
        enumerations: enums,
        units,
        variables: vars,
        order,
        groups,
    }
}

/// The Rust source of the variable table of `d`.
pub fn rust_source(d: &Description) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "// Generated by build.rs from modelDescription.xml. Do not edit.\n"
    );
    for (doc, name, value) in [
        ("`guid` of the model description", "GUID", &d.guid),
        ("`modelName`", "MODEL_NAME", &d.model_name),
        (
            "`modelIdentifier` of CoSimulation",
            "MODEL_IDENTIFIER",
            &d.model_identifier,
        ),
        (
            "`description` of the model",
            "MODEL_DESCRIPTION",
            &d.description,
        ),
        ("`generationTool`", "GENERATION_TOOL", &d.generation_tool),
    ] {
        let _ = writeln!(out, "/// {doc}.");
        let _ = writeln!(out, "pub const {name}: &str = {};", quote(value));
    }
    let _ = writeln!(out, "/// DefaultExperiment.");
    let _ = writeln!(
        out,
        "pub const DEFAULT_EXPERIMENT: DefaultExperiment = DefaultExperiment {{ start: f64::from_bits({:#x}), stop: f64::from_bits({:#x}), step: f64::from_bits({:#x}), tolerance: f64::from_bits({:#x}) }};",
        d.default_experiment.start.to_bits(),
        d.default_experiment.stop.to_bits(),
        d.default_experiment.step.to_bits(),
        d.default_experiment.tolerance.to_bits()
    );
    let _ = writeln!(out, "/// LogCategories (name, description).");
    let _ = writeln!(out, "pub const LOG_CATEGORIES: &[(&str, &str)] = &[");
    for (n, d) in &d.log_categories {
        let _ = writeln!(out, "    ({}, {}),", quote(n), quote(d));
    }
    let _ = writeln!(out, "];");
    let _ = writeln!(out, "/// Enumeration types of TypeDefinitions.");
    let _ = writeln!(out, "pub const ENUMERATIONS: &[EnumerationType] = &[");
    for (n, items) in &d.enumerations {
        let _ = write!(out, "    EnumerationType {{ name: {}, items: &[", quote(n));
        for (i, v, d) in items {
            let _ = write!(
                out,
                "EnumerationItem {{ name: {}, value: {v}, description: {} }}, ",
                quote(i),
                quote(d)
            );
        }
        let _ = writeln!(out, "] }},");
    }
    let _ = writeln!(out, "];");
    let _ = writeln!(out, "/// Units (name, display units with their factor).");
    let _ = writeln!(out, "pub const UNITS: &[(&str, &[(&str, f64)])] = &[");
    for (n, d) in &d.units {
        let _ = write!(out, "    ({}, &[", quote(n));
        for (dn, f) in d {
            let _ = write!(out, "({}, f64::from_bits({:#x})), ", quote(dn), f.to_bits());
        }
        let _ = writeln!(out, "]),");
    }
    let _ = writeln!(out, "];");

    let _ = writeln!(
        out,
        "\n/// One variant per variable of the XML; structured arrays `a.b[i]` carry the\n/// 0-based element index.\n#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]\n#[allow(non_camel_case_types)]\npub enum Var {{"
    );
    for base in &d.order {
        let (is_array, len) = d.groups[base];
        let _ = writeln!(
            out,
            "    /// `{base}`{}",
            if is_array {
                format!("[1..{}]", len)
            } else {
                String::new()
            }
        );
        if is_array {
            let _ = writeln!(out, "    {}(usize),", variant(base));
        } else {
            let _ = writeln!(out, "    {},", variant(base));
        }
    }
    let _ = writeln!(out, "}}\n");

    let _ = writeln!(
        out,
        "/// The variables in the order of the XML (index = position + 1)."
    );
    let _ = writeln!(out, "pub const VARIABLES: &[Variable] = &[");
    for v in &d.variables {
        let start = match (&v.start, v.ty) {
            (None, _) => "None".to_string(),
            (Some(s), "Real") => format!(
                "Some(Start::Real(f64::from_bits({:#x})))",
                s.parse::<f64>().unwrap().to_bits()
            ),
            (Some(s), "Integer" | "Enumeration") => format!("Some(Start::Integer({s}))"),
            (Some(s), "Boolean") => format!("Some(Start::Boolean({s}))"),
            (Some(s), _) => format!("Some(Start::String({}))", quote(s)),
        };
        let var = match v.element {
            Some(i) => format!("Var::{}({})", variant(&v.base), i - 1),
            None => format!("Var::{}", variant(&v.base)),
        };
        let cap = |s: &str| {
            let mut c = s.chars();
            c.next()
                .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
                .unwrap_or_default()
        };
        let _ = writeln!(
            out,
            "    Variable {{ index: {}, name: {}, value_reference: {}, ty: VarType::{}, causality: Causality::{}, variability: Variability::{}, start: {start}, unit: {}, display_unit: {}, min: {}, max: {}, declared_type: {}, description: {}, var: {var} }},",
            v.index,
            quote(&v.name),
            v.vr,
            v.ty,
            cap(&v.causality),
            cap(&v.variability),
            opt(&v.unit),
            opt(&v.display_unit),
            bits(v.min),
            bits(v.max),
            opt(&v.declared_type),
            quote(&v.description),
        );
    }
    let _ = writeln!(out, "];");
    let _ = writeln!(
        out,
        "\n/// The description as the generic FMI layer takes it.\npub const DESCRIPTION: ModelDescription<Var> = ModelDescription {{ guid: GUID, model_name: MODEL_NAME, model_identifier: MODEL_IDENTIFIER, variables: VARIABLES, log_categories: LOG_CATEGORIES, enumerations: ENUMERATIONS, default_experiment: DEFAULT_EXPERIMENT }};"
    );
    out
}

/// The whole `build.rs` of an FMU crate: the static unwinder, then
/// `$OUT_DIR/model_description.rs` from the crate's `modelDescription.xml`.
pub fn build_script() {
    static_unwinder();
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let path = manifest.join("modelDescription.xml");
    println!("cargo:rerun-if-changed={}", path.display());
    println!("cargo:rerun-if-changed=build.rs");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| fail(e.to_string()));
    let out = rust_source(&parse(&text));
    let dest = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("model_description.rs");
    std::fs::write(dest, out).unwrap();
}
