//! The reference data of one NMPC horizon: x_ref(τ_k) (k = 0 … N), ū_k = mean of u_ref over
//! [τ_k, τ_k + h] (k < N) and the terminal weight P(τ_N), τ_k = t + k h.
//!
//! **Terminal weight.** [`super::NmpcTerminal::Tvlqr`]: the TVLQR Riccati solution S(τ) along the
//! reference with the NMPC's own (Q, R) ([`crate::tvlqr::solve_tvlqr`], S(T) = the upright LQR's
//! S), linearly interpolated on the TVLQR grid; for τ ≥ T the upright LQR's S. Because the stage
//! cost is h(eᵀQe + R du²) ≈ ∫ (eᵀQe + R du²) dt, S(τ_N) is the consistent cost-to-go of the
//! error left at the horizon's end. [`super::NmpcTerminal::Fixed`]: one matrix for every τ.
//!
//! **Grid table.** x_ref under the default `Flow` interpolation costs up to 16 RK4 steps per
//! evaluation, so the three quantities are tabulated once at construction on τ_j = t_start + j h,
//! j = 0 ..= j_end + 1 (j_end: the reference's end; every later τ sees the held goal, so the
//! last entry stands for all j > j_end). A step whose time is on that grid (to 1e-9 periods —
//! the sampled loops call at t = i h) reads the table; any other time evaluates the reference at
//! τ_k = t + k h directly.

use acrobot_sim::model::State;
use nalgebra::Matrix4;

use crate::reference::Reference;
use crate::tvlqr::TvlqrGains;

/// Where the terminal weight comes from (resolved at construction).
#[derive(Clone, Debug)]
pub(super) enum TerminalSource {
    Fixed(Matrix4<f64>),
    /// TVLQR S on its grid before T, `after` (the upright LQR's S) from T on.
    Tvlqr {
        gains: TvlqrGains,
        after: Matrix4<f64>,
    },
}

impl TerminalSource {
    pub fn at(&self, tau: f64, t_end: f64) -> Matrix4<f64> {
        match self {
            TerminalSource::Fixed(p) => *p,
            TerminalSource::Tvlqr { after, .. } if !tau.is_finite() || tau >= t_end => *after,
            TerminalSource::Tvlqr { gains, .. } => {
                let (t, s) = (&gains.t, &gains.s);
                if tau <= t[0] {
                    return s[0];
                }
                let j = t.partition_point(|&tj| tj <= tau).saturating_sub(1).min(t.len() - 2);
                let w = ((tau - t[j]) / (t[j + 1] - t[j])).clamp(0.0, 1.0);
                s[j] * (1.0 - w) + s[j + 1] * w
            }
        }
    }
}

/// The reference window of the current horizon (filled in place).
pub(super) struct Window {
    pub xr: Vec<State>,
    pub ubar: Vec<f64>,
    pub terminal: Matrix4<f64>,
}

/// The grid table and the on-the-fly evaluation.
#[derive(Clone, Debug)]
pub(super) struct HorizonTable {
    reference: Reference,
    terminal: TerminalSource,
    h: f64,
    xr: Vec<State>,
    ubar: Vec<f64>,
    p: Vec<Matrix4<f64>>,
}

impl HorizonTable {
    pub fn new(reference: Reference, terminal: TerminalSource, h: f64) -> Self {
        let j_end = ((reference.t_end() - reference.t_start()) / h).round() as usize;
        let tau = |j: usize| reference.t_start() + j as f64 * h;
        let xr = (0..=j_end + 1).map(|j| reference.x(tau(j))).collect();
        let ubar = (0..=j_end + 1).map(|j| reference.u_mean(tau(j), tau(j) + h)).collect();
        let p = (0..=j_end + 1).map(|j| terminal.at(tau(j), reference.t_end())).collect();
        Self { reference, terminal, h, xr, ubar, p }
    }

    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    fn grid_index(&self, t: f64) -> Option<usize> {
        let jf = (t - self.reference.t_start()) / self.h;
        let j0 = jf.round();
        (j0 >= 0.0 && (jf - j0).abs() <= 1e-9).then_some(j0 as usize)
    }

    /// Fill `w` for the horizon starting at t (N = w.ubar.len()).
    pub fn fill(&self, t: f64, w: &mut Window) {
        let n = w.ubar.len();
        if let Some(j0) = self.grid_index(t) {
            let last = self.xr.len() - 1;
            for k in 0..=n {
                w.xr[k] = self.xr[(j0 + k).min(last)];
            }
            for k in 0..n {
                w.ubar[k] = self.ubar[(j0 + k).min(last)];
            }
            w.terminal = self.p[(j0 + n).min(last)];
            return;
        }
        let h = self.h;
        for k in 0..=n {
            w.xr[k] = self.reference.x(t + k as f64 * h);
        }
        for k in 0..n {
            let tau = t + k as f64 * h;
            w.ubar[k] = self.reference.u_mean(tau, tau + h);
        }
        w.terminal = self.terminal.at(t + n as f64 * h, self.reference.t_end());
    }
}
