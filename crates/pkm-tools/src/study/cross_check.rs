//! The assumed-mode model of the whole machine against its finite-element reference
//! (issue 5, item 3): linearised frequencies with the actuators locked for p = 1..6
//! shapes per direction, against the axially rigid FE model at the same pose and mass
//! ratio (Richardson-extrapolated from 16 and 32 elements per link). Gravity is off in
//! the assumed-mode model here because the FE model has no prestress; the comparison
//! is then like-for-like and Rayleigh–Ritz bounds every assumed-mode frequency from
//! above.

use crate::machine_fe::model::extrapolated_frequencies_hz;
use crate::machine_fe::{MachineFe, MachineFeOptions, ModeKind};
use pkm_core::dynamics::modal::{ActuatorCondition, linearize};
use pkm_core::dynamics::{MachineModel, MachineParameters};
use pkm_core::error::Result;
use pkm_core::link::shape_set::MAX_MODES;
use std::fmt::Write as _;

/// Frequencies of both models for one parameter set.
#[derive(Debug, Clone)]
pub struct CrossCheck {
    /// FE reference frequencies (Hz), ascending, torsion-dominated modes removed.
    pub fe: Vec<f64>,
    /// Assumed-mode frequencies (Hz) for p = 1..=6 (entry p−1 has 6p modes).
    pub assumed: Vec<Vec<f64>>,
    /// Shape sets used, per p: (in-plane, out-of-plane).
    pub sets: Vec<(String, String)>,
}

/// Runs both models for the shapes and mass ratio of `params` (its `modes` is ignored).
pub fn cross_check(params: &MachineParameters) -> Result<CrossCheck> {
    let mut assumed = Vec::new();
    let mut sets = Vec::new();
    for p in 1..=MAX_MODES {
        let mut pp = params.clone();
        pp.modes = p;
        pp.gravity = 0.0;
        let model = MachineModel::new(pp)?;
        let lin = linearize(&model)?;
        let modes = lin.modes(&model, ActuatorCondition::Locked)?;
        assumed.push(modes.modes.iter().map(|m| m.frequency_hz).collect());
        sets.push((
            model.shapes.in_plane_set.to_string(),
            model.shapes.out_of_plane_set.to_string(),
        ));
    }
    let options = MachineFeOptions {
        geometry: params.effective_geometry(),
        link: params.link,
        masses: params.masses,
        axially_rigid: true,
        ..MachineFeOptions::default()
    };
    // Link torsion is in the FE model only: drop the torsion-dominated modes (classified
    // on the coarse mesh, whose mode order the extrapolation keeps).
    let count = 6 * MAX_MODES + 12;
    let classes = MachineFe::new(&params.q0, &options)?.solve()?;
    let fe = extrapolated_frequencies_hz(&params.q0, &options, count)?
        .into_iter()
        .zip(&classes.modes)
        .filter(|(_, m)| m.class.kind != ModeKind::Torsion)
        .map(|(f, _)| f)
        .collect();
    Ok(CrossCheck { fe, assumed, sets })
}

impl CrossCheck {
    /// Relative gap (f_AM − f_FE)/f_FE of mode k at p shapes.
    pub fn gap(&self, p: usize, k: usize) -> f64 {
        (self.assumed[p - 1][k] - self.fe[k]) / self.fe[k]
    }

    /// Markdown table of the first `modes` frequencies: FE, then the assumed-mode
    /// frequency and relative gap for each p.
    pub fn table(&self, modes: usize) -> String {
        let mut s = String::from("| mode | FE [Hz] |");
        for p in 1..=self.assumed.len() {
            let _ = write!(s, " p = {p} |");
        }
        s += "\n|---:|---:|";
        for _ in 0..self.assumed.len() {
            s += "---:|";
        }
        s.push('\n');
        for k in 0..modes.min(self.fe.len()) {
            let _ = write!(s, "| {} | {:.3} |", k + 1, self.fe[k]);
            for p in 1..=self.assumed.len() {
                if k < self.assumed[p - 1].len() {
                    let _ = write!(
                        s,
                        " {:.3} ({:+.1e}) |",
                        self.assumed[p - 1][k],
                        self.gap(p, k)
                    );
                } else {
                    s += " |";
                }
            }
            s.push('\n');
        }
        s
    }
}
