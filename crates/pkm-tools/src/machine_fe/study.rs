//! `pkm shape-study`: the paper's shape-function study (Sec. 4.2, Figs. 5–6, Table 2)
//! against our whole-machine finite-element model instead of ANSYS.
//!
//! For each mass ratio r (set through the platform mass, m_pf = 3 r m; its inertia
//! scales with it, same cylinder), the single-link sweep (`study::sweep`) gives the
//! frequency obtained from each shape alone (Rayleigh quotient with the tip mass
//! M = m_pf/3, J = 0), and the machine model at the pose gives the whole-machine modes
//! (actuators locked, axially flexible links, as an FEA of the structure would).
//!
//! **Matching rule.** The machine's modes are classified by strain energy
//! ([`super::classify`]); the modes of each kind come in groups of three (one per link,
//! coupled through the platform): the "k-th out-of-plane mode" of Table 2 is the k-th
//! group of three out-of-plane-dominated modes in ascending frequency, likewise
//! in-plane. A shape's error is against the member of the group nearest to its
//! frequency: 100 (f_shape − f_FE)/f_FE. Table 2's figure per range of r is the
//! maximum |error| over the swept r in the range; the recommended shape is the
//! candidate with the smallest maximum.
//!
//! Candidates (as in `pkm recommend`): the k-th shape of every family of the direction,
//! and for the second mode also the first shape of the families with a pinned or fixed
//! tip (Fig. 5(b)).

use super::classify::ModeKind;
use super::model::{FeModes, MachineFe, MachineFeOptions, paper_pose, pose_text};
use crate::plot::{LineStyle, Series, write_png};
use crate::study::paper::{STUDY_MODULUS, TABLE2};
use crate::study::sweep::{SweepData, SweepOptions, sweep};
use pkm_core::error::{Error, Result};
use pkm_core::link::EndCondition;
use pkm_core::link::LinkProperties;
use pkm_core::link::shape::{Direction, Family};
use pkm_core::link::shape_set::{RECOMMENDATION_SWITCH_RATIO, ShapeSpec};
use pkm_core::mechanism::ACTUATED;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Options of the study.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeStudyOptions {
    /// Smallest r.
    pub from: f64,
    /// Largest r.
    pub to: f64,
    /// Number of log-spaced r values.
    pub points: usize,
    /// The machine model (its link sets E; its platform mass is set per r).
    pub machine: MachineFeOptions,
    /// Pose q_a (rad, m).
    pub q_a: [f64; ACTUATED],
}

impl Default for ShapeStudyOptions {
    /// r = 1/300 .. 50, 61 points, E = 200 GPa (the paper's study), the paper's pose,
    /// default mesh.
    fn default() -> Self {
        let machine = MachineFeOptions {
            link: LinkProperties {
                youngs_modulus: STUDY_MODULUS,
                ..LinkProperties::TABLE1
            },
            ..MachineFeOptions::default()
        };
        ShapeStudyOptions {
            from: 1.0 / 300.0,
            to: 50.0,
            points: 61,
            machine,
            q_a: paper_pose(),
        }
    }
}

/// One link mode of Table 2: its kind and order (1 = first, 2 = second).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkMode {
    /// In-plane or out-of-plane.
    pub kind: ModeKind,
    /// 1 or 2.
    pub order: usize,
}

impl LinkMode {
    /// The four rows of Table 2, in its order.
    pub const TABLE2: [LinkMode; 4] = [
        LinkMode {
            kind: ModeKind::OutOfPlane,
            order: 1,
        },
        LinkMode {
            kind: ModeKind::OutOfPlane,
            order: 2,
        },
        LinkMode {
            kind: ModeKind::InPlane,
            order: 1,
        },
        LinkMode {
            kind: ModeKind::InPlane,
            order: 2,
        },
    ];

    /// "first out-of-plane", ...
    pub fn name(&self) -> String {
        let ord = if self.order == 1 { "first" } else { "second" };
        format!("{ord} {}", self.kind)
    }

