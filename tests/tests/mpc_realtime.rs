//! Issue 4: real-time discipline of the LTV-MPC — no heap allocation per step in
//! our code (counting global allocator: none at all with the own QP solver; Clarabel's own timer
//! map is the one known allocation per Clarabel solve), typed status + safe fallback when the QP
//! fails (both backends), typed errors for bad settings and references.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use acrobot_control::mpc::{InputSource, MpcError, MpcSettings, MpcTracker, QpBackend, Terminal};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::{Hold, ReferenceTrajectory};
use acrobot_sim::controller::{Controller, SolverStatus};
use acrobot_sim::integrate::rk4_integrate;
use acrobot_sim::model::{dynamics, State};
use acrobot_sim::{AcrobotParams, Integrator, Plant};
use nalgebra::Matrix4;

struct Counting;
static COUNT: AtomicUsize = AtomicUsize::new(0);
static ARMED: AtomicBool = AtomicBool::new(false);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ARMED.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ARMED.load(Ordering::Relaxed) {
            COUNT.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// A 2 s pump-and-return reference made by integrating the model with a known
/// input (not a swing-up; enough to exercise time-varying linearizations and bounds).
fn pumped_reference() -> ReferenceTrajectory {
    let p = AcrobotParams::default();
    let (n, h) = (40, 0.05);
    let t: Vec<f64> = (0..=n).map(|k| k as f64 * h).collect();
    let u: Vec<f64> = (0..n).map(|k| 4.0 * (k as f64 * 0.4).sin()).collect();
    let mut x = vec![State::zeros()];
    for k in 0..n {
        let uk = u[k];
        x.push(rk4_integrate(&mut |_t, y: &State| dynamics(&p, y, uk), t[k], &x[k], h / 20.0, 20));
    }
    ReferenceTrajectory {
        t,
        x: x.iter().map(|v| [v[0], v[1], v[2], v[3]]).collect(),
        u,
        hold: Hold::Zoh,
        params: p,
        solver: serde_json::Value::Null,
    }
}

#[test]
fn steps_do_not_allocate_fall_back_safely_and_reject_bad_input() {
    // One test (the allocation counter is global): the own solver first, then Clarabel.
    for qp in [QpBackend::Own, QpBackend::Clarabel] {
        COUNT.store(0, Ordering::SeqCst);
        check_backend(qp);
    }
}

fn check_backend(qp: QpBackend) {
    let traj = pumped_reference();
    let reference = Reference::new(&traj).unwrap();
    // A generous time cap: the assertions below are about behaviour, not speed, and
    // a loaded machine must not turn a slow solve into a MaxTime fallback here.
    let settings = MpcSettings { max_time_s: 5.0, qp, ..Default::default() };
    let mut mpc = MpcTracker::new(reference.clone(), settings.clone()).unwrap();
    let plant = Plant::new(traj.params, Integrator::Rk4 { substeps: 10 }).unwrap();

    // 1. No allocation inside control(): closed loop with a perturbed start.
    let mut x = State::new(0.05, -0.05, 0.1, 0.0);
    let mut steps = Vec::with_capacity(200);
    let _ = mpc.control(0.0, &x); // first call outside the count (lazy statics, timers)
    for k in 1..150 {
        let t = k as f64 * settings.period;
        ARMED.store(true, Ordering::SeqCst);
        let c = mpc.control(t, &x);
        ARMED.store(false, Ordering::SeqCst);
        steps.push((c.status, mpc.last_step().unwrap().iterations));
        x = plant.step(t, &x, c.u, settings.period).unwrap();
    }
    let allocs = COUNT.load(Ordering::SeqCst);
    let solved = steps.iter().filter(|(s, _)| s.is_ok()).count();
    let max_iter = steps.iter().map(|(_, i)| *i).max().unwrap();
    eprintln!("{qp:?}: allocations in 149 MPC steps: {allocs}; solved {solved}/149; max iterations {max_iter}");
    // Our code allocates nothing per step. Clarabel 0.11.1's solve() re-creates one
    // nested profiling-timer HashMap per call (timers.rs: InnerTimer::reset clears the
    // "solve" children, so "IP iteration"'s map is rebuilt: one ~400 B block, freed
    // again). It cannot be switched off without patching Clarabel; the bound below
    // fails on any allocation of ours (per step or growing).
    let allowed = if qp == QpBackend::Own { 0 } else { 149 };
    assert!(
        allocs <= allowed,
        "{qp:?}: MpcTracker::control allocated {allocs} times in 149 steps (Clarabel accounts for at most 1 per step)"
    );
    assert_eq!(solved, 149);

    // 2. Forced solver failure (1 iteration): a failure status and the shifted previous plan. The
    // measured state is pushed far off the plan so that the own solver's warm start is wrong and one
    // active-set iteration cannot finish (Clarabel never finishes in one).
    let t = 150.0 * settings.period;
    let plan_before: Vec<f64> = mpc.plan().to_vec();
    x += State::new(0.4, -0.4, 2.0, -2.0);
    mpc.set_solver_limits(1, 1.0).unwrap();
    let c = mpc.control(t, &x);
    assert_eq!(c.status, SolverStatus::MaxIterations);
    let info = *mpc.last_step().unwrap();
    assert_eq!(info.source, InputSource::ShiftedPlan);
    let expect = (info.u_ref + plan_before[1]).clamp(-5.0, 5.0);
    assert!((c.u - expect).abs() < 1e-12, "fallback {} != shifted plan {}", c.u, expect);
    // Not consecutive (a gap in time): the reference input alone, saturated.
    let c = mpc.control(t + 1.0, &x);
    assert_eq!(mpc.last_step().unwrap().source, InputSource::Reference);
    assert!(!c.status.is_ok() && c.u.abs() <= 5.0);
    assert!((c.u - reference.u_mean(t + 1.0, t + 1.0 + settings.period).clamp(-5.0, 5.0)).abs() < 1e-12);
    // Limits restored: solves again.
    mpc.set_solver_limits(50, 5.0).unwrap();
    assert!(mpc.control(t + 1.02, &x).status.is_ok());

    // 3. Non-finite measurements: a status, a finite torque, no panic.
    let c = mpc.control(t, &State::new(0.0, f64::NAN, 0.0, 0.0));
    assert_eq!(c.status, SolverStatus::InvalidInput);
    assert!(c.u.is_finite() && c.u.abs() <= 5.0);
    mpc.reset();
    assert!(mpc.last_step().is_none());

    // 4. Bad settings and references are typed errors.
    let bad_p = Matrix4::from_diagonal(&nalgebra::Vector4::new(1.0, 1.0, f64::INFINITY, 1.0));
    for s in [
        MpcSettings { horizon: 0, ..Default::default() },
        MpcSettings { period: -0.02, ..Default::default() },
        MpcSettings { r: f64::NAN, ..Default::default() },
        MpcSettings { terminal: Terminal::Fixed { p: bad_p }, ..Default::default() },
        MpcSettings { terminal: Terminal::RiccatiSweep { extension_s: -1.0 }, ..Default::default() },
        MpcSettings { max_iter: 0, ..Default::default() },
    ] {
        assert!(matches!(MpcTracker::new(reference.clone(), s), Err(MpcError::InvalidSettings(_))));
    }
    let mut broken = traj.clone();
    broken.t[3] = broken.t[2];
    assert!(Reference::new(&broken).is_err());
    let mut broken = traj;
    broken.hold = Hold::Foh; // needs N+1 inputs
    assert!(Reference::new(&broken).is_err());
    assert!(mpc.set_solver_limits(0, 1.0).is_err());
}
