//! Phase timers of the swing-up solve, for profiling (cargo feature `phase-timing`).
//!
//! With the feature on, [`time`] adds the wall time of its closure to a per-thread table
//! indexed by the SQP stage ([`Stage`]: the coarse grid, the fine grid, or a direct solve) and
//! the phase ([`Phase`]); [`take`] returns and clears the table. Without the feature, [`time`]
//! is the closure call itself (no clock read, nothing stored), so the solver pays nothing.
//! `cargo run --release -p acrobot_control --features phase-timing --example swingup_solve`
//! prints the table.

/// Which run of the SQP the time belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// The coarse-grid run of the grid refinement.
    Coarse,
    /// The fine-grid run after the refinement (and the refinement's simulation).
    Fine,
    /// A run on the fine grid from the guess (no refinement, or after a failed one).
    Direct,
}

/// What the time was spent on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Buffers, workspaces and the first model evaluation of a run (`Sqp::new`).
    Setup,
    /// F and its Jacobian at an accepted point.
    Jacobian,
    /// The Hessian blocks: the constraint curvature and its convexification.
    Hessian,
    /// The QP solves (plain, elastic, second-order correction).
    Qp,
    /// The trial points' model evaluations (merit, second-order correction point).
    Trial,
    /// The coarse-to-fine refinement (fine states simulated, multipliers interpolated).
    Refine,
}

/// Number of [`Stage`] values.
pub const STAGES: usize = 3;
/// Number of [`Phase`] values.
pub const PHASES: usize = 6;
/// The phases in table order.
pub const PHASE_LIST: [Phase; PHASES] =
    [Phase::Setup, Phase::Jacobian, Phase::Hessian, Phase::Qp, Phase::Trial, Phase::Refine];

/// Seconds per (stage, phase), and the number of timed calls.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    pub seconds: [[f64; PHASES]; STAGES],
    pub calls: [[u64; PHASES]; STAGES],
}

#[cfg(feature = "phase-timing")]
thread_local! {
    static TABLE: std::cell::Cell<PhaseTimes> = const {
        std::cell::Cell::new(PhaseTimes { seconds: [[0.0; PHASES]; STAGES], calls: [[0; PHASES]; STAGES] })
    };
    static CURRENT: std::cell::Cell<Stage> = const { std::cell::Cell::new(Stage::Direct) };
}

/// Set the stage the following [`time`] calls belong to (this thread).
#[inline]
pub fn set_stage(_stage: Stage) {
    #[cfg(feature = "phase-timing")]
    CURRENT.set(_stage);
}

/// Run `f`, adding its wall time to (current stage, `phase`) when the feature is on.
#[inline(always)]
pub fn time<T>(_phase: Phase, f: impl FnOnce() -> T) -> T {
    #[cfg(feature = "phase-timing")]
    {
        let t0 = std::time::Instant::now();
        let out = f();
        let dt = t0.elapsed().as_secs_f64();
        let mut tab = TABLE.get();
        let (s, p) = (CURRENT.get() as usize, _phase as usize);
        tab.seconds[s][p] += dt;
        tab.calls[s][p] += 1;
        TABLE.set(tab);
        out
    }
    #[cfg(not(feature = "phase-timing"))]
    f()
}

/// The table accumulated on this thread since the last call (all zeros without the feature).
pub fn take() -> PhaseTimes {
    #[cfg(feature = "phase-timing")]
    {
        TABLE.replace(PhaseTimes::default())
    }
    #[cfg(not(feature = "phase-timing"))]
    PhaseTimes::default()
}

/// Whether the crate was built with the timers.
pub const ENABLED: bool = cfg!(feature = "phase-timing");