    /// Short tag for CSV columns: out1, out2, in1, in2.
    pub fn tag(&self) -> String {
        let k = if self.kind == ModeKind::InPlane {
            "in"
        } else {
            "out"
        };
        format!("{k}{}", self.order)
    }

    fn direction(&self) -> Direction {
        if self.kind == ModeKind::InPlane {
            Direction::InPlane
        } else {
            Direction::OutOfPlane
        }
    }

    /// The candidate shapes of this mode.
    pub fn candidates(&self) -> Vec<ShapeSpec> {
        let dir = self.direction();
        let mut out: Vec<ShapeSpec> = Family::of_direction(dir)
            .into_iter()
            .map(|family| ShapeSpec {
                family,
                k: self.order,
            })
            .collect();
        if self.order == 2 {
            for family in Family::of_direction(dir) {
                if matches!(family.tip(), EndCondition::Pinned | EndCondition::Fixed) {
                    out.push(ShapeSpec { family, k: 1 });
                }
            }
        }
        out
    }
}

/// The three frequencies (Hz, ascending) of the `order`-th group of modes of `kind`.
pub fn mode_group(modes: &FeModes, kind: ModeKind, order: usize) -> Result<[f64; 3]> {
    let f: Vec<f64> = modes
        .modes
        .iter()
        .filter(|m| m.class.kind == kind)
        .map(|m| m.frequency_hz)
        .skip(3 * (order - 1))
        .take(3)
        .collect();
    if f.len() < 3 {
        return Err(Error::Numerical(format!(
            "the machine model has fewer than {} {kind} modes (mesh too coarse?)",
            3 * order
        )));
    }
    Ok([f[0], f[1], f[2]])
}

/// The member of a group nearest to f.
pub fn nearest(group: &[f64; 3], f: f64) -> f64 {
    *group
        .iter()
        .min_by(|a, b| (*a - f).abs().total_cmp(&(*b - f).abs()))
        .expect("three")
}

/// Range of r of Table 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RatioRange {
    /// r < 10/3.
    Low,
    /// r ≥ 10/3.
    High,
}

impl RatioRange {
    /// Both ranges.
    pub const ALL: [RatioRange; 2] = [RatioRange::Low, RatioRange::High];

    /// Whether r is in the range.
    pub fn contains(self, r: f64) -> bool {
        match self {
            RatioRange::Low => r < RECOMMENDATION_SWITCH_RATIO,
            RatioRange::High => r >= RECOMMENDATION_SWITCH_RATIO,
        }
    }

    /// "r < 10/3" / "r >= 10/3".
    pub fn label(self) -> &'static str {
        match self {
            RatioRange::Low => "r < 10/3",
            RatioRange::High => "r >= 10/3",
        }
    }
}

/// One line of our Table 2: a link mode in a range of r.
#[derive(Debug, Clone, PartialEq)]
pub struct Table2Line {
    /// The link mode.
    pub mode: LinkMode,
    /// The range.
    pub range: RatioRange,
    /// Number of swept r in the range.
    pub points: usize,
    /// Every candidate with its maximum |error| (%) over the range.
    pub max_errors: Vec<(ShapeSpec, f64)>,
    /// The candidate with the smallest maximum |error|, and that error (%).
    pub best: (ShapeSpec, f64),
    /// The paper's recommended shape, its published error (%), and its maximum |error|
    /// in our data (%).
    pub paper: (ShapeSpec, f64, f64),
}

/// The study's data.
#[derive(Debug, Clone)]
pub struct ShapeStudy {
    /// Options.
    pub options: ShapeStudyOptions,
    /// Single-link frequencies per shape.
    pub sweep: SweepData,
    /// Whole-machine groups per r, in the order of [`LinkMode::TABLE2`].
    pub groups: Vec<[[f64; 3]; 4]>,
    /// `errors[i][mode][c]`: error (%) of candidate c of a mode at `ratios[i]`.
    pub errors: Vec<[Vec<f64>; 4]>,
    /// Our Table 2, by mode then range (ranges without swept points are left out).
    pub table: Vec<Table2Line>,
}

