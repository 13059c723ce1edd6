//! Canonical test problems with known solutions or published reference values, for checking
//! the integrators (and for benchmarks).

use super::OdeSystem;

/// Damped linear oscillator x'' + 2ζω x' + ω² x = 0 in the scaled state y = (x, x'/ω):
/// y1' = ω y2, y2' = −ω y1 − 2ζω y2.
#[derive(Debug, Clone)]
pub struct LinearOscillator {
    /// Natural angular frequency ω (rad/s).
    pub omega: f64,
    /// Damping ratio ζ, 0 ≤ ζ < 1.
    pub zeta: f64,
}

impl LinearOscillator {
    /// Exact state at time t from y0 at time 0 (underdamped case):
    /// x = e^(−ζωt) (x0 cos ω_d t + (v0 + ζω x0)/ω_d sin ω_d t), ω_d = ω√(1−ζ²).
    pub fn exact(&self, t: f64, y0: [f64; 2]) -> [f64; 2] {
        let (w, z) = (self.omega, self.zeta);
        let sigma = z * w;
        let wd = w * (1.0 - z * z).sqrt();
        let (x0, v0) = (y0[0], y0[1] * w);
        let (s, c) = (wd * t).sin_cos();
        let e = (-sigma * t).exp();
        let x = e * (x0 * c + (v0 + sigma * x0) / wd * s);
        let v = e * (v0 * c - (w * w * x0 + sigma * v0) / wd * s);
        [x, v / w]
    }
}

impl OdeSystem for LinearOscillator {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), String> {
        dy[0] = self.omega * y[1];
        dy[1] = -self.omega * y[0] - 2.0 * self.zeta * self.omega * y[1];
        Ok(())
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _f: &[f64],
        jac: &mut [f64],
    ) -> Option<Result<(), String>> {
        jac.copy_from_slice(&[0.0, -self.omega, self.omega, -2.0 * self.zeta * self.omega]);
        Some(Ok(()))
    }
}

/// Van der Pol oscillator in the stiff form y1' = y2, y2' = μ((1 − y1²) y2 − y1).
///
/// With μ = 1/ε this is Hairer's scaled form (ε = 1e-6 for μ = 1e6); the relaxation period
/// is ≈ (3 − 2 ln 2) ≈ 1.61 for large μ, whatever μ.
#[derive(Debug, Clone)]
pub struct VanDerPol {
    /// Stiffness parameter μ.
    pub mu: f64,
    /// Provide the analytic Jacobian (else the integrator uses finite differences).
    pub analytic_jacobian: bool,
}

impl OdeSystem for VanDerPol {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), String> {
        dy[0] = y[1];
        dy[1] = self.mu * ((1.0 - y[0] * y[0]) * y[1] - y[0]);
        Ok(())
    }
    fn jacobian(
        &mut self,
        _t: f64,
        y: &[f64],
        _f: &[f64],
        jac: &mut [f64],
    ) -> Option<Result<(), String>> {
        if !self.analytic_jacobian {
            return None;
        }
        jac[0] = 0.0;
        jac[1] = self.mu * (-2.0 * y[0] * y[1] - 1.0);
        jac[2] = 1.0;
        jac[3] = self.mu * (1.0 - y[0] * y[0]);
        Some(Ok(()))
    }
}

/// Robertson's chemical kinetics: y1' = −0.04 y1 + 1e4 y2 y3,
/// y2' = 0.04 y1 − 1e4 y2 y3 − 3e7 y2², y3' = 3e7 y2²; y(0) = (1, 0, 0); y1 + y2 + y3 = 1.
#[derive(Debug, Clone, Default)]
pub struct Robertson;

impl OdeSystem for Robertson {
    fn dim(&self) -> usize {
        3
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), String> {
        let r1 = 0.04 * y[0];
        let r2 = 1e4 * y[1] * y[2];
        let r3 = 3e7 * y[1] * y[1];
        dy[0] = -r1 + r2;
        dy[1] = r1 - r2 - r3;
        dy[2] = r3;
        Ok(())
    }
    fn jacobian(
        &mut self,
        _t: f64,
        y: &[f64],
        _f: &[f64],
        jac: &mut [f64],
    ) -> Option<Result<(), String>> {
        // Columns ∂f/∂y1, ∂f/∂y2, ∂f/∂y3.
        jac.copy_from_slice(&[
            -0.04,
            0.04,
            0.0,
            1e4 * y[2],
            -1e4 * y[2] - 6e7 * y[1],
            6e7 * y[1],
            1e4 * y[1],
            -1e4 * y[1],
            0.0,
        ]);
        Some(Ok(()))
    }
}

