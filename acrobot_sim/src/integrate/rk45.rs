//! Adaptive Dormand–Prince RK5(4) with the semantics of scipy's
//! `solve_ivp(method="RK45")`:
//!
//! * the same Butcher tableau, error estimator `E` and dense-output matrix `P`;
//! * error norm: RMS of `h·(Kᵀ E) / scale`, scale = atol + rtol·max(|y|, |y_new|);
//! * step factor `min(10, 0.9·err^(−1/5))` on acceptance (at most 1 right after a
//!   rejection), `max(0.2, 0.9·err^(−1/5))` on rejection;
//! * scipy's `select_initial_step` for the first step (unless `first_step` is given);
//! * `max_step` caps every step; the last step is clipped to land on `t_end`;
//! * every accepted step is reported (scipy's output without `t_eval`), and each
//!   step keeps its quartic dense-output polynomial.

use nalgebra::SVector;

use crate::error::SimError;

const C: [f64; 6] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0];
const A: [[f64; 5]; 6] = [
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
];
const B: [f64; 6] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0];
const E: [f64; 7] =
    [-71.0 / 57600.0, 0.0, 71.0 / 16695.0, -71.0 / 1920.0, 17253.0 / 339200.0, -22.0 / 525.0, 1.0 / 40.0];
const P: [[f64; 4]; 7] = [
    [1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0, -12715105075.0 / 11282082432.0],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0, 87487479700.0 / 32700410799.0],
    [0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0, -10690763975.0 / 1880347072.0],
    [0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0, 701980252875.0 / 199316789632.0],
    [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0, -1453857185.0 / 822651844.0],
    [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0],
];
const SAFETY: f64 = 0.9;
const MIN_FACTOR: f64 = 0.2;
const MAX_FACTOR: f64 = 10.0;
const ERROR_EXPONENT: f64 = -1.0 / 5.0;

/// Tolerances and step limits (scipy's defaults: rtol 1e-3, atol 1e-6, no max step).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Rk45Options {
    pub rtol: f64,
    pub atol: f64,
    pub max_step: f64,
    /// First step; `None` uses scipy's `select_initial_step`.
    pub first_step: Option<f64>,
    /// Cap on accepted + rejected steps, so a stiff or blown-up problem ends with an error.
    pub max_steps: usize,
}

impl Default for Rk45Options {
    fn default() -> Self {
        Self { rtol: 1e-3, atol: 1e-6, max_step: f64::INFINITY, first_step: None, max_steps: 10_000_000 }
    }
}

impl Rk45Options {
    /// The course's `simulate_acrobot` settings: max_step 0.01, rtol 1e-6, atol 1e-8.
    pub fn course() -> Self {
        Self { rtol: 1e-6, atol: 1e-8, max_step: 0.01, ..Self::default() }
    }

    /// Tight tolerances for validation runs.
    pub fn tight(rtol: f64) -> Self {
        Self { rtol, atol: rtol * 1e-2, ..Self::default() }
    }

    pub fn with_max_step(mut self, max_step: f64) -> Self {
        self.max_step = max_step;
        self
    }

    /// Checked like scipy's `validate_tol` / `validate_max_step` (scipy warns and
    /// raises rtol below 100·eps; here that is an error).
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.rtol.is_finite() && self.rtol >= 100.0 * f64::EPSILON) {
            return Err(SimError::InvalidSettings(format!("rtol = {} must be finite and >= 100*eps", self.rtol)));
        }
        if !(self.atol.is_finite() && self.atol >= 0.0) {
            return Err(SimError::InvalidSettings(format!("atol = {} must be finite and >= 0", self.atol)));
        }
        if self.max_step.is_nan() || self.max_step <= 0.0 {
            return Err(SimError::InvalidSettings(format!("max_step = {} must be > 0", self.max_step)));
        }
        if let Some(h) = self.first_step {
            if !(h.is_finite() && h > 0.0) {
                return Err(SimError::InvalidSettings(format!("first_step = {h} must be finite and > 0")));
            }
        }
        Ok(())
    }
}

/// One accepted step's dense output: y(t) for t in [t_old, t_old + h].
#[derive(Clone, Debug)]
pub struct DenseSegment<const N: usize> {
    pub t_old: f64,
    pub h: f64,
    pub y_old: SVector<f64, N>,
    /// Q = Kᵀ P (N×4), columns multiply x, x², x³, x⁴ with x = (t − t_old)/h.
    pub q: [SVector<f64, N>; 4],
}

impl<const N: usize> DenseSegment<N> {
    /// Evaluate the interpolant (scipy's `RkDenseOutput._call_impl`).
    pub fn eval(&self, t: f64) -> SVector<f64, N> {
        let x = (t - self.t_old) / self.h;
        let (p1, p2, p3, p4) = (x, x * x, x * x * x, x * x * x * x);
        self.y_old + (self.q[0] * p1 + self.q[1] * p2 + self.q[2] * p3 + self.q[3] * p4) * self.h
    }
}

