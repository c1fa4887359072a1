//! The MPC's own QP solver (`acrobot_control::mpc::boxqp`, the default backend) against Clarabel
//! on the QPs of real MPC steps, and the stage-grid cache against on-the-fly stages.
//!
//! Clarabel is the independent reference here, run with tight tolerances (1e-12) on the very
//! QP (2H, 2g, lb, ub) the tracker built, read back with `MpcTracker::last_qp`. The QPs come from a
//! closed-loop swing-up on the shipped reference and from perturbed states along it (so that some
//! bounds are active, some not, and the warm starts are sometimes wrong).

use acrobot_control::mpc::{InputSource, MpcSettings, MpcTracker, QpBackend};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_sim::controller::SolverStatus;
use acrobot_sim::{Integrator, Plant, State};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus as ClStatus, SupportedConeT};
use rand::{Rng, SeedableRng};
use tests::peer::swingup_reference_file;

/// Clarabel, tight tolerances: min ½ zᵀPz + qᵀz s.t. lb ≤ z ≤ ub (P dense column-major n × n).
fn clarabel_solve(p: &[f64], q: &[f64], lb: &[f64], ub: &[f64]) -> (Vec<f64>, f64) {
    let n = q.len();
    let (mut colptr, mut rowval, mut vals) = (vec![0], vec![], vec![]);
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            vals.push(p[j * n + i]);
        }
        colptr.push(rowval.len());
    }
    let pm = CscMatrix::new(n, n, colptr, rowval, vals);
    let a = CscMatrix::new(
        2 * n,
        n,
        (0..=n).map(|j| 2 * j).collect(),
        (0..n).flat_map(|j| [j, n + j]).collect(),
        (0..n).flat_map(|_| [1.0, -1.0]).collect(),
    );
    let b: Vec<f64> = ub.iter().copied().chain(lb.iter().map(|v| -v)).collect();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(500)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .tol_ktratio(1e-10)
        .static_regularization_constant(1e-13)
        .iterative_refinement_reltol(1e-15)
        .iterative_refinement_abstol(1e-15)
        .iterative_refinement_max_iter(50)
        .build()
        .unwrap();
    let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
    let mut s = DefaultSolver::new(&pm, q, &a, &b, &cones, settings).unwrap();
    s.solve();
    assert!(matches!(s.solution.status, ClStatus::Solved | ClStatus::AlmostSolved), "{:?}", s.solution.status);
    (s.solution.x.clone(), s.solution.obj_val)
}

fn swingup() -> (ReferenceTrajectory, Reference) {
    let traj = ReferenceTrajectory::load(&swingup_reference_file()).unwrap();
    let reference = Reference::new(&traj).unwrap();
    (traj, reference)
}

/// Clarabel's solution polished into an exact KKT point, starting from Clarabel's own active set.
///
/// Clarabel's interior-point z is only as accurate as its stopping rule allows on these QPs: at
/// weakly active bounds (multiplier ≈ 0, e.g. while the reference input itself saturates) it stops
/// ~1e-6 inside the bound even with 1e-12 tolerances (measured: up to 1.9e-6). The polish:
/// coordinates within 1e-5 of a bound are held there, the rest solve H_FF z_F = −(q_F + H_FA z_A)
/// (nalgebra Cholesky); violated bounds are added and multipliers below −1e-11·(1 + ‖q‖∞) released
/// until nothing changes (a few rounds). The result is accepted only when it passes the KKT check
/// (feasible, free gradient ≈ 0, multipliers ≥ −tolerance).
fn polished(p: &[f64], q: &[f64], lb: &[f64], ub: &[f64], x: &[f64]) -> Vec<f64> {
    let n = q.len();
    let hm = nalgebra::DMatrix::from_column_slice(n, n, p);
    let near = |v: f64, b: f64| (v - b).abs() <= 1e-5 * (1.0 + b.abs());
    // 0 free, −1 at lb, +1 at ub.
    let mut side: Vec<i8> = (0..n)
        .map(|i| {
            if near(x[i], lb[i]) {
                -1
            } else if near(x[i], ub[i]) {
                1
            } else {
                0
            }
        })
        .collect();
    let tol = 1e-11 * (1.0 + q.iter().fold(0.0f64, |m, v| m.max(v.abs())));
    let mut z = x.to_vec();
    for _round in 0..50 {
        for i in 0..n {
            z[i] = match side[i] {
                -1 => lb[i],
                1 => ub[i],
                _ => z[i],
            };
        }
        let free: Vec<usize> = (0..n).filter(|&i| side[i] == 0).collect();
        if !free.is_empty() {
            let hff = nalgebra::DMatrix::from_fn(free.len(), free.len(), |a, b| hm[(free[a], free[b])]);
            let rhs = nalgebra::DVector::from_fn(free.len(), |a, _| {
                let i = free[a];
                -q[i] - (0..n).filter(|&k| side[k] != 0).map(|k| hm[(i, k)] * z[k]).sum::<f64>()
            });
            let y = hff.cholesky().expect("H_FF positive definite").solve(&rhs);
            for (a, &i) in free.iter().enumerate() {
                z[i] = y[a];
            }
        }
        let grad = &hm * nalgebra::DVector::from_column_slice(&z) + nalgebra::DVector::from_column_slice(q);
        let mut changed = false;
        for i in 0..n {
            let new = match side[i] {
                0 if z[i] < lb[i] - 1e-12 => -1,
                0 if z[i] > ub[i] + 1e-12 => 1,
                -1 if grad[i] < -tol => 0,
                1 if grad[i] > tol => 0,
                s => s,
            };
            changed |= new != side[i];
            side[i] = new;
        }
        if !changed {
            for i in 0..n {
                assert!(z[i] >= lb[i] - 1e-12 && z[i] <= ub[i] + 1e-12, "polished point infeasible at {i}");
                assert!(side[i] != 0 || grad[i].abs() <= tol, "polished free gradient {i} = {}", grad[i]);
            }
            return z;
        }
    }
    panic!("the polish of Clarabel's solution did not settle");
}

