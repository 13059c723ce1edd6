//! The `pkm` command-line tool: one function per command, returning the text to print.

pub mod args;
mod bench;
mod bench_linearized;
mod cell;
mod fe;
mod fmu;
mod frf;
mod link;
mod lobes;
mod machine;
pub mod ssp;
mod workspace;

use args::Args;
use pkm_core::error::{Error, Result};

/// Usage text.
pub const USAGE: &str = "\
pkm: PKM-Flex, vibration model of a flexible-link 3-PPRS machine tool

usage: pkm <command> [options]

commands:
  link-modes [--mass-ratio R | --platform-mass KG] [--E PA] [--tip-inertia KGM2]
             [--modes P] [--json]
      first P single-link frequencies (Hz) of every shape family (Rayleigh-Ritz with
      the family's first P shapes) and the finite-element reference per base.
      Defaults: Table 1 (E = 205 GPa, platform 0.158 kg, J = 0), P = 2.
  sweep [--from R0 --to R1 --points N] [--E PA] [--tip-inertia KGM2] --out DIR
      frequency from the first and second shape of every family against r
      (Figs. 5-6): DIR/link_sweep.csv, DIR/fig5_out_of_plane.png, DIR/fig6_in_plane.png.
      Defaults: r = 1/300 .. 50, 61 points.
  recommend [--mass-ratio R | --platform-mass KG] [--E PA] [--tip-inertia KGM2] [--json]
      the recommended shapes of Table 2 for r, with the paper's error figures and our
      single-link numbers.
  machine-modes [machine options] [--json]
      linearised natural frequencies (Hz) of the whole machine at q0 (static
      equilibrium), actuators locked and with the servo, with each mode's kind.
  frf [machine options] [--servo on|off] [--kp-theta X --kd-theta X --kp-d X --kd-d X]
      [--from HZ --to HZ --points N] [--spacing log|linear] [--cutoff HZ] [--residual]
      [--json] [--out DIR]
      tool-point receptance G = X_tool/F_tool (3x3, m/N, frame {O}) of the total tooltip
      deviation, linearised at q0 (static equilibrium): G(0), the tool-point modes (f_n,
      zeta, modal stiffness per direction for a lobe program) and the real state-space
      model of the modes up to --cutoff (default --to; --residual adds the static
      residual of the others as D); DIR/frf.csv and DIR/frf.png with --out. Servo off:
      actuators locked (link elasticity alone). Default 10 Hz .. 5 kHz, 2000 points, log.
  lobes (--modes-x f:zeta:k[,f:zeta:k...] [--modes-y ...] [--modes-z ...]
         | --machine [machine options] [--servo on|off] [--cutoff HZ])
        [--teeth N] [--diameter M] [--helix DEG] [--immersion A] [--up|--down]
        [--feed-angle DEG] [--kt N/M2] [--kr N/M2] [--ka N/M2] [--rpm FROM:TO:COUNT]
        [--method sd|fd] [--steps M] [--depth-max M] [--threads T]
        [--multiplier-at DEPTH] [--json] [--out DIR]
      chatter stability lobes a_lim(n) of a tool-point structure (modes per direction:
      Hz : damping ratio : modal stiffness N/m; or --machine: the machine linearised at
      --pose, all modes up to --cutoff, default 5000 Hz, x, y, z coupled, as pkm frf) by
      the zero-order approximation and by
      semi- (sd, default) or full (fd) discretisation with M steps per tooth period
      (default 40), lowest critical depth up to --depth-max (default 0.01 m), chatter
      frequency and kind (hopf/flip); DIR/lobes.csv and DIR/lobes.png with --out;
      --multiplier-at also reports the critical Floquet multiplier at that depth.
      Defaults: N = 2, D = 2 mm, straight flutes, slotting (A = a_e/D = 1), down-milling,
      feed along x, Al7075 K_tc, K_rc, K_ac (MILLING.md), 5000:25000:401 rpm.
  workspace-map [machine options] [--servo on|off] [--x FROM:TO:N] [--y FROM:TO:N]
                [--plane-z Z | --box --z FROM:TO:N] [--frequencies K]
                [--from HZ --to HZ --points N] [--cutoff HZ] [--no-lobes]
                [cut options of lobes] [--rpm FROM:TO:COUNT] [--threads T] [--json] [--out DIR]
      the machine over a grid of tool positions (offsets in m from the rigid tooltip at
      q0, platform at its q0 orientation; rigid inverse kinematics, unreachable points
      marked): the K (default 3) lowest natural frequencies locked and with the servo,
      static tool stiffness 1/G_jj(0), peak |G_jj| on the FRF grid (default that of frf)
      and the lowest critical depth of lobes for the cut (default 5000:25000:21 rpm);
      DIR/workspace.csv and heat maps (f_servo, f_locked, stiffness, peak_compliance,
      a_lim .png) with --out. Defaults: the single point 0, plane z = 0, all cores.
  simulate [machine options] [--case 1a|1b|1c|2a|2b|2c]
           [--compare-out-of-plane S] [--compare-in-plane S]
           [--method radau|linearized|auto] [--refresh-distance D] [--rtol X] [--atol X]
           [--max-step S]
           [--stop S] [--step S] [--pulse-width S]
           --out DIR
      the paper's experiment: impulse (1, 1, 10) N at the tooltip at t = 0.01 s
      (rectangular, 0.1 ms), outputs every 1e-5 s to 0.05 s: DIR/case1.csv
      (and case2.csv with --compare-* or --case) and DIR/tooltip.png.
      --case runs a set of Table 3 (1a r=1/300, 1b r=2/3, 1c r=50) or Table 4
      (2a, 2b, 2c) against its reference.
  cross-check [machine options] [--show K]
      the assumed-mode whole-machine frequencies (actuators locked) for p = 1..6
      against the axially rigid finite-element model, as a Markdown table.
  bench [--max-modes P] [--quick]
      cost of one right-hand side and one Jacobian for p = 1..P, and the throughput
      of the paper's experiment (simulated seconds per wall-clock second).
  fe-modes [--pose T1,T2,T3,D1,D2,D3] [--elements N] [--mass-ratio R | --platform-mass KG]
           [--E PA] [--axially-rigid] [--servo] [--modes K] [--json]
      natural frequencies (Hz) of the whole machine from its finite-element model (links
      as 3D frame elements, rigid platform, joints as constraints), each mode classified
      by strain energy (in-plane / out-of-plane bending, axial, torsion, servo) and link.
      Pose in degrees and m, default q_a0 = 30,140,280,0.164,0.163,0.163; actuators
      locked unless --servo (FMU default springs); Table 1 (E = 205 GPa, platform
      0.158 kg); 16 elements per link; K = 12 modes.
  fe-convergence [--pose ...] [--elements N1,N2,...] [--mass-ratio R | --platform-mass KG]
                 [--E PA] [--axially-rigid] [--servo] [--modes K] [--json]
      the first K whole-machine frequencies for each mesh (default 2,4,8,16,32 elements
      per link), their change to the finest mesh and the observed order of convergence.
  shape-study [--from R0 --to R1 --points N] [--E PA] [--elements N] [--pose ...] --out DIR
      the shape-function study (Figs. 5-6, Table 2) against the whole-machine FE model:
      DIR/shape_study.csv, DIR/shape_study_out_of_plane.png, DIR/shape_study_in_plane.png,
      DIR/table2.md (our Table 2 beside the paper's). Defaults: r = 1/300 .. 50,
      61 points, E = 200 GPa (the paper's study), 16 elements per link.
  bench-linearized [--quick] [--milling-duration S] [--reference-duration-p6 S]
      radau and linearized side by side: the paper's experiment (h = 1e-4, 1e-5) and a
      milling-like load (F_tool at 400 Hz tooth passing, 1 s; p = 6: 0.1 s) at p = 2
      and 6, real-time factors and errors against Radau at rtol 1e-10; and the range
      of the linearized method (slider force against error and indicator).
  bench-cell [--stop S] [--step H] [--depth MM] [--speed RPM] [--lib PATH]
             [--milling-lib PATH] [--method linearized|radau|both]
      the milling cell (PkmFlex.so + MillingForce.so through their C API, our fixed-step
      master): simulated seconds per wall second for both solver methods and both holds
      of the force. Defaults: 0.05 s, h = 1e-5 s, 0.05 mm at 30000 rpm.
  package-fmu [--lib PATH] [--out PATH] [--no-plot] [--milling-lib PATH] [--milling-out PATH]
      writes the FMI 2.0 Co-Simulation FMUs (default target/fmu/PkmFlex.fmu and
      target/fmu/MillingForce.fmu next to this executable's target/release) from their
      cdylibs (default target/release/libpkm_flex.so and libmilling_force.so: run
      `cargo build --release` first), with documentation/index.html and, for PkmFlex,
      a plot of the default experiment.
  package-ssp [--fmu-dir DIR] [--out PATH] [--depth M] [--speed RPM] [--stop S] [--step S]
      writes the milling cell (MILLING.md Sec. 5) as SSP 1.0, DIR/MillingCell.ssp (default
      DIR: target/fmu next to this executable's target/release), from DIR/PkmFlex.fmu
      and DIR/MillingForce.fmu: MillingForce.F_tool -> PkmFlex.F_tool, PkmFlex
      tool.deviation -> MillingForce.dr, damping.zeta = 0.02, solver.method = 2
      (linearized), the MillingForce defaults, a_p = M (default 0.1 mm), and a
      DefaultExperiment 0 to S = 0.1 s with a fixed step of 1e-5 s (OSP annotation).
  plot-tooltip --csv FILE --out PNG [--label TEXT]
      PNG of the elastic tooltip response tool.dr - tool.dr(0) from a CSV with the
      columns time, tool.dr[1], tool.dr[2], tool.dr[3] (e.g. written from fmpy).
  bench-fmu [--stop S] [--repeat N] [--method radau|linearized|auto|all]
      cost of fmi2DoStep through the C API at h = 1e-5 and 1e-4 (the paper's impulse,
      0 to S = 0.02 s, best of N = 3), for one solver method or all (default); also
      without the first step (where the propagator or Jacobian is set up): the steady cost.
  help
      this text.

machine options:
  --mass-ratio R | --platform-mass KG   (default: Table 1, 0.158 kg, r = 0.3316)
  --modes P (1..6, default 2)   --E PA   --zeta Z (modal damping, default 0)
  --out-of-plane S, --in-plane S: recommended (default), a family (fixed-mass) or a
      set (fixed-mass:1,fixed-pinned:1)
  --tip-inertia zero|platform   --pose θ1,θ2,θ3,d1,d2,d3 (deg, m; default q_a0)
  --no-servo   --undeformed-start (q_f0 = 0 instead of the static deflection)
";

/// Runs `pkm` with the arguments after the program name; returns the text to print.
pub fn run(argv: &[String]) -> Result<String> {
    let Some((cmd, rest)) = argv.split_first() else {
        return Ok(USAGE.to_string());
    };
    let flags = ["--json", "--axially-rigid", "--servo"];
    let machine_flags = ["--json", "--no-servo", "--undeformed-start"];
    match cmd.as_str() {
        "help" | "--help" | "-h" => Ok(USAGE.to_string()),
        "link-modes" => link::link_modes_cmd(Args::parse(rest, &flags)?),
        "sweep" => link::sweep_cmd(Args::parse(rest, &flags)?),
        "recommend" => link::recommend_cmd(Args::parse(rest, &flags)?),
        "machine-modes" => machine::machine_modes_cmd(Args::parse(rest, &machine_flags)?),
        "lobes" => lobes::lobes_cmd(Args::parse(rest, &lobes::FLAGS)?),
        "frf" => frf::frf_cmd(Args::parse(
            rest,
            &["--json", "--no-servo", "--undeformed-start", "--residual"],
        )?),
        "workspace-map" => workspace::workspace_map_cmd(Args::parse(rest, &workspace::FLAGS)?),
        "simulate" => machine::simulate_cmd(Args::parse(rest, &machine_flags)?),
        "bench" => bench::bench_cmd(Args::parse(rest, &["--quick"])?),
        "bench-linearized" => {
            bench_linearized::bench_linearized_cmd(Args::parse(rest, &["--quick"])?)
        }
        "cross-check" => machine::cross_check_cmd(Args::parse(rest, &machine_flags)?),
        "fe-modes" => fe::fe_modes_cmd(Args::parse(rest, &flags)?),
        "fe-convergence" => fe::fe_convergence_cmd(Args::parse(rest, &flags)?),
        "shape-study" => fe::shape_study_cmd(Args::parse(rest, &flags)?),
        "plot-tooltip" => fmu::plot_tooltip_cmd(Args::parse(rest, &[])?),
        "bench-fmu" => fmu::bench_fmu_cmd(Args::parse(rest, &[])?),
        "bench-cell" => cell::bench_cell_cmd(Args::parse(rest, &[])?),
        "package-fmu" => fmu::package_fmu_cmd(Args::parse(rest, &["--no-plot"])?),
        "package-ssp" => ssp::package_ssp_cmd(Args::parse(rest, &[])?),
        other => Err(Error::parameter(
            "command",
            format!("'{other}'"),
            "unknown; run `pkm help` for the list",
        )),
    }
}