/// The accepted steps of one solve, with dense output.
#[derive(Clone, Debug)]
pub struct Rk45Solution<const N: usize> {
    pub t: Vec<f64>,
    pub y: Vec<SVector<f64, N>>,
    pub segments: Vec<DenseSegment<N>>,
    /// Right-hand-side evaluations (scipy's `nfev`).
    pub nfev: usize,
    pub rejected: usize,
}

impl<const N: usize> Rk45Solution<N> {
    /// y(t) from the dense output (clamped to the solved interval).
    pub fn sol(&self, t: f64) -> SVector<f64, N> {
        if self.segments.is_empty() {
            return self.y[0];
        }
        let t0 = self.t[0];
        let forward = self.t.last().copied().unwrap_or(t0) >= t0;
        // Segment i covers [t[i], t[i+1]].
        let idx = if forward {
            self.t.partition_point(|&ti| ti <= t).saturating_sub(1)
        } else {
            self.t.partition_point(|&ti| ti >= t).saturating_sub(1)
        };
        let idx = idx.min(self.segments.len() - 1);
        self.segments[idx].eval(t)
    }

    pub fn final_state(&self) -> SVector<f64, N> {
        *self.y.last().expect("a solution holds at least the initial state")
    }
}

/// The Dormand–Prince integrator; stateless apart from its options.
#[derive(Clone, Copy, Debug, Default)]
pub struct Rk45 {
    pub options: Rk45Options,
}

#[inline]
fn rms<const N: usize>(v: &SVector<f64, N>) -> f64 {
    (v.norm_squared() / N as f64).sqrt()
}

impl Rk45 {
    pub fn new(options: Rk45Options) -> Result<Self, SimError> {
        options.validate()?;
        Ok(Self { options })
    }

    /// scipy's `select_initial_step` for a method of error-estimator order 4.
    fn initial_step<const N: usize, F>(
        &self,
        f: &mut F,
        t0: f64,
        y0: &SVector<f64, N>,
        t_bound: f64,
        f0: &SVector<f64, N>,
        direction: f64,
    ) -> f64
    where
        F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
    {
        let interval = (t_bound - t0).abs();
        if interval == 0.0 {
            return 0.0;
        }
        let (rtol, atol) = (self.options.rtol, self.options.atol);
        let scale = y0.map(|v| atol + v.abs() * rtol);
        let d0 = rms(&y0.component_div(&scale));
        let d1 = rms(&f0.component_div(&scale));
        let h0 = if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { 0.01 * d0 / d1 };
        let h0 = h0.min(interval);
        let y1 = y0 + f0 * (h0 * direction);
        let f1 = f(t0 + h0 * direction, &y1);
        let d2 = rms(&(f1 - f0).component_div(&scale)) / h0;
        let h1 = if d1 <= 1e-15 && d2 <= 1e-15 { (h0 * 1e-3).max(1e-6) } else { (0.01 / d1.max(d2)).powf(1.0 / 5.0) };
        (100.0 * h0).min(h1).min(interval).min(self.options.max_step)
    }

    /// Integrate from (t0, y0) to t_end, keeping every accepted step and its dense output.
    pub fn solve<const N: usize, F>(
        &self,
        mut f: F,
        t0: f64,
        y0: &SVector<f64, N>,
        t_end: f64,
    ) -> Result<Rk45Solution<N>, SimError>
    where
        F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
    {
        let mut out = Rk45Solution { t: vec![t0], y: vec![*y0], segments: Vec::new(), nfev: 0, rejected: 0 };
        self.drive(
            &mut f,
            t0,
            y0,
            t_end,
            |seg, t, y| {
                out.t.push(t);
                out.y.push(*y);
                out.segments.push(seg.clone());
            },
            &mut out.nfev,
            &mut out.rejected,
        )?;
        Ok(out)
    }

    /// Integrate from (t0, y0) to t_end and return only the final state (no allocation).
    pub fn solve_final<const N: usize, F>(
        &self,
        mut f: F,
        t0: f64,
        y0: &SVector<f64, N>,
        t_end: f64,
    ) -> Result<SVector<f64, N>, SimError>
    where
        F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
    {
        let mut last = *y0;
        let (mut nfev, mut rejected) = (0, 0);
        self.drive(&mut f, t0, y0, t_end, |_, _, y| last = *y, &mut nfev, &mut rejected)?;
        Ok(last)
    }