/// Compare the tracker's last solution and objective with Clarabel's on its last QP.
/// Returns (max |Δz| to the polished Clarabel point, to the raw Clarabel point, |Δobjective|, active bounds).
fn compare_last(mpc: &MpcTracker) -> (f64, f64, f64, usize) {
    let (p, q, lb, ub) = mpc.last_qp();
    let (x, obj) = clarabel_solve(p, q, lb, ub);
    let z_ref = polished(p, q, lb, ub, &x);
    let ours = mpc.plan();
    let max_diff = |r: &[f64]| ours.iter().zip(r).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let ours_obj = mpc.last_step().unwrap().objective;
    let active = ours.iter().zip(lb.iter().zip(ub)).filter(|(z, (l, u))| **z <= **l || **z >= **u).count();
    (max_diff(&z_ref), max_diff(&x), (ours_obj - obj).abs(), active)
}

#[test]
fn own_qp_solutions_equal_clarabel_on_the_swingup_qps() {
    let (traj, reference) = swingup();
    let settings = MpcSettings { max_time_s: 5.0, ..Default::default() };
    assert_eq!(settings.qp, QpBackend::Own);
    let mut mpc = MpcTracker::new(reference.clone(), settings.clone()).unwrap();
    let mut probe = MpcTracker::new(reference.clone(), settings.clone()).unwrap();
    let plant = Plant::new(traj.params, Integrator::Rk4 { substeps: 10 }).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let h = settings.period;
    let mut x = reference.x(0.0);
    let (mut worst_z, mut worst_raw, mut worst_obj) = (0.0f64, 0.0f64, 0.0f64);
    let (mut with_active, mut without_active, mut qps, mut max_iter) = (0, 0, 0, 0);
    let steps = ((reference.t_end() - reference.t_start()) / h).round() as usize + 25;
    for i in 0..steps {
        let t = i as f64 * h;
        let c = mpc.step(t, &x);
        assert_eq!(c.status, SolverStatus::Solved, "step {i}");
        let mut record = |m: &MpcTracker| {
            let (dz, draw, dobj, active) = compare_last(m);
            worst_z = worst_z.max(dz);
            worst_raw = worst_raw.max(draw);
            worst_obj = worst_obj.max(dobj);
            qps += 1;
            max_iter = max_iter.max(m.last_step().unwrap().iterations);
            if active > 0 {
                with_active += 1;
            } else {
                without_active += 1;
            }
        };
        record(&mpc);
        // Perturbed states at the same time (the probe's warm start is its previous, unrelated plan).
        for scale in [0.05, 0.3] {
            let d = State::from_fn(|k, _| scale * rng.gen_range(-1.0..1.0) * if k < 2 { 1.0 } else { 3.0 });
            let pc = probe.step(t, &(x + d));
            assert_eq!(pc.status, SolverStatus::Solved, "probe step {i}, scale {scale}");
            record(&probe);
        }
        x = plant.step(t, &x, c.u, h).unwrap();
    }
    eprintln!(
        "{qps} MPC QPs: max |z_own − z_clarabel,polished| = {worst_z:.2e} \
         (raw Clarabel 1e-12 tolerances: {worst_raw:.2e}), \
         max |J_own − J_clarabel| = {worst_obj:.2e}; \
         {with_active} with active bounds, {without_active} without; max {max_iter} active-set iterations"
    );
    assert!(worst_z <= 1e-8, "max |Δz| = {worst_z:e}");
    assert!(worst_raw <= 1e-5, "max |Δz| to raw Clarabel = {worst_raw:e}");
    assert!(worst_obj <= 1e-8, "max |ΔJ| = {worst_obj:e}");
    assert!(with_active >= 50 && without_active >= 50, "{with_active} active / {without_active} inactive QPs");
}

