//! The regenerative surface (MILLING.md Sec. 2): what each tooth finds when it arrives.
//!
//! Two records, both in the feed frame {F}:
//!
//! - the **displacement history**: samples (Φ, t, x, y) of the spindle angle, the time
//!   and the tool displacement relative to the workpiece, one per communication point,
//!   interpolated linearly in Φ between them (MILLING.md Sec. 4, a choice). Since
//!   Φ̇ = Ω > 0 is the integral of the (possibly varying) speed input, "the displacement
//!   when the previous tooth passed" is found by angle, never by a fixed delay; for
//!   constant speed and uniform pitch it is x(t − τ), τ = 60/(N n).
//! - the **surface map**: for each slice and each point c_b of an angular grid over the
//!   immersion [φ_st, φ_ex], the last two tooth passages that *cut* there (h > 0), each
//!   as the pair (revolution r, tooth i) coded r·N + i, with the displacement at that
//!   passage kept as a fallback for passages older than the history. A tooth that does
//!   not cut leaves the map unchanged, so the surface stays the one left by the last
//!   tooth that did cut (a choice of MILLING.md).
//!
//! The chip of tooth j at immersion φ (slice height z) is then, with Φ_p the spindle
//! angle at which the last cutting tooth i passed φ (Φ_p = φ + 2πr − θ_i + κz) and
//! Δ = Φ − Φ_p the angle since:
//!
//!   h = (N f_z / 2π) Δ sin φ + (x − x_p) sin φ + (y − y_p) cos φ + (R_j − R_i),
//!
//! i.e. MILLING.md's h = f_z sin φ + … whenever the previous tooth cut (uniform pitch:
//! Δ = 2π/N), twice the feed when it did not, and N f_z Δ/2π with variable pitch (the
//! feed is N f_z per revolution, tied to the spindle angle).
//!
//! A grid centre is decided for each tooth crossing it when the step of the crossing is
//! closed ([`RegenerativeSurface::settle`], at the next communication point): the tooth
//! cut there iff its chip, interpolated linearly between its values at the two
//! communication points, is > 0 (for steps up to [`INTERPOLATED_STEP`] of spindle angle;
//! over longer steps the chip is computed at the centre, with the displacement
//! interpolated between the two points). A tooth at φ uses the passages of the grid cell
//! containing φ (the latest, or the one before if the latest is its own). Cut/no-cut
//! boundaries are thus resolved to the grid spacing (and the step); inside a cut region
//! the chip is exact (the passage angle Φ_p is computed at φ itself).

use crate::cutter::Cutter;
use std::f64::consts::TAU;

/// Revolutions of spindle angle kept in the displacement history beyond the last one.
pub const HISTORY_MARGIN: f64 = 0.5;
/// Longest step (spindle angle, rad) over which the chip of an edge is interpolated
/// between communication points to decide where it cut; longer steps compute it at each
/// grid centre crossed.
pub const INTERPOLATED_STEP: f64 = 0.1;
/// Hard cap on the number of history samples (older samples are dropped first; their
/// passages then use the displacement kept in the surface map).
pub const MAX_HISTORY_SAMPLES: usize = 1 << 16;

/// ⌊v⌋ without a libm call (the baseline x86-64 target has no rounding instruction).
#[inline]
pub(crate) fn floor(v: f64) -> f64 {
    if v.abs() < 4.0e15 {
        let t = v as i64 as f64;
        if t > v { t - 1.0 } else { t }
    } else {
        v.floor()
    }
}

/// ⌈v⌉ without a libm call.
#[inline]
pub(crate) fn ceil(v: f64) -> f64 {
    if v.abs() < 4.0e15 {
        let t = v as i64 as f64;
        if t < v { t + 1.0 } else { t }
    } else {
        v.ceil()
    }
}

const INV_TAU: f64 = 1.0 / TAU;

/// The wrapped immersion angle φ ∈ [0, 2π) and the revolution r of ϑ = Φ + offset
/// (= φ + 2πr), offset = θ_j − κ z. The one function every angle of the model goes
/// through, so that crossings and look-ups agree bit for bit.
#[inline]
pub fn tooth_angle(spindle_angle: f64, offset: f64) -> (f64, f64) {
    let v = spindle_angle + offset;
    let mut r = floor(v * INV_TAU);
    let mut phi = v - r * TAU;
    if phi < 0.0 {
        phi += TAU;
        r -= 1.0;
    }
    if phi >= TAU {
        phi -= TAU;
        r += 1.0;
    }
    (phi, r)
}

/// The immersion angles (φ_k, r_k) of tooth j at the mid-heights z_k = (k + ½) dz of
/// slices k = 0, 1, …: [`tooth_angle`] at slice 0, then the recurrence
/// φ_{k+1} = φ_k − κ dz, wrapped. Every angle of the model is computed through it, so
/// that the step that crosses a grid centre and the look-ups agree bit for bit.
#[derive(Clone, Copy, Debug)]
pub struct EdgeAngles {
    phi: f64,
    revolution: f64,
    lag: f64,
}

impl EdgeAngles {
    #[inline]
    pub fn new(cutter: &Cutter, spindle_angle: f64, tooth: usize, slice_thickness: f64) -> Self {
        let (phi, revolution) = tooth_angle(
            spindle_angle,
            cutter.tooth_offset(tooth, 0.5 * slice_thickness),
        );
        EdgeAngles {
            phi,
            revolution,
            lag: cutter.helix_lag() * slice_thickness,
        }
    }

