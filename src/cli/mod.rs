//! The `pkm` command-line tool: one function per command, returning the text to print.

pub mod args;
mod fe;
mod link;

use crate::error::{Error, Result};
use args::Args;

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
  help
      this text.
";

/// Runs `pkm` with the arguments after the program name; returns the text to print.
pub fn run(argv: &[String]) -> Result<String> {
    let Some((cmd, rest)) = argv.split_first() else {
        return Ok(USAGE.to_string());
    };
    let flags = ["--json", "--axially-rigid", "--servo"];
    match cmd.as_str() {
        "help" | "--help" | "-h" => Ok(USAGE.to_string()),
        "link-modes" => link::link_modes_cmd(Args::parse(rest, &flags)?),
        "sweep" => link::sweep_cmd(Args::parse(rest, &flags)?),
        "recommend" => link::recommend_cmd(Args::parse(rest, &flags)?),
        "fe-modes" => fe::fe_modes_cmd(Args::parse(rest, &flags)?),
        "fe-convergence" => fe::fe_convergence_cmd(Args::parse(rest, &flags)?),
        "shape-study" => fe::shape_study_cmd(Args::parse(rest, &flags)?),
        other => Err(Error::parameter(
            "command",
            format!("'{other}'"),
            "unknown; run `pkm help` for the list",
        )),
    }
}