#[test]
fn own_and_clarabel_backends_track_the_swingup_alike() {
    // The same closed loop with either backend. Clarabel's default tolerances (1e-8 on the gap) leave
    // its z up to ~1e-4 off on the weakly active bounds of these ill-conditioned QPs (measured: max
    // |Δu| 4.2e-4 on one step), so the torques agree to 1e-3 and the states at the end to 1e-6.
    let (traj, reference) = swingup();
    let plant = Plant::new(traj.params, Integrator::Rk4 { substeps: 10 }).unwrap();
    let h = 0.02;
    let run = |qp| {
        let s = MpcSettings { max_time_s: 5.0, qp, ..Default::default() };
        let mut mpc = MpcTracker::new(reference.clone(), s).unwrap();
        let mut x = reference.x(0.0);
        let mut us = vec![];
        for i in 0..250 {
            let c = mpc.step(i as f64 * h, &x);
            assert!(c.status.is_ok());
            assert_eq!(mpc.last_step().unwrap().source, InputSource::Qp);
            us.push(c.u);
            x = plant.step(i as f64 * h, &x, c.u, h).unwrap();
        }
        (us, x)
    };
    let (u_own, x_own) = run(QpBackend::Own);
    let (u_cl, x_cl) = run(QpBackend::Clarabel);
    let du = u_own.iter().zip(&u_cl).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let dx = (x_own - x_cl).abs().max();
    eprintln!("own vs clarabel closed loop (250 steps): max |Δu| = {du:.2e}, final |Δx| = {dx:.2e}");
    assert!(du < 1e-3 && dx < 1e-6, "max |Δu| = {du:e}, final |Δx| = {dx:e}");
}

#[test]
fn the_stage_grid_cache_equals_on_the_fly_stages() {
    // Cached (default) vs on-the-fly stages, on the grid times the study calls (t = i h) with the
    // same measured states, both backends; and off-grid times take the on-the-fly path.
    let (traj, reference) = swingup();
    let plant = Plant::new(traj.params, Integrator::Rk4 { substeps: 10 }).unwrap();
    for qp in [QpBackend::Own, QpBackend::Clarabel] {
        let s = MpcSettings { max_time_s: 5.0, qp, ..Default::default() };
        let mut cached = MpcTracker::new(reference.clone(), s.clone()).unwrap();
        let mut fly = MpcTracker::new(reference.clone(), s.clone()).unwrap();
        fly.set_grid_cache(false);
        let mut x = reference.x(0.0);
        let (mut du, mut dobj, mut dqp) = (0.0f64, 0.0f64, 0.0f64);
        // Past the reference's end (5 s) into the held goal.
        for i in 0..400 {
            let t = i as f64 * s.period;
            let a = cached.step(t, &x);
            let b = fly.step(t, &x);
            du = du.max((a.u - b.u).abs());
            let (oa, ob) = (cached.last_step().unwrap().objective, fly.last_step().unwrap().objective);
            dobj = dobj.max((oa - ob).abs() / (1.0 + ob.abs()));
            let (pa, qa, la, ua) = cached.last_qp();
            let (pb, qb, lb, ub) = fly.last_qp();
            for (u, v) in pa.iter().chain(qa).chain(la).chain(ua).zip(pb.iter().chain(qb).chain(lb).chain(ub)) {
                dqp = dqp.max((u - v).abs() / (1.0 + v.abs()));
            }
            x = plant.step(t, &x, a.u, s.period).unwrap();
        }
        eprintln!(
            "{qp:?}: cache vs on the fly over 400 steps: max |Δu| {du:.2e}, rel ΔJ {dobj:.2e}, rel ΔQP {dqp:.2e}"
        );
        assert!(du <= 1e-12 && dobj <= 1e-12 && dqp <= 1e-12, "{qp:?}: {du:e} {dobj:e} {dqp:e}");
    }
    // Off the grid (t = 0.013 + i h): the cached tracker computes on the fly, so both agree exactly.
    let s = MpcSettings { max_time_s: 5.0, ..Default::default() };
    let mut cached = MpcTracker::new(reference.clone(), s.clone()).unwrap();
    let mut fly = MpcTracker::new(reference.clone(), s.clone()).unwrap();
    fly.set_grid_cache(false);
    for i in 0..50 {
        let t = 0.013 + i as f64 * s.period;
        let x = reference.x(t) + State::new(0.02, -0.01, 0.05, 0.0);
        assert_eq!(cached.step(t, &x).u, fly.step(t, &x).u, "off-grid t = {t}");
    }
}
