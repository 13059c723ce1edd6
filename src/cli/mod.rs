//! The `pkm` command-line tool: one function per command, returning the text to print.

pub mod args;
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
  help
      this text.
";

/// Runs `pkm` with the arguments after the program name; returns the text to print.
pub fn run(argv: &[String]) -> Result<String> {
    let Some((cmd, rest)) = argv.split_first() else {
        return Ok(USAGE.to_string());
    };
    let flags = ["--json"];
    match cmd.as_str() {
        "help" | "--help" | "-h" => Ok(USAGE.to_string()),
        "link-modes" => link::link_modes_cmd(Args::parse(rest, &flags)?),
        "sweep" => link::sweep_cmd(Args::parse(rest, &flags)?),
        "recommend" => link::recommend_cmd(Args::parse(rest, &flags)?),
        other => Err(Error::parameter(
            "command",
            format!("'{other}'"),
            "unknown; run `pkm help` for the list",
        )),
    }
}