    /// (φ, r) of the current slice; then moves to the next one.
    #[inline]
    pub fn next_slice(&mut self) -> (f64, f64) {
        let out = (self.phi, self.revolution);
        self.phi -= self.lag;
        if self.phi < 0.0 {
            self.phi += TAU;
            self.revolution -= 1.0;
        }
        if self.phi >= TAU {
            // (also −ε + 2π rounding to 2π)
            self.phi -= TAU;
            self.revolution += 1.0;
        }
        out
    }
}

/// Passage code r·N + i (an integer held exactly in an f64).
#[inline]
pub fn passage_code(revolution: f64, tooth: usize, teeth: usize) -> f64 {
    // (u32 → f64 converts in one instruction; teeth ≤ MAX_TEETH)
    revolution * teeth as u32 as f64 + tooth as u32 as f64
}

/// (revolution, tooth) of a passage code.
#[inline]
pub fn decode_passage(code: f64, teeth: usize) -> (f64, usize) {
    let n = teeth as u32 as f64;
    // floor(code / n) by a multiplication, corrected to the exact integer quotient.
    let mut r = floor(code * (1.0 / n));
    let mut i = code - r * n;
    if i < 0.0 {
        r -= 1.0;
        i += n;
    } else if i >= n {
        r += 1.0;
        i -= n;
    }
    (r, (i as i64 as usize).min(teeth - 1))
}

/// The chip thickness of MILLING.md Sec. 2 with the surface-map rule (module docs).
/// `feed_per_radian` = N f_z / 2π, `gap` = Φ − Φ_p, `runout` = R_j − R_i.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn chip_thickness(
    feed_per_radian: f64,
    gap: f64,
    sin: f64,
    cos: f64,
    x: f64,
    y: f64,
    previous: &Displacement,
    runout: f64,
) -> f64 {
    (feed_per_radian * gap + x - previous.x) * sin + (y - previous.y) * cos + runout
}

/// One history sample: spindle angle Φ (rad), time (s), displacement x, y in {F} (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub angle: f64,
    pub time: f64,
    pub x: f64,
    pub y: f64,
}

/// The displacement at a spindle angle and its slope dx/dΦ, dy/dΦ (m/rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Displacement {
    pub x: f64,
    pub y: f64,
    pub dx: f64,
    pub dy: f64,
}

/// Memory of [`DisplacementHistory::locate_with`]: the last angle asked, its answer and
/// the history segment it lay in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Locator {
    angle: f64,
    value: Option<Displacement>,
    segment: usize,
}

impl Default for Locator {
    fn default() -> Self {
        Locator {
            angle: f64::NAN,
            value: None,
            segment: usize::MAX,
        }
    }
}

/// Displacement samples at strictly increasing spindle angles: a vector used as a
/// queue (pruned from the front, compacted now and then), with the inverse spacing of
/// each segment kept alongside.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DisplacementHistory {
    samples: Vec<Sample>,
    /// 1 / (angle[i+1] − angle[i]); 0 for the last sample.
    inv_spacing: Vec<f64>,
    start: usize,
}

impl DisplacementHistory {
    pub fn from_samples(samples: impl IntoIterator<Item = Sample>) -> Self {
        let mut h = DisplacementHistory::default();
        for s in samples {
            h.commit(s);
        }
        h
    }