    /// The stepping loop (scipy's `RungeKutta._step_impl`), calling `on_step` per accepted step.
    #[allow(clippy::too_many_arguments)]
    fn drive<const N: usize, F, S>(
        &self,
        f: &mut F,
        t0: f64,
        y0: &SVector<f64, N>,
        t_end: f64,
        mut on_step: S,
        nfev: &mut usize,
        rejected: &mut usize,
    ) -> Result<(), SimError>
    where
        F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
        S: FnMut(&DenseSegment<N>, f64, &SVector<f64, N>),
    {
        self.options.validate()?;
        if !(t0.is_finite() && t_end.is_finite()) {
            return Err(SimError::InvalidSettings(format!("time span [{t0}, {t_end}] is not finite")));
        }
        if y0.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFinite { what: "initial state", value: y0.iter().copied().collect() });
        }
        if t_end == t0 {
            return Ok(());
        }
        let direction = if t_end > t0 { 1.0 } else { -1.0 };
        let (rtol, atol, max_step) = (self.options.rtol, self.options.atol, self.options.max_step);
        let mut t = t0;
        let mut y = *y0;
        let mut fy = f(t, &y);
        *nfev += 1;
        let mut h_abs = match self.options.first_step {
            Some(h) => h.min((t_end - t0).abs()),
            None => {
                *nfev += 1;
                self.initial_step(f, t0, &y, t_end, &fy, direction)
            }
        };
        let mut k = [SVector::<f64, N>::zeros(); 7];
        let mut steps = 0usize;
        while direction * (t_end - t) > 0.0 {
            let min_step = 10.0 * (next_toward(t, direction) - t).abs();
            h_abs = if h_abs > max_step {
                max_step
            } else if h_abs < min_step {
                min_step
            } else {
                h_abs
            };
            let mut step_rejected = false;
            loop {
                steps += 1;
                if steps > self.options.max_steps {
                    return Err(SimError::IntegrationFailed {
                        t,
                        reason: format!("more than {} steps", self.options.max_steps),
                    });
                }
                if h_abs < min_step {
                    return Err(SimError::IntegrationFailed {
                        t,
                        reason: "required step size is less than spacing between numbers".into(),
                    });
                }
                let mut h = h_abs * direction;
                let mut t_new = t + h;
                if direction * (t_new - t_end) > 0.0 {
                    t_new = t_end;
                }
                h = t_new - t;
                h_abs = h.abs();

                // rk_step
                k[0] = fy;
                for s in 1..6 {
                    let mut dy = SVector::<f64, N>::zeros();
                    for (j, kj) in k.iter().enumerate().take(s) {
                        dy += kj * A[s][j];
                    }
                    k[s] = f(t + C[s] * h, &(y + dy * h));
                }
                let mut acc = SVector::<f64, N>::zeros();
                for (j, kj) in k.iter().enumerate().take(6) {
                    acc += kj * B[j];
                }
                let y_new = y + acc * h;
                let f_new = f(t + h, &y_new);
                k[6] = f_new;
                *nfev += 6;
                if y_new.iter().any(|v| !v.is_finite()) {
                    return Err(SimError::IntegrationFailed { t, reason: "state became non-finite".into() });
                }

                let mut err = SVector::<f64, N>::zeros();
                for (j, kj) in k.iter().enumerate() {
                    err += kj * E[j];
                }
                let scale = SVector::<f64, N>::from_fn(|i, _| atol + y[i].abs().max(y_new[i].abs()) * rtol);
                let error_norm = rms(&(err * h).component_div(&scale));

                if error_norm < 1.0 {
                    let mut factor = if error_norm == 0.0 {
                        MAX_FACTOR
                    } else {
                        MAX_FACTOR.min(SAFETY * error_norm.powf(ERROR_EXPONENT))
                    };
                    if step_rejected {
                        factor = factor.min(1.0);
                    }
                    h_abs *= factor;
                    let mut q = [SVector::<f64, N>::zeros(); 4];
                    for (c, qc) in q.iter_mut().enumerate() {
                        for (j, kj) in k.iter().enumerate() {
                            *qc += kj * P[j][c];
                        }
                    }
                    let seg = DenseSegment { t_old: t, h, y_old: y, q };
                    t = t_new;
                    y = y_new;
                    fy = f_new;
                    on_step(&seg, t, &y);
                    break;
                } else {
                    h_abs *= MIN_FACTOR.max(SAFETY * error_norm.powf(ERROR_EXPONENT));
                    step_rejected = true;
                    *rejected += 1;
                }
            }
        }
        Ok(())
    }
}

/// The next representable f64 after `t` in `direction` (numpy's `nextafter(t, ±inf)`).
fn next_toward(t: f64, direction: f64) -> f64 {
    if t.is_nan() {
        return t;
    }
    if t == 0.0 {
        return direction * f64::from_bits(1);
    }
    let bits = t.to_bits();
    let up = (t > 0.0) == (direction > 0.0);
    f64::from_bits(if up { bits + 1 } else { bits - 1 })
}
