//! Forward kinematics as a function of q alone (eq. 11 solved for the dependent
//! coordinates): Newton starts from a first-order prediction off an *anchor*, the
//! converged rigid pose at the nearest point of a grid over q_a centred on q0,
//!
//!   z_start = z* ⊕ G* (q − q*),   q* = (q0 + s k, q_f = 0),  k = round((q_a − q0)/s),
//!
//! with G* the velocity map at the anchor (eq. 16). The start, and so the converged
//! result to the last bit, depends on q only: never on an earlier solve (a warm start
//! would make the right-hand side depend on the order of its calls, and outputs read
//! between steps would change the trajectory). Anchors are memoised; a memo hit and a
//! fresh computation give the same anchor.

use super::kinematics::{Mat9xN, Mechanism, Vec9};
use super::lu9::Lu9;
use super::{ACTUATED, DependentState};
use crate::error::Result;

/// Grid spacing of the anchors per actuated coordinate (m or rad). Half a cell of
/// motion leaves a start error of about (s/2)²/L ≈ 1e-6, two Newton iterations.
pub const ANCHOR_SPACING: f64 = 1e-3;

/// Anchors kept in the memo.
const MEMO: usize = 16;

/// The converged pose at a grid point of q_a (links undeformed) and its velocity map.
#[derive(Debug, Clone)]
struct Anchor {
    key: [i64; ACTUATED],
    q: Vec<f64>,
    dep: DependentState,
    g: Mat9xN,
}

/// The memo of anchors of one mechanism.
#[derive(Debug, Clone)]
pub struct PoseAnchors {
    origin: [f64; ACTUATED],
    list: Vec<Anchor>,
}

impl PoseAnchors {
    /// Anchors on the grid centred on q0.
    pub fn new(q0: [f64; ACTUATED]) -> Self {
        PoseAnchors {
            origin: q0,
            list: Vec::new(),
        }
    }

    fn key(&self, q: &[f64]) -> [i64; ACTUATED] {
        let mut k = [0; ACTUATED];
        for (j, kj) in k.iter_mut().enumerate() {
            *kj = ((q[j] - self.origin[j]) / ANCHOR_SPACING).round() as i64;
        }
        k
    }

    /// The anchor of the grid cell of q (computed and memoised if new): forward
    /// kinematics at the grid point from the prediction off the anchor of q0's cell, or
    /// from the default guess.
    fn anchor(&mut self, mech: &Mechanism, q: &[f64]) -> Result<&Anchor> {
        let key = self.key(q);
        if let Some(i) = self.list.iter().position(|a| a.key == key) {
            return Ok(&self.list[i]);
        }
        let n = mech.independent();
        let mut qs = vec![0.0; n];
        for j in 0..ACTUATED {
            qs[j] = self.origin[j] + key[j] as f64 * ANCHOR_SPACING;
        }
        let mut dep = if key == [0; ACTUATED] {
            mech.initial_guess(&qs)
        } else {
            let origin = self.origin;
            let centre = self.anchor(mech, &origin)?.clone();
            predict(mech, &centre, &qs)
        };
        if mech.forward(&qs, &mut dep).is_err() {
            dep = mech.initial_guess(&qs);
            mech.forward(&qs, &mut dep)?;
        }
        let mut g = Mat9xN::zeros(n);
        mech.velocity_map(&qs, &dep, &mut g)?;
        if self.list.len() >= MEMO {
            self.list.remove(0);
        }
        self.list.push(Anchor { key, q: qs, dep, g });
        Ok(self.list.last().expect("pushed"))
    }

    /// The start of Newton's method at q: the prediction off q's anchor. Non-finite q
    /// give the default guess (forward kinematics then refuses them).
    pub fn start(&mut self, mech: &Mechanism, q: &[f64]) -> Result<DependentState> {
        if q.iter().any(|v| !v.is_finite()) {
            return Ok(mech.initial_guess(q));
        }
        let a = self.anchor(mech, q)?;
        Ok(predict(mech, a, q))
    }

    /// Forward kinematics of the flexible mechanism `mech` at q, with the LU of H_dep at
    /// the solution: a function of q alone.
    pub fn solve(&mut self, mech: &Mechanism, q: &[f64]) -> Result<(DependentState, Lu9)> {
        let mut dep = self.start(mech, q)?;
        let (_, lu) = mech.forward_factored(q, &mut dep)?;
        Ok((dep, lu))
    }

    /// Forward kinematics of the rigid mechanism `rigid` at q_a (the first
    /// [`ACTUATED`] entries of q), from the anchors of the flexible `mech` (whose
    /// anchors are rigid poses): a function of q_a alone.
    pub fn solve_rigid(
        &mut self,
        mech: &Mechanism,
        rigid: &Mechanism,
        q: &[f64],
    ) -> Result<DependentState> {
        let qa = &q[..ACTUATED];
        let mut dep = if qa.iter().any(|v| !v.is_finite()) {
            rigid.initial_guess(qa)
        } else {
            // Only the actuated columns of G* enter: the rigid links have no q_f.
            let a = self.anchor(mech, qa)?;
            predict(mech, a, qa)
        };
        rigid.forward(qa, &mut dep)?;
        Ok(dep)
    }
}

/// z* ⊕ G* (q − q*): the first-order prediction off an anchor (over the entries of q
/// given: q_a alone predicts the rigid pose).
fn predict(mech: &Mechanism, a: &Anchor, q: &[f64]) -> DependentState {
    let mut delta = Vec9::zeros();
    let g = a.g.as_slice();
    for (c, (qc, qs)) in q.iter().zip(&a.q).enumerate() {
        let d = qc - qs;
        if d != 0.0 {
            for r in 0..9 {
                delta[r] += g[9 * c + r] * d;
            }
        }
    }
    let mut dep = a.dep;
    mech.displace(&mut dep, &delta);
    dep
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanism::Geometry;

    fn q_a0() -> [f64; ACTUATED] {
        crate::mechanism::Q_A0
    }

    #[test]
    fn the_solution_depends_on_q_alone_and_matches_a_warm_started_solve() {
        let m = Mechanism::new(Geometry::TABLE1, &[0.0, 0.0], &[1.9, -1.7]);
        let mut q = q_a0().to_vec();
        q[0] += 3.7e-3;
        q[4] -= 1.2e-3;
        q.extend_from_slice(&[
            1e-6, -2e-6, 3e-6, 1e-6, -1e-6, 2e-6, 5e-7, 4e-7, -3e-7, 2e-7, 1e-7, -1e-7,
        ]);
        // Fresh memo, a memo that saw other cells first: the same bits.
        let mut a = PoseAnchors::new(q_a0());
        let (d1, _) = a.solve(&m, &q).unwrap();
        let mut b = PoseAnchors::new(q_a0());
        let mut other = q.clone();
        other[3] += 0.01;
        b.solve(&m, &other).unwrap();
        let (d2, _) = b.solve(&m, &q).unwrap();
        assert_eq!(d1, d2);
        // Against Newton from the default guess (an independent start): round-off.
        let reference = m.forward_from_guess(&q).unwrap();
        assert!((d1.position - reference.position).amax() < 1e-14);
        assert!(d1.orientation.angle_to(&reference.orientation) < 1e-14);
        assert!(m.residual(&q, &d1).amax() < 1e-15);
        // The rigid pose from the same anchors.
        let rigid = Mechanism::rigid(Geometry::TABLE1);
        let r = a.solve_rigid(&m, &rigid, &q).unwrap();
        let r_ref = rigid.forward_from_guess(&q[..ACTUATED]).unwrap();
        assert!((r.position - r_ref.position).amax() < 1e-14);
    }
}
