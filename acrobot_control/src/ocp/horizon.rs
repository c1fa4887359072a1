//! Shortest feasible horizon by bisection over T (N fixed).
//!
//! Feasibility of T is decided by the SQP itself: T counts as feasible when the solve ends
//! [`OcpStatus::Solved`](super::OcpStatus::Solved). With [T_lo, T_hi] bracketing the boundary
//! (T_lo infeasible, T_hi feasible), each probe halves the bracket until
//! T_hi − T_lo ≤ `tolerance`; T_min = T_hi is the shortest horizon with a verified solution.
//! Every probe starts from the last feasible solution with its time axis scaled to the probed T
//! (the first from the linear-interpolation guess). A local method can only certify local
//! infeasibility, so the answer is the shortest horizon this solver reaches.

use serde::Serialize;

use super::{solve, InitialGuess, OcpError, OcpSolution, OcpStatus, SqpSettings, SwingUpProblem};

/// Bracket and tolerance of the bisection.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MinHorizonSettings {
    pub t_lo: f64,
    pub t_hi: f64,
    pub tolerance: f64,
    pub max_probes: usize,
}

impl Default for MinHorizonSettings {
    fn default() -> Self {
        Self { t_lo: 2.0, t_hi: 6.0, tolerance: 0.02, max_probes: 30 }
    }
}

impl MinHorizonSettings {
    pub fn validate(&self) -> Result<(), OcpError> {
        if !(self.t_lo.is_finite() && self.t_hi.is_finite() && self.t_lo > 0.0 && self.t_hi > self.t_lo) {
            return Err(OcpError::InvalidSettings(format!("need 0 < t_lo < t_hi, got [{}, {}]", self.t_lo, self.t_hi)));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(OcpError::InvalidSettings(format!("tolerance = {} must be finite and > 0", self.tolerance)));
        }
        if self.max_probes < 2 {
            return Err(OcpError::InvalidSettings("max_probes must be >= 2".into()));
        }
        Ok(())
    }
}

/// One solve of the bisection.
#[derive(Clone, Debug, Serialize)]
pub struct HorizonProbe {
    pub horizon: f64,
    pub status: OcpStatus,
    pub iterations: usize,
    pub cost: f64,
    pub constraint_violation: f64,
    pub solve_time_s: f64,
}

/// The outcome of the search.
#[derive(Clone, Debug)]
pub struct MinHorizonResult {
    /// Shortest horizon with a solved problem (None if even t_hi failed).
    pub t_min: Option<f64>,
    /// Longest horizon found infeasible (None if t_lo was already feasible).
    pub t_infeasible: Option<f64>,
    pub probes: Vec<HorizonProbe>,
    /// The solution at t_min.
    pub solution: Option<OcpSolution>,
    pub method: &'static str,
}

/// Bisection for the shortest horizon with `problem`'s N, bounds and states.
pub fn min_horizon(
    problem: &SwingUpProblem,
    settings: &SqpSettings,
    search: &MinHorizonSettings,
) -> Result<MinHorizonResult, OcpError> {
    problem.validate()?;
    settings.validate()?;
    search.validate()?;
    let mut probes = Vec::new();
    let probe = |t: f64, warm: Option<&OcpSolution>, probes: &mut Vec<HorizonProbe>| -> Result<OcpSolution, OcpError> {
        let pb = SwingUpProblem { horizon: t, ..problem.clone() };
        let guess = match warm {
            Some(s) => InitialGuess::Trajectory(&s.trajectory),
            None => InitialGuess::LinearInterpolation,
        };
        let mut sol = solve(&pb, settings, &guess)?;
        if sol.status != OcpStatus::Solved && warm.is_some() {
            // A warm start can lead into a poor region; retry from the default guess.
            let cold = solve(&pb, settings, &InitialGuess::LinearInterpolation)?;
            if cold.status == OcpStatus::Solved {
                sol = cold;
            }
        }
        probes.push(HorizonProbe {
            horizon: t,
            status: sol.status,
            iterations: sol.iterations,
            cost: sol.cost,
            constraint_violation: sol.constraint_violation,
            solve_time_s: sol.solve_time_s,
        });
        Ok(sol)
    };
    let method =
        "bisection over T (N fixed), feasible = SQP status solved, warm-started from the last feasible solution";
    let hi_sol = probe(search.t_hi, None, &mut probes)?;
    if hi_sol.status != OcpStatus::Solved {
        return Ok(MinHorizonResult { t_min: None, t_infeasible: Some(search.t_hi), probes, solution: None, method });
    }
    let lo_sol = probe(search.t_lo, Some(&hi_sol), &mut probes)?;
    if lo_sol.status == OcpStatus::Solved {
        return Ok(MinHorizonResult {
            t_min: Some(search.t_lo),
            t_infeasible: None,
            probes,
            solution: Some(lo_sol),
            method,
        });
    }
    let (mut lo, mut hi) = (search.t_lo, search.t_hi);
    let mut best = hi_sol;
    while hi - lo > search.tolerance && probes.len() < search.max_probes {
        let mid = 0.5 * (lo + hi);
        let sol = probe(mid, Some(&best), &mut probes)?;
        if sol.status == OcpStatus::Solved {
            hi = mid;
            best = sol;
        } else {
            lo = mid;
        }
    }
    Ok(MinHorizonResult { t_min: Some(hi), t_infeasible: Some(lo), probes, solution: Some(best), method })
}