fn spec_name(s: &ShapeSpec) -> String {
    format!("{}:{}", s.family, s.k)
}

/// Runs the study.
pub fn shape_study(opts: &ShapeStudyOptions) -> Result<ShapeStudy> {
    let sweep_opts = SweepOptions {
        from: opts.from,
        to: opts.to,
        points: opts.points,
        link: opts.machine.link,
        tip_inertia: 0.0,
    };
    let data = sweep(&sweep_opts)?;
    let mut groups = Vec::with_capacity(data.ratios.len());
    for &m_pf in &data.platform_mass {
        let machine = MachineFeOptions {
            masses: opts.machine.masses.with_platform(m_pf),
            ..opts.machine
        };
        let modes = MachineFe::new(&opts.q_a, &machine)?.solve()?;
        let g: Result<Vec<[f64; 3]>> = LinkMode::TABLE2
            .iter()
            .map(|m| mode_group(&modes, m.kind, m.order))
            .collect();
        let g = g?;
        groups.push([g[0], g[1], g[2], g[3]]);
    }
    let column = |s: &ShapeSpec| {
        data.shapes
            .iter()
            .position(|x| x == s)
            .expect("every candidate is swept")
    };
    let errors: Vec<[Vec<f64>; 4]> = (0..data.ratios.len())
        .map(|i| {
            std::array::from_fn(|j| {
                LinkMode::TABLE2[j]
                    .candidates()
                    .iter()
                    .map(|c| {
                        let f = data.freq[i][column(c)];
                        let fe = nearest(&groups[i][j], f);
                        100.0 * (f - fe) / fe
                    })
                    .collect()
            })
        })
        .collect();
    let mut table = Vec::new();
    for (j, mode) in LinkMode::TABLE2.iter().enumerate() {
        let cands = mode.candidates();
        for range in RatioRange::ALL {
            let rows: Vec<usize> = (0..data.ratios.len())
                .filter(|&i| range.contains(data.ratios[i]))
                .collect();
            if rows.is_empty() {
                continue;
            }
            let max_errors: Vec<(ShapeSpec, f64)> = cands
                .iter()
                .enumerate()
                .map(|(c, s)| {
                    let m = rows
                        .iter()
                        .map(|&i| errors[i][j][c].abs())
                        .fold(0.0, f64::max);
                    (*s, m)
                })
                .collect();
            let best = *max_errors
                .iter()
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("candidates");
            let row = &TABLE2[j];
            let (shape, err) = match range {
                RatioRange::Low => (row.low_shape, row.low_error_pct),
                RatioRange::High => (row.high_shape, row.high_error_pct),
            };
            let ours = max_errors
                .iter()
                .find(|(s, _)| spec_name(s) == shape)
                .expect("the paper's shape is a candidate");
            table.push(Table2Line {
                mode: *mode,
                range,
                points: rows.len(),
                max_errors: max_errors.clone(),
                best,
                paper: (ours.0, err, ours.1),
            });
        }
    }
    Ok(ShapeStudy {
        options: *opts,
        sweep: data,
        groups,
        errors,
        table,
    })
}

