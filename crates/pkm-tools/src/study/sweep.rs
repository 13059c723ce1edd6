//! `pkm sweep`: the data of Figs. 5–6, the frequency obtained from the first and second
//! shape of every family against the mass ratio r (log axis), with the single-link
//! finite-element reference, as CSV and PNG.

use super::{LINKS, StudyCase};
use crate::plot::{Chart, LineStyle, Series, write_png};
use pkm_core::error::{Error, Result};
use pkm_core::link::EndCondition;
use pkm_core::link::LinkProperties;
use pkm_core::link::fe;
use pkm_core::link::rayleigh_ritz::frequencies_hz;
use pkm_core::link::shape::Family;
use pkm_core::link::shape_set::{ShapeSet, ShapeSpec};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Range and resolution of a sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepOptions {
    /// Smallest r.
    pub from: f64,
    /// Largest r.
    pub to: f64,
    /// Number of log-spaced r values.
    pub points: usize,
    /// Link properties (E may be set; the paper's figures used 200 GPa).
    pub link: LinkProperties,
    /// Tip inertia J (kg·m²).
    pub tip_inertia: f64,
}

impl Default for SweepOptions {
    /// r from 1/300 to 50 (the paper's range), 61 points, Table 1 link.
    fn default() -> Self {
        SweepOptions {
            from: 1.0 / 300.0,
            to: 50.0,
            points: 61,
            link: LinkProperties::TABLE1,
            tip_inertia: 0.0,
        }
    }
}

/// Shapes whose single-shape frequency the sweep records: every family, k = 1, 2.
pub fn swept_shapes() -> Vec<ShapeSpec> {
    Family::ALL
        .into_iter()
        .flat_map(|family| (1..=2).map(move |k| ShapeSpec { family, k }))
        .collect()
}

/// The swept data: one row per r.
#[derive(Debug, Clone)]
pub struct SweepData {
    /// Mass ratios.
    pub ratios: Vec<f64>,
    /// Platform mass giving each r (kg).
    pub platform_mass: Vec<f64>,
    /// Shapes, in column order.
    pub shapes: Vec<ShapeSpec>,
    /// `freq[i][s]`: frequency (Hz) from shape s alone at `ratios[i]`.
    pub freq: Vec<Vec<f64>>,
    /// FE reference (Hz) per r: [fixed mode 1, fixed mode 2, pinned mode 1, pinned mode 2].
    pub fe: Vec<[f64; 4]>,
}

/// Runs the sweep.
pub fn sweep(opts: &SweepOptions) -> Result<SweepData> {
    if !(opts.from.is_finite() && opts.from > 0.0) {
        return Err(Error::parameter(
            "--from",
            opts.from,
            "must be finite and > 0 (log axis)",
        ));
    }
    if !(opts.to.is_finite() && opts.to > opts.from) {
        return Err(Error::parameter(
            "--to",
            opts.to,
            format!("must be finite and > --from = {}", opts.from),
        ));
    }
    if !(2..=10_000).contains(&opts.points) {
        return Err(Error::parameter(
            "--points",
            opts.points,
            "must be in 2..=10000",
        ));
    }
    let n = opts.points;
    let ratios: Vec<f64> = (0..n)
        .map(|i| opts.from * (opts.to / opts.from).powf(i as f64 / (n - 1) as f64))
        .collect();
    let shapes = swept_shapes();
    let mut freq = Vec::with_capacity(n);
    let mut fe_rows = Vec::with_capacity(n);
    for &r in &ratios {
        let case = StudyCase {
            link: opts.link,
            mass_ratio: r,
            tip_inertia: opts.tip_inertia,
        };
        case.validate()?;
        let tip = case.tip();
        let row = shapes
            .iter()
            .map(|s| Ok(frequencies_hz(&opts.link, &ShapeSet::new(vec![*s])?, tip)?[0]))
            .collect::<Result<Vec<f64>>>()?;
        freq.push(row);
        let fe_pair = |base| fe::frequencies_hz(&opts.link, base, tip, fe::DEFAULT_ELEMENTS, 2);
        let fx = fe_pair(EndCondition::Fixed)?;
        let pn = fe_pair(EndCondition::Pinned)?;
        fe_rows.push([fx[0], fx[1], pn[0], pn[1]]);
    }
    Ok(SweepData {
        platform_mass: ratios
            .iter()
            .map(|r| r * LINKS * opts.link.mass())
            .collect(),
        ratios,
        shapes,
        freq,
        fe: fe_rows,
    })
}

impl SweepData {
    /// CSV: r, platform mass, one column per shape, the four FE columns.
    pub fn csv(&self) -> String {
        let mut s = String::from("mass_ratio,platform_mass_kg");
        for sh in &self.shapes {
            let _ = write!(s, ",{}:{}_Hz", sh.family, sh.k);
        }
        s += ",fe_fixed_1_Hz,fe_fixed_2_Hz,fe_pinned_1_Hz,fe_pinned_2_Hz\n";
        for i in 0..self.ratios.len() {
            let _ = write!(s, "{:.10e},{:.10e}", self.ratios[i], self.platform_mass[i]);
            for f in self.freq[i].iter().chain(self.fe[i].iter()) {
                let _ = write!(s, ",{f:.6}");
            }
            s.push('\n');
        }
        s
    }

    /// (r, frequency) of the k-th shape of a family alone.
    pub fn column(&self, family: Family, k: usize) -> Vec<(f64, f64)> {
        let j = self
            .shapes
            .iter()
            .position(|s| s.family == family && s.k == k)
            .expect("swept shape");
        self.ratios
            .iter()
            .zip(&self.freq)
            .map(|(r, row)| (*r, row[j]))
            .collect()
    }

