//! Writing an experiment: CSV of every output at every communication point, a PNG of
//! the elastic tooltip response in the style of Figs. 7–8, and a text summary.

use crate::plot::{Chart, LineStyle, Series, write_png};
use pkm_core::dynamics::MachineParameters;
use pkm_core::error::Result;
use pkm_core::simulation::experiment::{ExperimentResult, ImpulseExperiment};
use pkm_core::simulation::outputs::Outputs;
use std::fmt::Write as _;
use std::path::Path;

/// One simulated configuration.
#[derive(Debug, Clone)]
pub struct SimulationCase {
    /// Legend label.
    pub label: String,
    /// Parameters.
    pub params: MachineParameters,
}

/// CSV header of [`csv_row`].
pub const CSV_HEADER: &str = "time_s,tool_r_x,tool_r_y,tool_r_z,tool_dr_x,tool_dr_y,tool_dr_z,\
tool_v_x,tool_v_y,tool_v_z,tool_a_x,tool_a_y,tool_a_z,theta_1,theta_2,theta_3,d_1,d_2,d_3,\
theta_dot_1,theta_dot_2,theta_dot_3,d_dot_1,d_dot_2,d_dot_3,phi_1,phi_2,phi_3,\
platform_r_x,platform_r_y,platform_r_z,platform_alpha,platform_beta,platform_gamma,\
energy_total,energy_kinetic,energy_potential";

/// One CSV row (full precision).
pub fn csv_row(t: f64, o: &Outputs) -> String {
    let mut s = format!("{t:.9e}");
    for v in o.to_array() {
        let _ = write!(s, ",{v:.16e}");
    }
    s
}

/// Peak-to-peak of the elastic tooltip response per axis after the pulse (m).
pub fn peak_to_peak(res: &ExperimentResult, after: f64) -> [f64; 3] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (t, o) in res.time.iter().zip(&res.outputs) {
        if *t >= after {
            for k in 0..3 {
                lo[k] = lo[k].min(o.tool_dr[k]);
                hi[k] = hi[k].max(o.tool_dr[k]);
            }
        }
    }
    [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
}

/// Writes `case<k>.csv` per case and `tooltip.png` into `dir`; returns a summary.
pub fn write_report(
    dir: &Path,
    cases: &[SimulationCase],
    results: &[(ExperimentResult, f64)],
    exp: &ImpulseExperiment,
) -> Result<String> {
    std::fs::create_dir_all(dir)?;
    let mut summary = format!(
        "impulse F = ({}, {}, {}) N at the tooltip, t = {} s, rectangular pulse of {} s; \
         outputs every {} s to t = {} s\n",
        exp.force[0], exp.force[1], exp.force[2], exp.start, exp.width, exp.step, exp.stop
    );
    let axes = ["x", "y", "z"];
    let mut charts: Vec<Chart> = axes
        .iter()
        .map(|a| {
            Chart::new(
                format!("elastic tooltip response, {a} (relative to t = 0)"),
                "time [ms]",
                format!("tool.dr_{a} − tool.dr_{a}(0) [µm]"),
            )
        })
        .collect();
    for (k, (case, (res, wall))) in cases.iter().zip(results).enumerate() {
        let path = dir.join(format!("case{}.csv", k + 1));
        let mut csv = String::from(CSV_HEADER);
        csv.push('\n');
        for (t, o) in res.time.iter().zip(&res.outputs) {
            csv += &csv_row(*t, o);
            csv.push('\n');
        }
        std::fs::write(&path, csv)?;
        let d0 = res.outputs[0].tool_dr;
        for (a, chart) in charts.iter_mut().enumerate() {
            let pts = res
                .time
                .iter()
                .zip(&res.outputs)
                .map(|(t, o)| (t * 1e3, (o.tool_dr[a] - d0[a]) * 1e6))
                .collect();
            let style = if k == 0 {
                LineStyle::Solid
            } else {
                LineStyle::Dashed
            };
            chart
                .series
                .push(Series::new(case.label.clone(), pts, style));
        }
        let pp = peak_to_peak(res, exp.start);
        if let Some(l) = &res.linearized {
            let _ = writeln!(
                summary,
                "  linearized: {} steps, {} linearisations, {} propagators, {} residual checks \
                 ({} above tolerance), last residual {:.2e}",
                l.steps, l.linearizations, l.propagators, l.checks, l.warnings, l.last_residual
            );
            for w in res.warnings.iter().take(3) {
                let _ = writeln!(summary, "  warning: {w}");
            }
        }
        let simulated = res.time.last().copied().unwrap_or(0.0);
        let _ = writeln!(
            summary,
            "case {}: {} (r = {:.6}, p = {})\n  peak-to-peak of tool.dr after the pulse: x {:.4} µm, y {:.4} µm, z {:.4} µm\n  \
             integrator: {} steps ({} rejected), {} rhs, {} Jacobians; {:.3} s wall for {} s simulated ({:.3}x real time)\n  wrote {}",
            k + 1,
            case.label,
            case.params.mass_ratio(),
            case.params.modes,
            pp[0] * 1e6,
            pp[1] * 1e6,
            pp[2] * 1e6,
            res.stats.steps,
            res.stats.rejected,
            res.stats.rhs_evals,
            res.stats.jac_evals,
            wall,
            simulated,
            simulated / wall,
            path.display()
        );
    }
    let png = dir.join("tooltip.png");
    write_png(&png, &charts, 1, (1100, 330))?;
    let _ = writeln!(summary, "wrote {}", png.display());
    Ok(summary)
}