impl ShapeStudy {
    /// CSV: r, platform mass, the single-link frequency of every swept shape, the three
    /// whole-machine frequencies of each group, and the error of every candidate.
    pub fn csv(&self) -> String {
        let d = &self.sweep;
        let mut s = String::from("mass_ratio,platform_mass_kg");
        for sh in &d.shapes {
            let _ = write!(s, ",{}_Hz", spec_name(sh));
        }
        for m in LinkMode::TABLE2 {
            for k in 1..=3 {
                let _ = write!(s, ",fe_{}_{k}_Hz", m.tag());
            }
        }
        for m in LinkMode::TABLE2 {
            for c in m.candidates() {
                let _ = write!(s, ",err_{}_{}_pct", m.tag(), spec_name(&c));
            }
        }
        s.push('\n');
        for i in 0..d.ratios.len() {
            let _ = write!(s, "{:.10e},{:.10e}", d.ratios[i], d.platform_mass[i]);
            for f in &d.freq[i] {
                let _ = write!(s, ",{f:.6}");
            }
            for g in &self.groups[i] {
                for f in g {
                    let _ = write!(s, ",{f:.6}");
                }
            }
            for e in self.errors[i].iter().flatten() {
                let _ = write!(s, ",{e:.6}");
            }
            s.push('\n');
        }
        s
    }

