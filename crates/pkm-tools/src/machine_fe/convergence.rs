//! `pkm fe-convergence`: the machine's frequencies against the number of frame
//! elements per link. With nested meshes (each a refinement of the previous) the
//! discrete spaces are nested and every frequency falls monotonically (conforming
//! elements, consistent mass); the observed order from three successive meshes,
//! p = log2((f_n − f_2n)/(f_2n − f_4n)), is 4 for the Hermite bending elements and 2
//! where the linear axial elements carry energy.

use super::classify::ModeKind;
use super::model::{MachineFe, MachineFeOptions};
use pkm_core::error::{Error, Result};
use pkm_core::mechanism::ACTUATED;
use serde::Serialize;
use std::fmt::Write as _;

/// The frequencies of the first modes per mesh.
#[derive(Debug, Clone, Serialize)]
pub struct Convergence {
    /// Elements per link of each mesh, ascending.
    pub elements: Vec<usize>,
    /// `frequencies[m][k]`: mode k+1 on mesh m (Hz).
    pub frequencies: Vec<Vec<f64>>,
    /// Kind and dominant link of each mode on the finest mesh.
    pub kinds: Vec<(ModeKind, usize)>,
}

/// Solves the machine on every mesh in `meshes` (ascending, at least two) and keeps
/// the first `modes` frequencies.
pub fn convergence(
    q_a: &[f64; ACTUATED],
    options: &MachineFeOptions,
    meshes: &[usize],
    modes: usize,
) -> Result<Convergence> {
    if meshes.len() < 2 || meshes.windows(2).any(|w| w[1] <= w[0]) {
        return Err(Error::parameter(
            "--elements",
            format!("{meshes:?}"),
            "needs at least two meshes in ascending order",
        ));
    }
    if modes == 0 {
        return Err(Error::parameter("--modes", modes, "must be at least 1"));
    }
    let mut frequencies = Vec::new();
    let mut kinds = Vec::new();
    for &n in meshes {
        let opts = MachineFeOptions {
            elements: n,
            ..*options
        };
        let sol = MachineFe::new(q_a, &opts)?.solve()?;
        if sol.modes.len() < modes {
            return Err(Error::parameter(
                "--elements",
                n,
                format!("too coarse to resolve {modes} modes"),
            ));
        }
        frequencies.push(sol.frequencies_hz()[..modes].to_vec());
        kinds = sol.modes[..modes]
            .iter()
            .map(|m| (m.class.kind, m.class.link))
            .collect();
    }
    Ok(Convergence {
        elements: meshes.to_vec(),
        frequencies,
        kinds,
    })
}

impl Convergence {
    /// Relative difference of mode k on mesh m to the finest mesh.
    pub fn relative_change(&self, m: usize, k: usize) -> f64 {
        let fine = self.frequencies[self.elements.len() - 1][k];
        (self.frequencies[m][k] - fine) / fine
    }

    /// Observed order of mode k from meshes m, m+1, m+2 (meaningful for meshes doubling
    /// in size); `None` where the differences are below 1e-7 of the frequency, where
    /// the eigen solver's round-off would decide the ratio.
    pub fn observed_order(&self, m: usize, k: usize) -> Option<f64> {
        let f = |i: usize| self.frequencies[i][k];
        let (d1, d2) = (f(m) - f(m + 1), f(m + 1) - f(m + 2));
        let ratio = self.elements[m + 1] as f64 / self.elements[m] as f64;
        let tiny = 1e-7 * f(m + 2).abs();
        (d1.abs() > tiny && d2.abs() > tiny && d1 / d2 > 0.0).then(|| (d1 / d2).ln() / ratio.ln())
    }

    /// A plain-text table: frequency per mesh, the relative change to the finest mesh,
    /// and the observed order of the last three meshes.
    pub fn table(&self) -> String {
        let nm = self.elements.len();
        let mut s = String::from("mode  kind            ");
        for n in &self.elements {
            let _ = write!(s, "{:>14}", format!("n = {n}"));
        }
        s += "   order\n";
        for k in 0..self.kinds.len() {
            let (kind, link) = self.kinds[k];
            let _ = write!(s, "{:>4}  {:<16}", k + 1, format!("{kind} L{link}"));
            for m in 0..nm {
                let _ = write!(s, "{:>14.4}", self.frequencies[m][k]);
            }
            match (nm >= 3).then(|| self.observed_order(nm - 3, k)).flatten() {
                Some(p) => {
                    let _ = write!(s, "{p:>8.2}");
                }
                None => s += "       -",
            }
            s.push('\n');
            let _ = write!(s, "{:>4}  {:<16}", "", "  rel. change");
            for m in 0..nm {
                let _ = write!(s, "{:>14.2e}", self.relative_change(m, k));
            }
            s.push('\n');
        }
        s += "\nrel. change: (f_n - f_finest)/f_finest; order: log2 of the ratio of successive \
              differences of the three finest meshes (4 for Hermite bending, 2 for linear axial).\n";
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::machine_fe::model::paper_pose;

    #[test]
    fn axially_rigid_bending_converges_at_fourth_order() {
        let o = MachineFeOptions {
            axially_rigid: true,
            ..MachineFeOptions::default()
        };
        let c = convergence(&paper_pose(), &o, &[2, 4, 8, 16], 12).unwrap();
        assert_eq!(c.frequencies.len(), 4);
        let mut orders = 0;
        for k in 0..12 {
            if let Some(p) = c.observed_order(1, k) {
                assert!((3.5..4.6).contains(&p), "mode {}: order {p}", k + 1);
                orders += 1;
            }
            assert_eq!(c.relative_change(3, k), 0.0);
            assert!(c.relative_change(0, k) >= 0.0);
        }
        assert!(orders >= 6, "{orders}");
        let t = c.table();
        assert!(t.contains("n = 16") && t.contains("rel. change"));
    }

    #[test]
    fn bad_meshes_are_refused() {
        let o = MachineFeOptions::default();
        let q = paper_pose();
        assert!(convergence(&q, &o, &[4], 3).is_err());
        assert!(convergence(&q, &o, &[8, 4], 3).is_err());
        assert!(convergence(&q, &o, &[2, 4], 0).is_err());
        let e = convergence(&q, &o, &[1, 2], 1000).unwrap_err().to_string();
        assert!(e.contains("--elements"), "{e}");
    }
}
