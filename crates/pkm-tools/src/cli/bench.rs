//! `pkm bench`: cost of one right-hand side and one Jacobian of the machine ODE for
//! p = 1..6, and the throughput of the paper's experiment (simulated seconds per
//! wall-clock second) at rtol 1e-6.
//!
//! The right-hand side is timed twice: at a new q each call (q_a moves by ±1e-9 from one
//! call to the next, as between the stages of a step: a miss of the configuration cache,
//! forward kinematics from its anchor and the whole of eq. 18), and at the same q with a
//! new u (the cache's hit: the force part alone, as at the start of a step after the
//! outputs and in the u-columns of a finite-difference Jacobian).

use super::args::Args;
use pkm_core::dynamics::{Loads, MachineModel, MachineParameters};
use pkm_core::error::{Error, Result};
use pkm_core::simulation::SolverOptions;
use pkm_core::simulation::experiment::{ImpulseExperiment, run};
use std::fmt::Write as _;
use std::time::Instant;

/// Median of `reps` timings of `f` (seconds per call), each timing `inner` calls.
fn time_it(reps: usize, inner: usize, mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..inner {
                f();
            }
            t.elapsed().as_secs_f64() / inner as f64
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[reps / 2]
}

/// Which coordinate the timing loop of [`rhs_cost`] moves from call to call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Moving {
    /// q_a[0] (every call a new configuration).
    Configuration,
    /// u[0] (the configuration stays).
    Speed,
}

/// Cost (s) of one acceleration evaluation for p shapes with `moving` changing by ±1e-9
/// from call to call.
pub fn rhs_cost(p: usize, moving: Moving) -> Result<f64> {
    let model = MachineModel::new(MachineParameters {
        modes: p,
        ..Default::default()
    })?;
    let n = model.dofs();
    let mut q = model.configuration(&vec![1e-7; n - 6]);
    let mut u: Vec<f64> = (0..n).map(|k| 1e-3 * (k as f64).sin()).collect();
    let mut dep = model.mechanism.initial_guess(&q);
    model.mechanism.forward(&q, &mut dep)?;
    let mut ws = model.workspace();
    let mut udot = vec![0.0; n];
    let loads = Loads::default();
    let mut k = 0usize;
    let mut err = None;
    let t = time_it(7, 400, || {
        k += 1;
        let step = 1e-9 * if k.is_multiple_of(2) { 1.0 } else { -1.0 };
        match moving {
            Moving::Configuration => q[0] += step,
            Moving::Speed => u[0] += step,
        }
        if let Err(e) = model.accelerations(&q, &u, &loads, &mut dep, &mut ws, &mut udot) {
            err = Some(e);
        }
    });
    match err {
        Some(e) => Err(e),
        None => Ok(t),
    }
}

/// `pkm bench`.
pub fn bench_cmd(mut args: Args) -> Result<String> {
    let max_p = args.take::<usize>("--max-modes")?.unwrap_or(6);
    let quick = args.flag("--quick");
    args.finish()?;
    if !(1..=6).contains(&max_p) {
        return Err(Error::parameter("--max-modes", max_p, "must be in 1..=6"));
    }
    let mut s = String::from(
        "machine ODE cost (one core; median of 7 runs)\n\
         p   n_state   rhs [us]   same q, new u [us]   jacobian (FD: n/2 of each) [us]\n",
    );
    let mut base = None;
    for p in 1..=max_p {
        let c = rhs_cost(p, Moving::Configuration)?;
        let same_q = rhs_cost(p, Moving::Speed)?;
        let n = 2 * (6 + 6 * p);
        let b = *base.get_or_insert(c);
        let _ = writeln!(
            s,
            "{p:<3} {n:>7} {:>10.2} {:>14.2} {:>20.1}   (rhs x{:.2} of p = 1)",
            c * 1e6,
            same_q * 1e6,
            (c + same_q) * 1e6 * (n / 2) as f64,
            c / b
        );
    }
    let exp = ImpulseExperiment {
        stop: if quick { 0.02 } else { 0.05 },
        ..ImpulseExperiment::default()
    };
    let _ = writeln!(
        s,
        "\npaper experiment (impulse at t = 0.01 s, outputs every {} s to {} s), rtol 1e-6, atol 1e-10",
        exp.step, exp.stop
    );
    s += "p   wall [s]   simulated/wall   steps   rhs      jacobians\n";
    for p in [1, 2, 4, 6].into_iter().filter(|p| *p <= max_p) {
        let model = MachineModel::new(MachineParameters {
            modes: p,
            ..Default::default()
        })?;
        let t = Instant::now();
        let r = run(model, SolverOptions::default(), &exp)?;
        let wall = t.elapsed().as_secs_f64();
        let _ = writeln!(
            s,
            "{p:<3} {wall:>8.3} {:>14.3}x {:>7} {:>8} {:>6}",
            exp.stop / wall,
            r.stats.steps,
            r.stats.rhs_evals,
            r.stats.jac_evals
        );
    }
    s += "\nsimulated/wall > 1 is faster than real time.\n";
    Ok(s)
}