    /// The Markdown report: our Table 2 beside the paper's, every candidate's maximum
    /// error, and the whole-machine groups at a few mass ratios.
    pub fn markdown(&self) -> String {
        let o = &self.options;
        let mut s = String::from("# Shape-function study against the whole-machine FE model\n\n");
        let _ = writeln!(
            s,
            "E = {:.0} GPa, pose q_a = {}, {} frame elements per link, actuators locked, \
             axially flexible links, r = {:.6} .. {} ({} log-spaced points), platform mass \
             m_pf = 3 r m.\n",
            o.machine.link.youngs_modulus / 1e9,
            pose_text(&o.q_a),
            o.machine.elements,
            o.from,
            o.to,
            o.points
        );
        s += "Error of a shape: 100 (f_shape − f_FE)/f_FE against the nearest of the three \
              whole-machine modes of the matching group (k-th group of three modes dominated \
              by the same bending direction); table entries are the maximum |error| over the \
              swept r in the range.\n\n";
        s += "## Table 2: ours beside the paper's\n\n";
        s += "| link mode | range | paper: recommended | paper: max error | ours: recommended | ours: max error | ours: paper's shape | same choice |\n";
        s += "|---|---|---|---:|---|---:|---:|---|\n";
        for l in &self.table {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.1}% | {} | {:.1}% | {:.1}% | {} |",
                l.mode.name(),
                l.range.label(),
                spec_name(&l.paper.0),
                l.paper.1,
                spec_name(&l.best.0),
                l.best.1,
                l.paper.2,
                if l.best.0 == l.paper.0 { "yes" } else { "no" }
            );
        }
        s += "\n## Maximum |error| of every candidate\n\n";
        for mode in LinkMode::TABLE2 {
            let lines: Vec<&Table2Line> = self.table.iter().filter(|l| l.mode == mode).collect();
            let _ = write!(s, "### {}\n\n| shape |", mode.name());
            for l in &lines {
                let _ = write!(s, " {} |", l.range.label());
            }
            s += "\n|---|";
            s += &"---:|".repeat(lines.len());
            s.push('\n');
            for (c, spec) in mode.candidates().iter().enumerate() {
                let _ = write!(s, "| {} |", spec_name(spec));
                for l in &lines {
                    let _ = write!(s, " {:.1}% |", l.max_errors[c].1);
                }
                s.push('\n');
            }
            s.push('\n');
        }
        s += "## Whole-machine FE groups and the single-shape frequencies at selected r\n\n";
        s +=
            "| r | mode | FE group [Hz] | shape frequencies [Hz] (error %) |\n|---:|---|---|---|\n";
        for i in self.selected_rows() {
            let d = &self.sweep;
            for (j, mode) in LinkMode::TABLE2.iter().enumerate() {
                let g = &self.groups[i][j];
                let shapes: Vec<String> = mode
                    .candidates()
                    .iter()
                    .enumerate()
                    .map(|(c, spec)| {
                        let col = d.shapes.iter().position(|x| x == spec).expect("swept");
                        format!(
                            "{} {:.1} ({:+.1}%)",
                            spec_name(spec),
                            d.freq[i][col],
                            self.errors[i][j][c]
                        )
                    })
                    .collect();
                let _ = writeln!(
                    s,
                    "| {:.4} | {} | {:.1}, {:.1}, {:.1} | {} |",
                    d.ratios[i],
                    mode.name(),
                    g[0],
                    g[1],
                    g[2],
                    shapes.join("; ")
                );
            }
        }
        s
    }

    /// Rows at the ends of the sweep and nearest to r = 1/30, 1/3, 10/3 and 50/3 in log
    /// distance (without repeats).
    fn selected_rows(&self) -> Vec<usize> {
        let r = &self.sweep.ratios;
        let mut out: Vec<usize> = Vec::new();
        let targets = [
            r[0],
            1.0 / 30.0,
            1.0 / 3.0,
            10.0 / 3.0,
            50.0 / 3.0,
            r[r.len() - 1],
        ];
        for t in targets {
            let i = (0..r.len())
                .min_by(|&a, &b| (r[a] / t).ln().abs().total_cmp(&(r[b] / t).ln().abs()))
                .expect("points");
            if !out.contains(&i) {
                out.push(i);
            }
        }
        out.sort_unstable();
        out
    }

    /// The Figs. 5–6 panels with the whole-machine groups drawn as markers.
    pub fn write_plots(&self, dir: &Path) -> Result<[PathBuf; 2]> {
        let d = &self.sweep;
        let reference: [Series; 4] = std::array::from_fn(|j| {
            let pts = (0..d.ratios.len())
                .flat_map(|i| self.groups[i][j].iter().map(move |f| (d.ratios[i], *f)))
                .collect();
            Series::new(
                "whole-machine FE (group of 3 modes)",
                pts,
                LineStyle::Markers,
            )
        });
        let [a, b, c, e] =
            d.charts_with_reference(self.options.machine.link.youngs_modulus, reference);
        let out = dir.join("shape_study_out_of_plane.png");
        write_png(&out, &[a, b], 2, (760, 560))?;
        let inp = dir.join("shape_study_in_plane.png");
        write_png(&inp, &[c, e], 2, (760, 560))?;
        Ok([out, inp])
    }

    /// Writes `shape_study.csv`, `table2.md` and the two PNGs into `dir`.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>> {
        std::fs::create_dir_all(dir)?;
        let csv = dir.join("shape_study.csv");
        std::fs::write(&csv, self.csv())?;
        let md = dir.join("table2.md");
        std::fs::write(&md, self.markdown())?;
        let [p1, p2] = self.write_plots(dir)?;
        Ok(vec![csv, md, p1, p2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> ShapeStudy {
        let mut o = ShapeStudyOptions {
            points: 4,
            ..ShapeStudyOptions::default()
        };
        o.machine.elements = 6;
        shape_study(&o).unwrap()
    }

    #[test]
    fn candidates_follow_figs_5_and_6() {
        let names = |m: LinkMode| m.candidates().iter().map(spec_name).collect::<Vec<_>>();
        assert_eq!(
            names(LinkMode::TABLE2[0]),
            [
                "fixed-free:1",
                "fixed-pinned:1",
                "fixed-fixed:1",
                "fixed-mass:1"
            ]
        );
        assert_eq!(
            names(LinkMode::TABLE2[1])[4..],
            ["fixed-pinned:1".to_string(), "fixed-fixed:1".to_string()]
        );
        assert_eq!(names(LinkMode::TABLE2[3]).len(), 6);
        assert_eq!(LinkMode::TABLE2[2].name(), "first in-plane");
        assert_eq!(LinkMode::TABLE2[1].tag(), "out2");
        assert_eq!(nearest(&[1.0, 2.0, 4.0], 2.9), 2.0);
        assert_eq!(nearest(&[1.0, 2.0, 4.0], 3.1), 4.0);
    }

    #[test]
    fn study_errors_are_against_the_nearest_mode_of_the_matching_group() {
        let s = small();
        assert_eq!(s.groups.len(), 4);
        assert_eq!(s.table.len(), 8);
        // Recompute one entry independently: r = 1/300, first out-of-plane, fixed-free:1.
        let o = &s.options;
        let machine = MachineFeOptions {
            masses: o.machine.masses.with_platform(s.sweep.platform_mass[0]),
            ..o.machine
        };
        let fe = MachineFe::new(&o.q_a, &machine).unwrap().solve().unwrap();
        let oop: Vec<f64> = fe
            .modes
            .iter()
            .filter(|m| m.class.kind == ModeKind::OutOfPlane)
            .map(|m| m.frequency_hz)
            .take(3)
            .collect();
        assert_eq!(s.groups[0][0].to_vec(), oop);
        let spec = ShapeSpec {
            family: Family::FixedFree,
            k: 1,
        };
        let col = s.sweep.shapes.iter().position(|x| *x == spec).unwrap();
        let f = s.sweep.freq[0][col];
        let near = oop
            .iter()
            .copied()
            .min_by(|a, b| (a - f).abs().total_cmp(&(b - f).abs()))
            .unwrap();
        assert!((s.errors[0][0][0] - 100.0 * (f - near) / near).abs() < 1e-12);
        // Every table entry is the maximum over its range.
        for l in &s.table {
            let j = LinkMode::TABLE2.iter().position(|m| *m == l.mode).unwrap();
            for (c, (_, max)) in l.max_errors.iter().enumerate() {
                let m = (0..s.sweep.ratios.len())
                    .filter(|&i| l.range.contains(s.sweep.ratios[i]))
                    .map(|i| s.errors[i][j][c].abs())
                    .fold(0.0, f64::max);
                assert_eq!(m, *max);
            }
            assert!(l.max_errors.iter().all(|(_, e)| *e >= l.best.1));
        }
    }

    #[test]
    fn findings_that_do_not_depend_on_the_resolution() {
        let s = small();
        let line = |j: usize, range| {
            s.table
                .iter()
                .find(|l| l.mode == LinkMode::TABLE2[j] && l.range == range)
                .unwrap()
                .clone()
        };
        // First in-plane: pinned-pinned:1 within 1 % of a whole-machine mode everywhere,
        // the best shape for light platforms.
        for range in RatioRange::ALL {
            assert_eq!(spec_name(&line(2, range).paper.0), "pinned-pinned:1");
            assert!(line(2, range).paper.2 < 1.0, "{}", line(2, range).paper.2);
        }
        assert_eq!(
            spec_name(&line(2, RatioRange::Low).best.0),
            "pinned-pinned:1"
        );
        // Second out-of-plane, heavy platform: fixed-pinned:1 within 1 %.
        assert!(line(1, RatioRange::High).paper.2 < 1.0);
        // First out-of-plane: no single-link shape is within 20 % of the three platform
        // modes for mid and large r (they spread over a factor of two).
        assert!(line(0, RatioRange::High).best.1 > 20.0);
        assert_eq!(spec_name(&line(0, RatioRange::Low).paper.0), "fixed-mass:1");
        assert_eq!(line(0, RatioRange::Low).paper.1, 14.9);
    }

    #[test]
    fn csv_and_markdown_have_every_column_and_row() {
        let s = small();
        let csv = s.csv();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 5);
        let cols = 2 + 16 + 12 + (4 + 6 + 4 + 6);
        assert!(lines.iter().all(|l| l.split(',').count() == cols));
        assert!(
            lines[0].contains("fe_out1_1_Hz") && lines[0].contains("err_in2_pinned-pinned:2_pct")
        );
        let md = s.markdown();
        assert!(md.contains("| first out-of-plane | r < 10/3 | fixed-mass:1 | 14.9% |"));
        assert!(md.contains("| second in-plane | r >= 10/3 | pinned-pinned:2 | 15.2% |"));
        assert!(md.contains("### second out-of-plane"));
    }
}