    fn fe_column(&self, j: usize) -> Vec<(f64, f64)> {
        // Markers at every third point keep the reference readable.
        self.ratios
            .iter()
            .zip(&self.fe)
            .step_by(3)
            .map(|(r, row)| (*r, row[j]))
            .collect()
    }

    /// The four panels of Figs. 5(a), 5(b), 6(a), 6(b).
    pub fn charts(&self, e: f64) -> [Chart; 4] {
        let fe = |j: usize, name: &str| {
            Series::new(name.to_string(), self.fe_column(j), LineStyle::Markers)
        };
        let fixed = "FE reference (fixed base, tip mass)";
        let pinned = "FE reference (pinned base, tip mass)";
        self.charts_with_reference(
            e,
            [fe(0, fixed), fe(1, fixed), fe(2, pinned), fe(3, pinned)],
        )
    }

    /// The four panels with the shape curves of this sweep and a given reference series
    /// per panel (first and second out-of-plane, first and second in-plane mode).
    pub fn charts_with_reference(&self, e: f64, reference: [Series; 4]) -> [Chart; 4] {
        let x = "mass ratio r = M/m [-]";
        let y = "natural frequency [Hz]";
        let e_txt = format!("E = {:.0} GPa", e / 1e9);
        let line = |f: Family, k: usize, style| {
            Series::new(format!("{f} shape {k}"), self.column(f, k), style)
        };
        let [ref_out1, ref_out2, ref_in1, ref_in2] = reference;
        let out1 = Chart::new(format!("(a) first out-of-plane mode ({e_txt})"), x, y)
            .log_x()
            .with(line(Family::FixedMass, 1, LineStyle::Solid))
            .with(line(Family::FixedFree, 1, LineStyle::Dashed))
            .with(ref_out1);
        let out2 = Chart::new(format!("(b) second out-of-plane mode ({e_txt})"), x, y)
            .log_x()
            .with(line(Family::FixedMass, 2, LineStyle::Solid))
            .with(line(Family::FixedFree, 2, LineStyle::Dashed))
            .with(line(Family::FixedPinned, 1, LineStyle::Dashed))
            .with(line(Family::FixedFixed, 1, LineStyle::Dashed))
            .with(ref_out2);
        let in_k = |k: usize, title: String, reference: Series| {
            Chart::new(title, x, y)
                .log_x()
                .with(line(Family::PinnedMass, k, LineStyle::Solid))
                .with(line(Family::PinnedPinned, k, LineStyle::Dashed))
                .with(line(Family::PinnedFree, k, LineStyle::Dashed))
                .with(line(Family::PinnedFixed, k, LineStyle::Dashed))
                .with(reference)
        };
        [
            out1,
            out2,
            in_k(1, format!("(a) first in-plane mode ({e_txt})"), ref_in1),
            in_k(2, format!("(b) second in-plane mode ({e_txt})"), ref_in2),
        ]
    }

    /// Writes `link_sweep.csv`, `fig5_out_of_plane.png` and `fig6_in_plane.png` into
    /// `dir`; returns the paths written.
    pub fn write(&self, dir: &Path, e: f64) -> Result<Vec<PathBuf>> {
        std::fs::create_dir_all(dir)?;
        let csv = dir.join("link_sweep.csv");
        std::fs::write(&csv, self.csv())?;
        let [a, b, c, d] = self.charts(e);
        let f5 = dir.join("fig5_out_of_plane.png");
        write_png(&f5, &[a, b], 2, (760, 560))?;
        let f6 = dir.join("fig6_in_plane.png");
        write_png(&f6, &[c, d], 2, (760, 560))?;
        Ok(vec![csv, f5, f6])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_shows_the_paper_trends() {
        let opts = SweepOptions {
            points: 7,
            link: LinkProperties {
                youngs_modulus: 200e9,
                ..LinkProperties::TABLE1
            },
            ..SweepOptions::default()
        };
        let d = sweep(&opts).unwrap();
        assert_eq!(d.ratios.len(), 7);
        assert!((d.ratios[0] - 1.0 / 300.0).abs() < 1e-15 && (d.ratios[6] - 50.0).abs() < 1e-12);
        let fm1 = d.column(Family::FixedMass, 1);
        let ff1 = d.column(Family::FixedFree, 1);
        let fp1 = d.column(Family::FixedPinned, 1);
        for i in 0..7 {
            // fixed-pinned is r-independent (1170.3 Hz in the paper).
            assert!((fp1[i].1 - 1170.3).abs() / 1170.3 < 1e-3);
            // fixed-mass is exact; the FE reference agrees; fixed-free bounds from above.
            assert!((fm1[i].1 - d.fe[i][0]).abs() / d.fe[i][0] < 1e-4);
            assert!(ff1[i].1 >= fm1[i].1 * (1.0 - 1e-9));
            if i > 0 {
                assert!(fm1[i].1 < fm1[i - 1].1, "frequency falls with r");
            }
        }
        // At small r fixed-free and fixed-mass nearly coincide.
        assert!((ff1[0].1 - fm1[0].1).abs() / fm1[0].1 < 0.01);
        let csv = d.csv();
        assert_eq!(csv.lines().count(), 8);
        assert_eq!(csv.lines().next().unwrap().split(',').count(), 2 + 16 + 4);
    }

    #[test]
    fn bad_ranges_are_refused() {
        let o = SweepOptions {
            from: 0.0,
            ..Default::default()
        };
        assert!(sweep(&o).unwrap_err().to_string().contains("--from"));
        let mut o = SweepOptions::default();
        o.to = o.from / 2.0;
        assert!(sweep(&o).unwrap_err().to_string().contains("--to"));
        let o = SweepOptions {
            points: 1,
            ..Default::default()
        };
        assert!(sweep(&o).unwrap_err().to_string().contains("--points"));
    }
}