    pub fn len(&self) -> usize {
        self.samples.len() - self.start
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn samples(&self) -> impl Iterator<Item = &Sample> {
        self.samples[self.start..].iter()
    }

    pub fn last(&self) -> Option<&Sample> {
        self.samples[self.start..].last()
    }

    /// Appends a sample; one at (or before) the angle of the last (spindle at rest)
    /// replaces the last one's time and displacement.
    pub fn commit(&mut self, s: Sample) {
        if let Some(last) = self.samples[self.start..].last_mut() {
            if s.angle <= last.angle {
                *last = Sample {
                    angle: last.angle,
                    ..s
                };
                return;
            }
            let k = self.inv_spacing.len() - 1;
            self.inv_spacing[k] = 1.0 / (s.angle - last.angle);
        }
        self.samples.push(s);
        self.inv_spacing.push(0.0);
    }

    /// Drops the samples not needed to interpolate at angles ≥ `cutoff`, and any beyond
    /// [`MAX_HISTORY_SAMPLES`].
    pub fn prune(&mut self, cutoff: f64) {
        let end = self.samples.len();
        while end - self.start > 1 && self.samples[self.start + 1].angle <= cutoff {
            self.start += 1;
        }
        if end - self.start > MAX_HISTORY_SAMPLES {
            self.start = end - MAX_HISTORY_SAMPLES;
        }
        if self.start >= 1024 && 2 * self.start >= end {
            self.samples.drain(..self.start);
            self.inv_spacing.drain(..self.start);
            self.start = 0;
        }
    }

    /// The displacement at spindle angle `angle`: linear interpolation between samples;
    /// beyond the last sample its value plus `beyond` (slope per rad) times the distance;
    /// `None` before the first sample.
    pub fn locate(&self, angle: f64, beyond: (f64, f64)) -> Option<Displacement> {
        self.locate_with(angle, beyond, &mut Locator::default())
    }

    /// [`locate`](Self::locate) remembering the last answer and segment in `memo`, for
    /// runs of look-ups at equal or nearby angles (the history and `beyond` unchanged).
    #[inline]
    pub fn locate_with(
        &self,
        angle: f64,
        beyond: (f64, f64),
        memo: &mut Locator,
    ) -> Option<Displacement> {
        if angle == memo.angle {
            return memo.value;
        }
        let value = self.search(angle, beyond, &mut memo.segment);
        memo.angle = angle;
        memo.value = value;
        value
    }

    #[inline]
    fn search(&self, angle: f64, beyond: (f64, f64), segment: &mut usize) -> Option<Displacement> {
        let s = &self.samples[self.start..];
        let inv = &self.inv_spacing[self.start..];
        let n = s.len();
        let last = *s.last()?;
        if angle >= last.angle {
            let d = angle - last.angle;
            return Some(Displacement {
                x: last.x + beyond.0 * d,
                y: last.y + beyond.1 * d,
                dx: beyond.0,
                dy: beyond.1,
            });
        }
        if angle < s[0].angle {
            return None;
        }
        // n ≥ 2 and s[0].angle ≤ angle < s[n-1].angle: find s[i].angle ≤ angle < s[i+1].angle,
        // from the remembered segment if it still holds, else guessed from the last
        // spacing (exact for constant speed), then walking.
        let mut i = segment.wrapping_sub(self.start);
        if !(i < n - 1 && s[i].angle <= angle && angle < s[i + 1].angle) {
            let back = ceil((last.angle - angle) * inv[n - 2]);
            i = if back >= 1.0 && back <= (n - 1) as f64 {
                n - 1 - back as i64 as usize
            } else {
                0
            };
        }
        let mut walks = 0;
        loop {
            if s[i].angle > angle {
                i -= 1; // s[0].angle ≤ angle, so i > 0 here
            } else if s[i + 1].angle <= angle {
                i += 1;
            } else {
                break;
            }
            walks += 1;
            if walks > 8 {
                i = s.partition_point(|p| p.angle <= angle) - 1;
                break;
            }
        }
        *segment = self.start + i;
        let (a, b, k) = (s[i], s[i + 1], inv[i]);
        let w = (angle - a.angle) * k;
        Some(Displacement {
            x: a.x + w * (b.x - a.x),
            y: a.y + w * (b.y - a.y),
            dx: (b.x - a.x) * k,
            dy: (b.y - a.y) * k,
        })
    }
}

/// The angular grid of the surface map: `cells` cells of equal width over [φ_st, φ_ex]
/// (no wider than the angular resolution), decided at their centres.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceGrid {
    start: f64,
    spacing: f64,
    inv_spacing: f64,
    cells: usize,
    cells_f64: f64,
    sin: Vec<f64>,
    cos: Vec<f64>,
}

impl SurfaceGrid {
    pub fn new(cutter: &Cutter) -> Self {
        let start = cutter.entry_angle();
        let span = cutter.exit_angle() - start;
        let resolution = cutter.parameters().discretisation.angular_resolution;
        let cells = ((span / resolution).ceil() as usize).max(1);
        let spacing = span / cells as f64;
        let (sin, cos) = (0..cells)
            .map(|b| (start + (b as f64 + 0.5) * spacing).sin_cos())
            .unzip();
        SurfaceGrid {
            start,
            spacing,
            inv_spacing: 1.0 / spacing,
            cells,
            cells_f64: cells as f64,
            sin,
            cos,
        }
    }

    pub fn cells(&self) -> usize {
        self.cells
    }

    /// Width of a cell (rad).
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// The centre c_b of cell b.
    #[inline]
    pub fn centre(&self, b: usize) -> f64 {
        self.start + (b as f64 + 0.5) * self.spacing
    }

    /// The first cell whose centre is at or after φ (`cells()` if none).
    #[inline]
    pub fn first_centre_from(&self, phi: f64) -> usize {
        let u = ceil((phi - self.start) * self.inv_spacing - 0.5);
        if u <= 0.0 {
            0
        } else if u >= self.cells_f64 {
            self.cells
        } else {
            u as i64 as usize
        }
    }

    /// The cell containing φ (clamped to the grid).
    #[inline]
    pub fn cell_of(&self, phi: f64) -> usize {
        let u = floor((phi - self.start) * self.inv_spacing);
        if u <= 0.0 {
            0
        } else if u >= self.cells_f64 - 1.0 {
            self.cells - 1
        } else {
            u as i64 as usize
        }
    }
}

/// The chip of one edge (slice, tooth) and the passage it met: the angle Δ = Φ − Φ_p
/// since, the tooth i, and the displacement then (with its slope per rad of Φ_p).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeChip {
    pub chip: f64,
    pub gap: f64,
    pub previous_tooth: usize,
    pub displacement: Displacement,
}

/// Memory for runs of [`RegenerativeSurface::edge_chip`] (one communication point, the
/// history unchanged): the last passage decoded and the last history look-up.
#[derive(Clone, Copy, Debug)]
pub struct PassageMemo {
    own: f64,
    code: f64,
    gap: f64,
    tooth: usize,
    locator: Locator,
}

