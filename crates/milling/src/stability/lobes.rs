//! Stability lobe diagrams: the critical depth a_lim(n) over a speed grid by the
//! zero-order approximation and by a discretisation, with the chatter frequency and
//! kind.
//!
//! Depth search of the discretisation at one speed (the lowest critical depth, not
//! only the first sign change found): ln ρ(a) is evaluated on the grid
//! a_i = i a_max / J, i = 1…J, upwards until the first unstable point (points with
//! ρ < 0.97 stop the squaring early with a certified bound). Below it, any interior
//! local maximum of ρ above 0.97 is searched (golden section) for an unstable island
//! that the grid stepped over. The lowest bracket [stable, unstable] is then refined by
//! the Illinois variant of regula falsi on ln ρ(a) to |Δa| ≤ tol·a, and the critical
//! multiplier evaluated at the root.

use super::cut::Cut;
use super::discretization::{ChatterKind, DiscretizationMethod, FloquetModel};
use super::structure::ToolPointStructure;
use super::zoa::zoa_lobes;
use super::{Result, StabilityError, require_positive};
use serde::{Deserialize, Serialize};

/// Which method produced a lobe curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LobeMethod {
    /// Zero-order approximation.
    Zoa,
    /// Semi-discretisation.
    Sd,
    /// Full discretisation.
    Fd,
}

impl LobeMethod {
    /// `zoa`, `sd` or `fd`.
    pub fn name(&self) -> &'static str {
        match self {
            LobeMethod::Zoa => "zoa",
            LobeMethod::Sd => "sd",
            LobeMethod::Fd => "fd",
        }
    }
}

impl From<DiscretizationMethod> for LobeMethod {
    fn from(m: DiscretizationMethod) -> Self {
        match m {
            DiscretizationMethod::Semi => LobeMethod::Sd,
            DiscretizationMethod::Full => LobeMethod::Fd,
        }
    }
}

/// The lobes of one method over a speed grid. `a_lim_m` and `chatter_hz` are `None`
/// (kind `Stable`) where the cut is stable up to the largest depth searched.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LobeCurve {
    /// The method.
    pub method: LobeMethod,
    /// Spindle speeds (rpm).
    pub rpm: Vec<f64>,
    /// Critical depth a_lim (m).
    pub a_lim_m: Vec<Option<f64>>,
    /// Chatter frequency at a_lim (Hz).
    pub chatter_hz: Vec<Option<f64>>,
    /// Kind of the instability at a_lim.
    pub kind: Vec<ChatterKind>,
}

/// Options of a diagram.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LobesOptions {
    /// The discretisation.
    pub method: DiscretizationMethod,
    /// Steps m per tooth period.
    pub steps: usize,
    /// Largest depth searched (m).
    pub depth_max_m: f64,
    /// Points J of the depth grid of the search.
    pub depth_grid: usize,
    /// Relative tolerance of a_lim.
    pub rel_tol: f64,
    /// Threads over the speeds (1: this thread only); the result does not depend on it.
    pub threads: usize,
}

impl Default for LobesOptions {
    /// Semi-discretisation, m = 40, depths to 10 mm, J = 20, tolerance 1e-3 (below the
    /// discretisation error at m = 40, about 1 %), one thread.
    fn default() -> Self {
        LobesOptions {
            method: DiscretizationMethod::Semi,
            steps: 40,
            depth_max_m: 0.01,
            depth_grid: 20,
            rel_tol: 1e-3,
            threads: 1,
        }
    }
}

impl LobesOptions {
    /// Checks m ≥ 1, a_max > 0, J ≥ 1, tol ∈ (0, 0.5) and threads ≥ 1.
    pub fn validate(&self) -> Result<()> {
        if self.steps < 1 {
            return Err(StabilityError::parameter(
                "steps",
                self.steps,
                "must be >= 1",
            ));
        }
        require_positive("depth_max_m", self.depth_max_m)?;
        if self.depth_grid < 1 {
            return Err(StabilityError::parameter(
                "depth_grid",
                self.depth_grid,
                "must be >= 1",
            ));
        }
        if self.threads < 1 {
            return Err(StabilityError::parameter(
                "threads",
                self.threads,
                "must be >= 1",
            ));
        }
        if !(self.rel_tol > 0.0 && self.rel_tol < 0.5) {
            return Err(StabilityError::parameter(
                "rel_tol",
                self.rel_tol,
                "must be in (0, 0.5)",
            ));
        }
        Ok(())
    }
}