/// Stiff linear system with eigenvalues λ_slow, λ_fast (eigenvectors (1, 1), (1, −1)),
/// driven towards g(t) = (sin t, cos t) (Prothero–Robinson type):
/// y' = A (y − g(t)) + g'(t), with exact solution y = g(t) + e^(At) (y0 − g(0)).
#[derive(Debug, Clone)]
pub struct StiffLinear {
    /// Slow eigenvalue (e.g. −1).
    pub lambda_slow: f64,
    /// Fast eigenvalue (e.g. −1e6).
    pub lambda_fast: f64,
}

impl StiffLinear {
    /// A = ½ [[λs + λf, λs − λf], [λs − λf, λs + λf]], row-major.
    fn matrix(&self) -> [[f64; 2]; 2] {
        let (p, m) = (
            0.5 * (self.lambda_slow + self.lambda_fast),
            0.5 * (self.lambda_slow - self.lambda_fast),
        );
        [[p, m], [m, p]]
    }

    /// Exact solution at t from y0 at time 0.
    pub fn exact(&self, t: f64, y0: [f64; 2]) -> [f64; 2] {
        let (d1, d2) = (y0[0], y0[1] - 1.0);
        let (slow, fast) = (0.5 * (d1 + d2), 0.5 * (d1 - d2));
        let (es, ef) = ((self.lambda_slow * t).exp(), (self.lambda_fast * t).exp());
        [
            t.sin() + slow * es + fast * ef,
            t.cos() + slow * es - fast * ef,
        ]
    }

    /// Component of y − g(t) along the fast eigenvector, ((y − g)_1 − (y − g)_2)/2.
    pub fn fast_component(t: f64, y: &[f64]) -> f64 {
        0.5 * ((y[0] - t.sin()) - (y[1] - t.cos()))
    }
}

impl OdeSystem for StiffLinear {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), String> {
        let a = self.matrix();
        let (s, c) = t.sin_cos();
        let d = [y[0] - s, y[1] - c];
        dy[0] = a[0][0] * d[0] + a[0][1] * d[1] + c;
        dy[1] = a[1][0] * d[0] + a[1][1] * d[1] - s;
        Ok(())
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _f: &[f64],
        jac: &mut [f64],
    ) -> Option<Result<(), String>> {
        let a = self.matrix();
        jac.copy_from_slice(&[a[0][0], a[1][0], a[0][1], a[1][1]]);
        Some(Ok(()))
    }
}

/// Quadrature problem y' = p(t) = Σ_k a_k t^k (one component), exact y = y0 + Σ a_k t^(k+1)/(k+1).
#[derive(Debug, Clone)]
pub struct Polynomial {
    /// Coefficients a_0, a_1, ... of p.
    pub coeffs: Vec<f64>,
}

impl Polynomial {
    /// p(t) by Horner's rule.
    fn value(&self, t: f64) -> f64 {
        self.coeffs.iter().rev().fold(0.0, |acc, a| acc * t + a)
    }

    /// ∫_0^t p.
    pub fn integral(&self, t: f64) -> f64 {
        self.coeffs
            .iter()
            .enumerate()
            .rev()
            .fold(0.0, |acc, (k, a)| acc * t + a / (k + 1) as f64)
            * t
    }
}

impl OdeSystem for Polynomial {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, _y: &[f64], dy: &mut [f64]) -> Result<(), String> {
        dy[0] = self.value(t);
        Ok(())
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _f: &[f64],
        jac: &mut [f64],
    ) -> Option<Result<(), String>> {
        jac[0] = 0.0;
        Some(Ok(()))
    }
}

/// A system declared of second order (`OdeSystem::second_order`), otherwise `S` itself:
/// for Radau's reduced Newton systems on the problems above whose first half of f is the
/// second half of y (Van der Pol).
#[derive(Debug, Clone)]
pub struct SecondOrder<S>(pub S);

impl<S: OdeSystem> OdeSystem for SecondOrder<S> {
    fn dim(&self) -> usize {
        self.0.dim()
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), String> {
        self.0.rhs(t, y, dy)
    }
    fn jacobian(
        &mut self,
        t: f64,
        y: &[f64],
        f: &[f64],
        jac: &mut [f64],
    ) -> Option<Result<(), String>> {
        self.0.jacobian(t, y, f, jac)
    }
    fn second_order(&self) -> bool {
        true
    }
}

/// One equation y' = f(t, y) with f a closure (an Err: f cannot be evaluated there), for
/// the integrators' failure tests.
pub struct ScalarOde<F>(pub F);

impl<F: FnMut(f64, f64) -> Result<f64, String>> OdeSystem for ScalarOde<F> {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), String> {
        dy[0] = (self.0)(t, y[0])?;
        Ok(())
    }
}
