//! The model description as the generic layer sees it: the types of the variable table
//! that each FMU's `build.rs` generates from its `modelDescription.xml` (with
//! `fmi_build::build_script`), and [`ModelDescription`], which bundles that table with
//! the GUID, the log categories and the DefaultExperiment.

/// Base type of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// fmi2Real.
    Real,
    /// fmi2Integer.
    Integer,
    /// fmi2Boolean.
    Boolean,
    /// fmi2String.
    String,
    /// An Enumeration (accessed with the Integer functions).
    Enumeration,
}

impl VarType {
    /// Name as in the XML.
    pub fn name(self) -> &'static str {
        match self {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
            VarType::String => "String",
            VarType::Enumeration => "Enumeration",
        }
    }
}

/// Causality of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Set before initialization, fixed afterwards.
    Parameter,
    /// Computed from the parameters.
    CalculatedParameter,
    /// Set by the importer at communication points.
    Input,
    /// Computed by the FMU.
    Output,
    /// Internal.
    Local,
    /// Time.
    Independent,
}

impl Causality {
    /// Name as in the XML.
    pub fn name(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::CalculatedParameter => "calculatedParameter",
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Local => "local",
            Causality::Independent => "independent",
        }
    }
}

/// Variability of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// Never changes.
    Constant,
    /// Fixed after initialization.
    Fixed,
    /// Changes at communication points only when set.
    Tunable,
    /// Changes at communication points.
    Discrete,
    /// Changes continuously.
    Continuous,
}

/// A start value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// Real.
    Real(f64),
    /// Integer or Enumeration.
    Integer(i32),
    /// Boolean.
    Boolean(bool),
    /// String.
    String(&'static str),
}

impl std::fmt::Display for Start {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Start::Real(v) => write!(f, "{v}"),
            Start::Integer(v) => write!(f, "{v}"),
            Start::Boolean(v) => write!(f, "{v}"),
            Start::String(v) => write!(f, "\"{v}\""),
        }
    }
}

/// One scalar variable of the model description; `V` is the FMU's generated enum
/// with one variant per variable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable<V: 'static> {
    /// 1-based index in ModelVariables.
    pub index: usize,
    /// Structured name, e.g. `tool.r[1]`.
    pub name: &'static str,
    /// Value reference.
    pub value_reference: u32,
    /// Type.
    pub ty: VarType,
    /// Causality.
    pub causality: Causality,
    /// Variability.
    pub variability: Variability,
    /// Start value (inputs and parameters).
    pub start: Option<Start>,
    /// Unit.
    pub unit: Option<&'static str>,
    /// Display unit.
    pub display_unit: Option<&'static str>,
    /// `min` (Real, Integer): smaller values are refused.
    pub min: Option<f64>,
    /// `max` (Real, Integer): larger values are refused.
    pub max: Option<f64>,
    /// Declared type (Enumerations).
    pub declared_type: Option<&'static str>,
    /// Description.
    pub description: &'static str,
    /// The variant the model serves it by.
    pub var: V,
}

/// An item of an Enumeration type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EnumerationItem {
    /// Item name.
    pub name: &'static str,
    /// Integer value.
    pub value: i32,
    /// Description.
    pub description: &'static str,
}

/// An Enumeration type of TypeDefinitions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EnumerationType {
    /// Type name.
    pub name: &'static str,
    /// Items.
    pub items: &'static [EnumerationItem],
}

/// The DefaultExperiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DefaultExperiment {
    /// startTime (s).
    pub start: f64,
    /// stopTime (s).
    pub stop: f64,
    /// stepSize (s).
    pub step: f64,
    /// tolerance.
    pub tolerance: f64,
}

/// What the generic layer needs of a model description (generated per FMU).
#[derive(Debug, Clone, Copy)]
pub struct ModelDescription<V: 'static> {
    /// `guid`.
    pub guid: &'static str,
    /// `modelName`.
    pub model_name: &'static str,
    /// `modelIdentifier` of CoSimulation.
    pub model_identifier: &'static str,
    /// The variables in the order of the XML (index = position + 1).
    pub variables: &'static [Variable<V>],
    /// LogCategories (name, description).
    pub log_categories: &'static [(&'static str, &'static str)],
    /// Enumeration types of TypeDefinitions.
    pub enumerations: &'static [EnumerationType],
    /// DefaultExperiment.
    pub default_experiment: DefaultExperiment,
}

impl<V: 'static> ModelDescription<V> {
    /// The variable with value reference `vr`.
    pub fn by_value_reference(&self, vr: u32) -> Option<&'static Variable<V>> {
        // Value references are small and dense: a direct hit is the common case.
        let vars = self.variables;
        vars.get(vr as usize)
            .filter(|v| v.value_reference == vr)
            .or_else(|| vars.iter().find(|v| v.value_reference == vr))
    }

    /// The variable called `name`.
    pub fn by_name(&self, name: &str) -> Option<&'static Variable<V>> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// The Enumeration type called `name`.
    pub fn enumeration(&self, name: &str) -> Option<&'static EnumerationType> {
        self.enumerations.iter().find(|e| e.name == name)
    }

    /// The Enumeration type of `v`, if it is one.
    pub fn enumeration_of(&self, v: &Variable<V>) -> Option<&'static EnumerationType> {
        v.declared_type.and_then(|t| self.enumeration(t))
    }

    /// Position of the log category `name`.
    pub fn log_category(&self, name: &str) -> Option<usize> {
        self.log_categories.iter().position(|(n, _)| *n == name)
    }
}