/// Both methods over the same speeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StabilityDiagram {
    /// Zero-order approximation.
    pub zoa: LobeCurve,
    /// The discretisation of [`LobesOptions::method`].
    pub discretization: LobeCurve,
}

/// `count` speeds from `from` to `to` (rpm), evenly spaced; `count` = 1 needs
/// `from` = `to`.
pub fn rpm_grid(from: f64, to: f64, count: usize) -> Result<Vec<f64>> {
    let text = format!("{from}:{to}:{count}");
    if !(from.is_finite() && to.is_finite() && from > 0.0 && to > 0.0) {
        return Err(StabilityError::parameter(
            "rpm",
            text,
            "speeds must be finite and > 0",
        ));
    }
    if count == 0 {
        return Err(StabilityError::parameter(
            "rpm",
            text,
            "the count must be >= 1",
        ));
    }
    if count == 1 {
        return if from == to {
            Ok(vec![from])
        } else {
            Err(StabilityError::parameter(
                "rpm",
                text,
                "one speed needs FROM = TO",
            ))
        };
    }
    if to <= from {
        return Err(StabilityError::parameter("rpm", text, "needs TO > FROM"));
    }
    Ok((0..count)
        .map(|i| from + (to - from) * i as f64 / (count - 1) as f64)
        .collect())
}

fn check_speeds(rpm: &[f64]) -> Result<()> {
    if rpm.is_empty() {
        return Err(StabilityError::parameter(
            "rpm",
            "(empty)",
            "needs at least one speed",
        ));
    }
    for (i, &n) in rpm.iter().enumerate() {
        require_positive(&format!("rpm[{i}]"), n)?;
    }
    Ok(())
}

/// The critical depth at one speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthResult {
    /// a_lim (m), `None` if stable up to the largest depth.
    pub a_lim_m: Option<f64>,
    /// Chatter frequency (Hz).
    pub chatter_hz: Option<f64>,
    /// Kind.
    pub kind: ChatterKind,
    /// Number of monodromy evaluations used.
    pub evaluations: usize,
}

/// ρ below this stops the squaring early in the grid phase.
const GRID_STOP: f64 = -0.030_459_207_484_708_574; // ln 0.97