impl Default for PassageMemo {
    fn default() -> Self {
        PassageMemo {
            own: f64::NAN,
            code: f64::NAN,
            gap: 0.0,
            tooth: 0,
            locator: Locator::default(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Crossing {
    /// Spindle angle of the crossing.
    angle: f64,
    tooth: usize,
    slice: usize,
    cell: usize,
    revolution: f64,
    /// The edge's chips at the start and the end of the step.
    chips: (f64, f64),
}

/// The surface map (per slice and grid cell: the latest and the previous cutting
/// passage, each with the displacement then), the chips of the edges at the last
/// history sample, and the displacement history.
#[derive(Clone, Debug, PartialEq)]
pub struct RegenerativeSurface {
    grid: SurfaceGrid,
    history: DisplacementHistory,
    latest: Vec<f64>,
    latest_x: Vec<f64>,
    latest_y: Vec<f64>,
    previous: Vec<f64>,
    previous_x: Vec<f64>,
    previous_y: Vec<f64>,
    edge_chip: Vec<f64>,
    processed_depth: f64,
    processed_feed: f64,
    scratch: Vec<Crossing>,
}

/// The surface map as plain arrays, for saving: the six `slices × cells` arrays
/// (slice-major) and the `slices × teeth` edge chips (index k·N + j; 0 for an edge
/// outside the immersion).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceMap {
    pub latest: Vec<f64>,
    pub latest_x: Vec<f64>,
    pub latest_y: Vec<f64>,
    pub previous: Vec<f64>,
    pub previous_x: Vec<f64>,
    pub previous_y: Vec<f64>,
    pub edge_chip: Vec<f64>,
}

/// A steady cut up to now, the prehistory of a simulation ([`RegenerativeSurface::seed`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SteadyCut {
    /// Spindle angle Φ now (rad).
    pub angle: f64,
    /// Time now (s).
    pub time: f64,
    /// Tool displacement x in the feed frame {F}, held over the past (m).
    pub x: f64,
    /// Tool displacement y in {F}, held over the past (m).
    pub y: f64,
    /// Spindle rate Ω (rad/s).
    pub omega: f64,
    /// Axial depth of cut a_p (m).
    pub axial_depth: f64,
    /// Feed per tooth f_z (m).
    pub feed_per_tooth: f64,
}

/// φ (and r) continued across the wrap toward the nearer end of the immersion: an edge
/// about to enter at φ_st = 0 is at −ε, not 2π − ε.
#[inline]
pub fn near_immersion(cutter: &Cutter, phi: f64, revolution: f64) -> (f64, f64) {
    if phi > 0.5 * (cutter.entry_angle() + cutter.exit_angle() + TAU) {
        (phi - TAU, revolution + 1.0)
    } else {
        (phi, revolution)
    }
}

impl RegenerativeSurface {
    /// The surface of the steady cut `cut` (see [`seed`](Self::seed)).
    pub fn steady(cutter: &Cutter, cut: &SteadyCut) -> Self {
        let grid = SurfaceGrid::new(cutter);
        let len = cutter.slices() * grid.cells();
        let mut s = RegenerativeSurface {
            grid,
            history: DisplacementHistory::default(),
            latest: vec![0.0; len],
            latest_x: vec![0.0; len],
            latest_y: vec![0.0; len],
            previous: vec![0.0; len],
            previous_x: vec![0.0; len],
            previous_y: vec![0.0; len],
            edge_chip: vec![0.0; cutter.slices() * cutter.teeth()],
            processed_depth: cut.axial_depth,
            processed_feed: cut.feed_per_tooth,
            scratch: Vec::new(),
        };
        s.seed(cutter, cut);
        s
    }

    /// Rebuilds a surface from saved parts (validated by the caller): the history, the
    /// map, and a_p and f_z at the last history sample.
    pub fn from_parts(
        cutter: &Cutter,
        history: DisplacementHistory,
        map: SurfaceMap,
        processed_depth: f64,
        processed_feed: f64,
    ) -> Self {
        RegenerativeSurface {
            grid: SurfaceGrid::new(cutter),
            history,
            latest: map.latest,
            latest_x: map.latest_x,
            latest_y: map.latest_y,
            previous: map.previous,
            previous_x: map.previous_x,
            previous_y: map.previous_y,
            edge_chip: map.edge_chip,
            processed_depth,
            processed_feed,
            scratch: Vec::new(),
        }
    }

    /// Resets to the steady cut `cut` before its angle (the prehistory of a
    /// simulation): the displacement was (x, y) for the past 1.5 revolutions, every tooth
    /// cut, and the map holds, at each grid centre, the last two tooth passages before
    /// now.
    pub fn seed(&mut self, cutter: &Cutter, cut: &SteadyCut) {
        let SteadyCut {
            angle,
            time,
            x,
            y,
            omega,
            axial_depth,
            feed_per_tooth,
        } = *cut;
        let back = TAU * (1.0 + HISTORY_MARGIN);
        let old_time = if omega > 0.0 {
            time - back / omega
        } else {
            time
        };
        self.history = DisplacementHistory::from_samples([
            Sample {
                angle: angle - back,
                time: old_time,
                x,
                y,
            },
            Sample { angle, time, x, y },
        ]);
        let n = cutter.teeth();
        let cells = self.grid.cells();
        let slices = cutter.slices();
        let dz = cutter.slice_thickness(axial_depth);
        let mut edges: Vec<EdgeAngles> = (0..n)
            .map(|j| EdgeAngles::new(cutter, angle, j, dz))
            .collect();
        let mut now = vec![(0.0, 0.0); n * slices];
        for k in 0..slices {
            for (j, e) in edges.iter_mut().enumerate() {
                now[k * n + j] = e.next_slice();
            }
            for b in 0..cells {
                let c = self.grid.centre(b);
                // (Φ of the passage, code) of the two most recent crossings of c.
                let mut best = [(f64::NEG_INFINITY, 0.0); 2];
                for j in 0..n {
                    let (phi, r) = now[k * n + j];
                    // The crossing convention of `settle`: crossed this revolution iff
                    // the centre lies before the first centre at or after φ.
                    let r_last = if b < self.grid.first_centre_from(phi) {
                        r
                    } else {
                        r - 1.0
                    };
                    for rev in [r_last, r_last - 1.0] {
                        let at = angle - ((phi - c) + TAU * (r - rev));
                        let code = passage_code(rev, j, n);
                        if at > best[0].0 {
                            best[1] = best[0];
                            best[0] = (at, code);
                        } else if at > best[1].0 {
                            best[1] = (at, code);
                        }
                    }
                }
                let idx = k * cells + b;
                self.latest[idx] = best[0].1;
                self.previous[idx] = best[1].1;
                self.latest_x[idx] = x;
                self.latest_y[idx] = y;
                self.previous_x[idx] = x;
                self.previous_y[idx] = y;
            }
        }
        self.processed_depth = axial_depth;
        self.processed_feed = feed_per_tooth;
        let feed_per_radian = n as f64 * feed_per_tooth / TAU;
        let mut memo = PassageMemo::default();
        for k in 0..slices {
            for j in 0..n {
                let (phi, r) = now[k * n + j];
                self.edge_chip[k * n + j] = if cutter.in_immersion(phi) {
                    let (s, c) = phi.sin_cos();
                    self.edge_chip(
                        cutter,
                        k,
                        (phi, r),
                        (s, c),
                        j,
                        angle,
                        (x, y),
                        feed_per_radian,
                        (0.0, 0.0),
                        &mut memo,
                    )
                    .chip
                } else {
                    0.0
                };
            }
        }
    }

    pub fn grid(&self) -> &SurfaceGrid {
        &self.grid
    }

    pub fn history(&self) -> &DisplacementHistory {
        &self.history
    }

    /// a_p and f_z at the last history sample (m).
    pub fn processed_inputs(&self) -> (f64, f64) {
        (self.processed_depth, self.processed_feed)
    }

    /// True if the open step spans at least the smallest pitch, so that a tooth may pass
    /// where another passed in the same step (the outputs then settle a copy first).
    pub fn open_step_is_coarse(&self, cutter: &Cutter, angle: f64) -> bool {
        self.history
            .last()
            .is_some_and(|l| angle - l.angle >= cutter.min_pitch())
    }

    pub fn map(&self) -> SurfaceMap {
        SurfaceMap {
            latest: self.latest.clone(),
            latest_x: self.latest_x.clone(),
            latest_y: self.latest_y.clone(),
            previous: self.previous.clone(),
            previous_x: self.previous_x.clone(),
            previous_y: self.previous_y.clone(),
            edge_chip: self.edge_chip.clone(),
        }
    }

    /// The chip of tooth j in slice k at immersion (φ, r) (sin φ, cos φ given), the
    /// spindle at `angle` and the tool displaced by (x, y) in {F}: it meets the latest
    /// cutting passage of the grid cell holding φ, or the one before if the latest is its
    /// own; Δ = θ_i − θ_j + 2π (r_j − r_i) exactly (same slice: independent of φ and z),
    /// and the displacement then is the history at Φ − Δ (`beyond`: its slope per rad
    /// after the last sample), or the one kept in the map if that is older than the
    /// history.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn edge_chip(
        &self,
        cutter: &Cutter,
        k: usize,
        (phi, revolution): (f64, f64),
        (sin, cos): (f64, f64),
        tooth: usize,
        angle: f64,
        (x, y): (f64, f64),
        feed_per_radian: f64,
        beyond: (f64, f64),
        memo: &mut PassageMemo,
    ) -> EdgeChip {
        let idx = k * self.grid.cells() + self.grid.cell_of(phi);
        let own = passage_code(revolution, tooth, cutter.teeth());
        let (code, fx, fy) = if self.latest[idx] == own {
            (
                self.previous[idx],
                self.previous_x[idx],
                self.previous_y[idx],
            )
        } else {
            (self.latest[idx], self.latest_x[idx], self.latest_y[idx])
        };
        if code != memo.code || own != memo.own {
            let (r, i) = decode_passage(code, cutter.teeth());
            memo.gap = (cutter.tooth_angle(i) - cutter.tooth_angle(tooth) + TAU * (revolution - r))
                .max(0.0);
            memo.tooth = i;
            memo.code = code;
            memo.own = own;
        }
        let displacement = self
            .history
            .locate_with(angle - memo.gap, beyond, &mut memo.locator)
            .unwrap_or(Displacement {
                x: fx,
                y: fy,
                dx: 0.0,
                dy: 0.0,
            });
        let runout = cutter.radius_deviation(tooth) - cutter.radius_deviation(memo.tooth);
        EdgeChip {
            chip: chip_thickness(
                feed_per_radian,
                memo.gap,
                sin,
                cos,
                x,
                y,
                &displacement,
                runout,
            ),
            gap: memo.gap,
            previous_tooth: memo.tooth,
            displacement,
        }
    }

    /// Closes the open step at the communication point `now` (its sample: spindle angle,
    /// time, displacement in {F}; the inputs a_p and f_z there; `end_chips[k·N + j]` the
    /// chips of the edges inside the immersion there, NaN elsewhere, as
    /// [`edge_chip`](Self::edge_chip) gives them before this call): commits the sample
    /// and decides every grid centre a tooth crossed in the step, [φ then, φ now). The
    /// chip at the crossing is interpolated linearly in spindle angle between the edge's
    /// chips at the two communication points (MILLING.md Sec. 4: the history is sampled
    /// at the communication points); the tooth cut there iff it is > 0.
    pub fn settle(
        &mut self,
        cutter: &Cutter,
        now: Sample,
        axial_depth: f64,
        feed_per_tooth: f64,
        end_chips: &[f64],
    ) {
        let n = cutter.teeth();
        let slices = cutter.slices();
        let Some(&start) = self.history.last() else {
            self.history.commit(now);
            return;
        };
        self.history.commit(now);
        let d_angle = now.angle - start.angle;
        if d_angle > 0.0 {
            // In a step shorter than the smallest pitch no grid centre is crossed by two
            // teeth, so the crossings are decided as found; else in angle order. Chips
            // are interpolated over steps up to INTERPOLATED_STEP, computed at each
            // crossing over longer ones.
            let coarse = d_angle >= cutter.min_pitch();
            let interpolate = d_angle <= INTERPOLATED_STEP && !coarse;
            let mut scratch = std::mem::take(&mut self.scratch);
            scratch.clear();
            let (dz_old, dz) = (
                cutter.slice_thickness(self.processed_depth),
                cutter.slice_thickness(axial_depth),
            );
            let (entry, exit) = (cutter.entry_angle(), cutter.exit_angle());
            let start_feed = n as f64 * self.processed_feed / TAU;
            let end_feed = n as f64 * feed_per_tooth / TAU;
            let mut memo = PassageMemo::default();
            for j in 0..n {
                let mut from = EdgeAngles::new(cutter, start.angle, j, dz_old);
                let mut to = EdgeAngles::new(cutter, now.angle, j, dz);
                for k in 0..slices {
                    let (pa, ra) = from.next_slice();
                    let (pb, rb) = to.next_slice();
                    if rb == ra && (pb < entry || pa > exit || pb <= pa) {
                        continue; // no grid centre in [φ_a, φ_b)
                    }
                    let ranges = crossing_ranges(&self.grid, (pa, ra), (pb, rb));
                    if ranges.iter().all(|(cells, _)| cells.is_empty()) {
                        continue;
                    }
                    let (g0, gs) = (self.grid.start, self.grid.spacing);
                    let crossing = |cell: usize, rev: f64, chips: (f64, f64)| Crossing {
                        // (the grid centre as in SurfaceGrid::centre)
                        angle: now.angle
                            - ((pb - (g0 + (cell as f64 + 0.5) * gs)) + TAU * (rb - rev)),
                        tooth: j,
                        slice: k,
                        cell,
                        revolution: rev,
                        chips,
                    };
                    if !interpolate {
                        for (cells, rev) in ranges {
                            for cell in cells {
                                scratch.push(crossing(cell, rev, (f64::NAN, f64::NAN)));
                            }
                        }
                        continue;
                    }
                    let e = k * n + j;
                    // The chips at both ends; an edge outside the immersion at an end gets
                    // the chip formula continued there (to the edge at (φ, r), with the
                    // displacement of the sample `at`).
                    let continued =
                        |(phi, r): (f64, f64), at: &Sample, feed: f64, memo: &mut PassageMemo| {
                            let (p, r) = near_immersion(cutter, phi, r);
                            self.edge_chip(
                                cutter,
                                k,
                                (p, r),
                                p.sin_cos(),
                                j,
                                at.angle,
                                (at.x, at.y),
                                feed,
                                (0.0, 0.0),
                                memo,
                            )
                            .chip
                        };
                    let chip_a = if cutter.in_immersion(pa) {
                        self.edge_chip[e]
                    } else {
                        continued((pa, ra), &start, start_feed, &mut memo)
                    };
                    let chip_b = if end_chips[e].is_nan() {
                        continued((pb, rb), &now, end_feed, &mut memo)
                    } else {
                        end_chips[e]
                    };
                    for (cells, rev) in ranges {
                        for cell in cells {
                            let c = crossing(cell, rev, (chip_a, chip_b));
                            self.decide(n, &start, &now, &c);
                        }
                    }
                }
            }
            if !interpolate {
                if coarse {
                    scratch.sort_by(|a, b| a.angle.total_cmp(&b.angle));
                }
                for c in &scratch {
                    self.decide_exactly(cutter, &start, &now, start_feed, c, &mut memo);
                }
            }
            self.scratch = scratch;
        }
        for (e, &h) in end_chips.iter().enumerate().take(n * slices) {
            self.edge_chip[e] = if h.is_nan() { 0.0 } else { h };
        }
        self.processed_depth = axial_depth;
        self.processed_feed = feed_per_tooth;
    }

    /// Decides one crossing: the tooth cut at the grid centre iff its chip interpolated
    /// there is > 0; then its passage becomes the latest of the cell, with the
    /// displacement interpolated at the crossing.
    #[inline]
    fn decide(&mut self, teeth: usize, start: &Sample, now: &Sample, c: &Crossing) {
        let idx = c.slice * self.grid.cells() + c.cell;
        let own = passage_code(c.revolution, c.tooth, teeth);
        if self.latest[idx] == own {
            return;
        }
        let w = ((c.angle - start.angle) / (now.angle - start.angle)).clamp(0.0, 1.0);
        if c.chips.0 + w * (c.chips.1 - c.chips.0) > 0.0 {
            self.previous[idx] = self.latest[idx];
            self.previous_x[idx] = self.latest_x[idx];
            self.previous_y[idx] = self.latest_y[idx];
            self.latest[idx] = own;
            self.latest_x[idx] = start.x + w * (now.x - start.x);
            self.latest_y[idx] = start.y + w * (now.y - start.y);
        }
    }

    /// Decides one crossing of a long step from the chip computed at the grid centre,
    /// the displacement interpolated between the step's samples, the step's f_z.
    fn decide_exactly(
        &mut self,
        cutter: &Cutter,
        start: &Sample,
        now: &Sample,
        feed_per_radian: f64,
        c: &Crossing,
        memo: &mut PassageMemo,
    ) {
        let idx = c.slice * self.grid.cells() + c.cell;
        let own = passage_code(c.revolution, c.tooth, cutter.teeth());
        if self.latest[idx] == own {
            return;
        }
        let w = ((c.angle - start.angle) / (now.angle - start.angle)).clamp(0.0, 1.0);
        let at = (
            start.x + w * (now.x - start.x),
            start.y + w * (now.y - start.y),
        );
        let e = self.edge_chip(
            cutter,
            c.slice,
            (self.grid.centre(c.cell), c.revolution),
            (self.grid.sin[c.cell], self.grid.cos[c.cell]),
            c.tooth,
            c.angle.clamp(start.angle, now.angle),
            at,
            feed_per_radian,
            (0.0, 0.0),
            memo,
        );
        if e.chip > 0.0 {
            self.previous[idx] = self.latest[idx];
            self.previous_x[idx] = self.latest_x[idx];
            self.previous_y[idx] = self.latest_y[idx];
            self.latest[idx] = own;
            self.latest_x[idx] = at.0;
            self.latest_y[idx] = at.1;
        }
    }

    /// Drops the history no chip can need once the spindle is at `angle`: older than
    /// 1 + [`HISTORY_MARGIN`] revolutions.
    pub fn prune(&mut self, angle: f64) {
        self.history.prune(angle - TAU * (1.0 + HISTORY_MARGIN));
    }
}

/// The grid centres an edge crosses from (φ_a, r_a) to (φ_b, r_b), as (cells,
/// revolution) ranges, half-open: from the first centre at or after φ_a up to, excluding,
/// the first at or after φ_b, so that consecutive steps neither skip nor repeat one; at
/// most one revolution's worth.
#[inline]
fn crossing_ranges(
    g: &SurfaceGrid,
    (pa, ra): (f64, f64),
    (pb, rb): (f64, f64),
) -> [(std::ops::Range<usize>, f64); 2] {
    let none = (0..0, 0.0);
    if rb < ra || (rb == ra && pb <= pa) {
        return [none.clone(), none];
    }
    let ia = g.first_centre_from(pa);
    let ib = g.first_centre_from(pb);
    if rb == ra {
        [(ia..ib, ra), none]
    } else if rb - ra == 1.0 {
        [(ia..g.cells(), ra), (0..ib, rb)]
    } else {
        // More than a revolution in one step: the last revolution's crossings only.
        [(ib..g.cells(), rb - 1.0), (0..ib, rb)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cutter::{CutterParameters, MillingMode};
    use std::f64::consts::PI;

    #[test]
    fn tooth_angle_wraps_into_one_revolution() {
        for v in [
            -7.0,
            -TAU,
            -1e-300,
            0.0,
            1.0,
            TAU,
            3.0 * TAU + 0.25,
            1e7 + 0.3,
        ] {
            let (phi, r) = tooth_angle(v, 0.0);
            assert!((0.0..TAU).contains(&phi), "{v}: {phi}");
            assert!((phi + TAU * r - v).abs() <= 1e-15 * v.abs().max(1.0) * 8.0);
            assert_eq!(r, r.round());
        }
    }

    #[test]
    fn floor_and_ceil_are_those_of_std() {
        for v in [
            -3.5,
            -3.0,
            -1e-300,
            -0.0,
            0.0,
            0.2,
            1.0,
            2.9999999999999996,
            1e15 + 0.5,
            5e15,
            -7e15,
            1e300,
            4.4e15,
        ] {
            assert_eq!(floor(v), v.floor(), "{v}");
            assert_eq!(ceil(v), v.ceil(), "{v}");
        }
    }

    #[test]
    fn passage_codes_round_trip() {
        for teeth in [1, 2, 3, 7] {
            for r in [-3.0, -1.0, 0.0, 5.0, 123456789.0] {
                for i in 0..teeth {
                    let c = passage_code(r, i, teeth);
                    assert_eq!(decode_passage(c, teeth), (r, i));
                }
            }
        }
    }

    #[test]
    fn history_interpolates_prunes_and_extrapolates() {
        // x(Φ) = 2 + 3Φ, y(Φ) = −Φ at irregular angles: linear interpolation is exact.
        let angles = [0.0, 0.1, 0.25, 0.3, 0.7, 1.0, 1.05, 2.0];
        let mut h = DisplacementHistory::default();
        for (i, &a) in angles.iter().enumerate() {
            h.commit(Sample {
                angle: a,
                time: i as f64,
                x: 2.0 + 3.0 * a,
                y: -a,
            });
        }
        for a in [0.0, 0.05, 0.25, 0.299, 0.69, 1.02, 1.9999] {
            let d = h.locate(a, (0.0, 0.0)).unwrap();
            assert!((d.x - (2.0 + 3.0 * a)).abs() < 1e-14 && (d.y + a).abs() < 1e-14);
            assert!((d.dx - 3.0).abs() < 1e-12 && (d.dy + 1.0).abs() < 1e-12);
        }
        assert!(h.locate(-0.01, (0.0, 0.0)).is_none());
        let d = h.locate(2.5, (1.0, 2.0)).unwrap();
        assert_eq!((d.x, d.y, d.dx, d.dy), (8.0 + 0.5, -2.0 + 1.0, 1.0, 2.0));
        // A sample at the last angle replaces it.
        h.commit(Sample {
            angle: 2.0,
            time: 9.0,
            x: 0.0,
            y: 0.0,
        });
        assert_eq!(h.len(), angles.len());
        assert_eq!(h.last().unwrap().time, 9.0);
        // Pruning keeps the sample bracketing the cutoff.
        h.prune(0.72);
        assert_eq!(h.samples().next().unwrap().angle, 0.7);
        assert!(h.locate(0.72, (0.0, 0.0)).is_some());
    }

    #[test]
    fn grid_covers_the_immersion() {
        let c = Cutter::new(CutterParameters {
            radial_immersion: 0.3,
            mode: MillingMode::Down,
            ..Default::default()
        })
        .unwrap();
        let g = SurfaceGrid::new(&c);
        assert!(g.spacing() <= 2f64.to_radians());
        let span = c.exit_angle() - c.entry_angle();
        assert!((g.spacing() * g.cells() as f64 - span).abs() < 1e-12);
        assert_eq!(g.cell_of(c.entry_angle()), 0);
        assert_eq!(g.cell_of(c.exit_angle()), g.cells() - 1);
        for b in 0..g.cells() {
            assert_eq!(g.first_centre_from(g.centre(b) - 1e-9), b);
            assert_eq!(g.first_centre_from(g.centre(b) + 1e-9), b + 1);
            assert_eq!(g.cell_of(g.centre(b)), b);
        }
    }

    #[test]
    fn steady_surface_is_left_by_the_preceding_tooth() {
        // Any slice, any angle: the surface met by tooth j was left by the tooth ahead of
        // it, one pitch of spindle angle earlier (variable pitch included).
        let c = Cutter::new(CutterParameters {
            teeth: 3,
            pitch_angles: Some(vec![1.9, 2.3, TAU - 4.2]),
            ..Default::default()
        })
        .unwrap();
        let a_p = 0.8e-3;
        let angle = 12.345;
        let s = RegenerativeSurface::steady(
            &c,
            &SteadyCut {
                angle,
                time: 0.0,
                x: 0.0,
                y: 0.0,
                omega: 3000.0,
                axial_depth: a_p,
                feed_per_tooth: 5e-6,
            },
        );
        let pitch_ahead = |j: usize| {
            if j + 1 < 3 {
                c.tooth_angle(j + 1) - c.tooth_angle(j)
            } else {
                TAU - c.tooth_angle(j)
            }
        };
        let mut checked = 0;
        let mut edges: Vec<EdgeAngles> = (0..3)
            .map(|j| EdgeAngles::new(&c, angle, j, c.slice_thickness(a_p)))
            .collect();
        for k in 0..c.slices() {
            for (j, edge) in edges.iter_mut().enumerate() {
                let (phi, r) = edge.next_slice();
                let z = c.slice_height(a_p, k);
                let direct = tooth_angle(angle, c.tooth_offset(j, z));
                assert!((direct.0 + TAU * direct.1 - phi - TAU * r).abs() < 1e-12);
                if !c.in_immersion(phi) {
                    continue;
                }
                let p = s.edge_chip(
                    &c,
                    k,
                    (phi, r),
                    phi.sin_cos(),
                    j,
                    angle,
                    (0.0, 0.0),
                    3.0 * 5e-6 / TAU,
                    (0.0, 0.0),
                    &mut PassageMemo::default(),
                );
                assert_eq!(p.previous_tooth, (j + 1) % 3);
                assert!((p.gap - pitch_ahead(j)).abs() < 1e-12, "{} {}", p.gap, j);
                // Static chip N f_z Δ / 2π · sin φ.
                let h = 3.0 * 5e-6 * pitch_ahead(j) / TAU * phi.sin();
                assert!((p.chip - h).abs() < 1e-18);
                checked += 1;
            }
        }
        assert!(checked >= c.slices());
        let _ = PI;
    }
}