/// The lowest critical depth of `model` at its current speed (see the module docs).
pub fn critical_depth(model: &mut FloquetModel, opts: &LobesOptions) -> DepthResult {
    let mut evaluations = 0;
    let f0 = model.log_spectral_radius_at_zero_depth();
    if f0 >= -1e-12 {
        // The structure alone does not decay (an undamped mode).
        return DepthResult {
            a_lim_m: Some(0.0),
            chatter_hz: Some(model.least_damped_pole_rad_s() / (2.0 * std::f64::consts::PI)),
            kind: ChatterKind::Hopf,
            evaluations,
        };
    }
    if model.delayed_outputs() == 0 {
        return stable(evaluations);
    }
    let amax = opts.depth_max_m;
    let j = opts.depth_grid;
    let mut eval = |a: f64, stop: f64, count: &mut usize| {
        *count += 1;
        let f = model.log_spectral_radius(a, stop);
        if f.is_nan() { f64::INFINITY } else { f }
    };
    let mut grid: Vec<(f64, f64)> = vec![(0.0, f0)];
    let mut unstable = None;
    for i in 1..=j {
        let a = amax * i as f64 / j as f64;
        let f = eval(a, GRID_STOP, &mut evaluations);
        grid.push((a, f));
        if f >= 0.0 {
            unstable = Some(i);
            break;
        }
    }
    // An unstable island stepped over by the grid: interior local maxima near ρ = 1.
    let last = unstable.unwrap_or(grid.len() - 1);
    let mut bracket: Option<((f64, f64), (f64, f64))> = None;
    for i in 1..last {
        let f = grid[i].1;
        if f > GRID_STOP
            && f >= grid[i - 1].1
            && f >= grid[i + 1].1
            && let Some(hi) = golden_max(&mut eval, grid[i - 1].0, grid[i + 1].0, &mut evaluations)
        {
            bracket = Some((grid[i - 1], hi));
            break;
        }
    }
    if bracket.is_none()
        && let Some(i) = unstable
    {
        bracket = Some((grid[i - 1], grid[i]));
    }
    let Some((mut lo, mut hi)) = bracket else {
        return stable(evaluations);
    };
    // (An early-stopped lower end keeps its bound: the bracket is what matters.)
    // Illinois (modified regula falsi) on ln ρ(a).
    let mut side = 0;
    for _ in 0..100 {
        if hi.0 - lo.0 <= opts.rel_tol * hi.0 {
            break;
        }
        let mut a = if hi.1.is_finite() && lo.1.is_finite() && hi.1 > lo.1 {
            lo.0 - lo.1 * (hi.0 - lo.0) / (hi.1 - lo.1)
        } else {
            0.5 * (lo.0 + hi.0)
        };
        let span = hi.0 - lo.0;
        a = a.clamp(lo.0 + 0.01 * span, hi.0 - 0.01 * span);
        let f = eval(a, f64::NEG_INFINITY, &mut evaluations);
        if f >= 0.0 {
            hi = (a, f);
            if side == 1 {
                lo.1 *= 0.5;
            }
            side = 1;
        } else {
            lo = (a, f);
            if side == -1 {
                hi.1 *= 0.5;
            }
            side = -1;
        }
    }
    let root = 0.5 * (lo.0 + hi.0);
    let cm = model.critical_multiplier_near(root, opts.rel_tol);
    DepthResult {
        a_lim_m: Some(root),
        chatter_hz: Some(cm.chatter_hz),
        kind: cm.kind,
        evaluations,
    }
}

fn stable(evaluations: usize) -> DepthResult {
    DepthResult {
        a_lim_m: None,
        chatter_hz: None,
        kind: ChatterKind::Stable,
        evaluations,
    }
}

/// Golden-section search for max ln ρ on [a, b]; returns the first point found with
/// ln ρ ≥ 0, if any.
fn golden_max(
    eval: &mut impl FnMut(f64, f64, &mut usize) -> f64,
    mut a: f64,
    mut b: f64,
    count: &mut usize,
) -> Option<(f64, f64)> {
    let g = 0.618_033_988_749_894_9;
    let mut x1 = b - g * (b - a);
    let mut x2 = a + g * (b - a);
    let mut f1 = eval(x1, f64::NEG_INFINITY, count);
    let mut f2 = eval(x2, f64::NEG_INFINITY, count);
    for _ in 0..16 {
        if f1 >= 0.0 {
            return Some((x1, f1));
        }
        if f2 >= 0.0 {
            return Some((x2, f2));
        }
        if f1 > f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = eval(x1, f64::NEG_INFINITY, count);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = eval(x2, f64::NEG_INFINITY, count);
        }
    }
    None
}

/// The lobes of a discretisation at the speeds `rpm`.
pub fn discretization_lobes(
    structure: &ToolPointStructure,
    cut: &Cut,
    rpm: &[f64],
    opts: &LobesOptions,
) -> Result<LobeCurve> {
    opts.validate()?;
    check_speeds(rpm)?;
    let model = FloquetModel::new(structure, cut, opts.method, opts.steps)?;
    let run = |mut model: FloquetModel, speeds: &[f64]| -> Result<Vec<DepthResult>> {
        speeds
            .iter()
            .map(|&n| {
                model.set_speed(n)?;
                Ok(critical_depth(&mut model, opts))
            })
            .collect()
    };
    let threads = opts.threads.min(rpm.len()).max(1);
    let results: Vec<DepthResult> = if threads == 1 {
        run(model, rpm)?
    } else {
        let chunk = rpm.len().div_ceil(threads);
        let parts: Vec<Result<Vec<DepthResult>>> = std::thread::scope(|scope| {
            let handles: Vec<_> = rpm
                .chunks(chunk)
                .map(|speeds| {
                    let m = model.clone();
                    scope.spawn(move || run(m, speeds))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(StabilityError::Numerical("a lobes thread panicked".into()))
                    })
                })
                .collect()
        });
        let mut all = Vec::with_capacity(rpm.len());
        for p in parts {
            all.extend(p?);
        }
        all
    };
    Ok(LobeCurve {
        method: opts.method.into(),
        rpm: rpm.to_vec(),
        a_lim_m: results.iter().map(|d| d.a_lim_m).collect(),
        chatter_hz: results.iter().map(|d| d.chatter_hz).collect(),
        kind: results.iter().map(|d| d.kind).collect(),
    })
}

/// The zero-order lobes at the speeds `rpm` as a curve (kind Hopf; `None` above
/// `depth_max_m`).
pub fn zoa_curve(
    structure: &ToolPointStructure,
    cut: &Cut,
    rpm: &[f64],
    depth_max_m: f64,
) -> Result<LobeCurve> {
    check_speeds(rpm)?;
    require_positive("depth_max_m", depth_max_m)?;
    let pts = zoa_lobes(structure, cut, rpm, depth_max_m)?;
    Ok(LobeCurve {
        method: LobeMethod::Zoa,
        rpm: rpm.to_vec(),
        a_lim_m: pts.iter().map(|p| p.map(|p| p.a_lim_m)).collect(),
        chatter_hz: pts.iter().map(|p| p.map(|p| p.chatter_hz)).collect(),
        kind: pts
            .iter()
            .map(|p| {
                if p.is_some() {
                    ChatterKind::Hopf
                } else {
                    ChatterKind::Stable
                }
            })
            .collect(),
    })
}

/// The stability diagram of `structure` and `cut` at the speeds `rpm` by the
/// zero-order approximation and the discretisation of `opts` — the function a
/// structure source (modes, a machine model) calls.
pub fn stability_diagram(
    structure: &ToolPointStructure,
    cut: &Cut,
    rpm: &[f64],
    opts: &LobesOptions,
) -> Result<StabilityDiagram> {
    opts.validate()?;
    Ok(StabilityDiagram {
        zoa: zoa_curve(structure, cut, rpm, opts.depth_max_m)?,
        discretization: discretization_lobes(structure, cut, rpm, opts)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Threads split the speeds; every speed is computed alone, so the result is the
    /// same bit for bit.
    #[test]
    fn threads_do_not_change_the_result() {
        use crate::stability::structure::ModalParameters;
        let s = ToolPointStructure::from_modes(
            &[ModalParameters::new(922.0, 0.011, 1.34e6)],
            &[ModalParameters::new(1100.0, 0.02, 2e6)],
            &[],
        )
        .unwrap();
        let cut = Cut {
            radial_immersion: 0.3,
            ..Cut::default()
        };
        let rpm = rpm_grid(8000.0, 20000.0, 7).unwrap();
        let one = discretization_lobes(&s, &cut, &rpm, &LobesOptions::default()).unwrap();
        let three = discretization_lobes(
            &s,
            &cut,
            &rpm,
            &LobesOptions {
                threads: 3,
                ..LobesOptions::default()
            },
        )
        .unwrap();
        assert_eq!(one, three);
        assert!(one.a_lim_m.iter().all(|a| a.is_some()));
    }

    #[test]
    fn speed_grid_and_options_are_checked() {
        assert_eq!(
            rpm_grid(5000.0, 25000.0, 3).unwrap(),
            vec![5000.0, 15000.0, 25000.0]
        );
        assert_eq!(rpm_grid(9000.0, 9000.0, 1).unwrap(), vec![9000.0]);
        for (f, t, c) in [
            (5000.0, 1000.0, 10),
            (0.0, 1000.0, 10),
            (1000.0, 2000.0, 0),
            (1.0, 2.0, 1),
        ] {
            let e = rpm_grid(f, t, c).unwrap_err().to_string();
            assert!(e.contains("rpm"), "{e}");
        }
        let bad = LobesOptions {
            steps: 0,
            ..LobesOptions::default()
        };
        assert!(bad.validate().unwrap_err().to_string().contains("steps"));
        let bad = LobesOptions {
            depth_max_m: -1.0,
            ..LobesOptions::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("depth_max_m")
        );
    }
}
