//! `acrobot report`: the course notebook, completed, as one Markdown file.
//!
//! Every number is computed while the report is generated, by calling the
//! libraries (nothing is copied from earlier runs):
//!
//! * Task 1 — passive motion from x0 = [0.3, 0.4, 0, 0] (scipy-style RK45),
//!   energy drift E(t) − E(0) as the accuracy check, figure of θ1, θ2 and E;
//! * Task 2 — upright equilibrium residual ‖f(x*, u*)‖, A and B, rank of the
//!   controllability matrix [B AB A²B A³B], open-loop eigenvalues; LQR for the
//!   course's three weight choices: K, closed-loop eigenvalues, CARE residual,
//!   and the 2 % settling times of u = u* − K (x − x*) on the nonlinear plant
//!   from x0 = [π + 0.1, −0.1, 0, 0];
//! * Task 3.1 — the minimum-effort swing-up (multiple shooting + SQP): status,
//!   cost ∫u² dt, max |u|, terminal error, figure;
//! * Task 6 — the comparison of recorded runs (the bags given with `--bags`):
//!   the three overlay figures and the metrics table of [`compare`],
//!   and a discussion generated from those metrics, the bags' torque smoothness
//!   and the caller's [`StudyFacts`] ([`discussion`]).
//!
//! The CLI (`acrobot_bringup/src/cmd/report.rs`) adds, through
//! [`ReportOptions::extra`], Tasks 3.2 and 4 (the MPC-tracked swing-up and the
//! hybrid MPC → LQR run, with the `acrobot hybrid` implementation) and Task 5
//! (the shipped PPO policies evaluated with `acrobot_rl::evaluate`). A section
//! whose inputs are missing (Task 6 without two bags) is left out — the report
//! lists the sections it has; no number is ever a placeholder.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use acrobot_control::linearize::{eigen_pairs, linearize, upright_equilibrium};
use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_sim::integrate::Rk45Options;
use acrobot_sim::metrics::settling_times;
use acrobot_sim::model::{energy, upright};
use acrobot_sim::{AcrobotParams, State};
use acrobot_viz::{HLine, Panel, Series};

pub mod compare;
pub mod discussion;
pub mod sections;
pub mod two_hosts;

pub use sections::{study_sections, ExtraSection, StudyOptions};

use compare::{compare, table_markdown};
use discussion::{discussion, smoothness, StudyFacts};

use crate::error::{Result, StudyError};
use crate::recorded::{MetricsSettings, RunSeries};

/// What to put in the report.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    pub out_dir: PathBuf,
    /// Recorded runs for Task 6 (model-based and RL, read by the caller from the bags);
    /// the section needs at least two.
    pub runs: Vec<RunSeries>,
    /// The study's sections (hybrids, policies, robustness); `None` leaves them out.
    pub study: Option<StudyOptions>,
    /// When the report was generated (written in its header when not empty).
    pub generated_at: String,
    /// Solve the swing-up OCP (Task 3.1; a few seconds).
    pub ocp: bool,
    pub params: AcrobotParams,
    /// Sections computed by the caller (e.g. the CLI's hybrid runs), placed after Task 3.1
    /// and before Task 6; their figures must already be in `out_dir/figures/`.
    pub extra: Vec<ExtraSection>,
    /// Numbers measured by the caller for the Task 6 discussion (success rates on seeded
    /// starts, robustness, basins, what each controller needed); without them the
    /// discussion uses the bags alone.
    pub facts: Option<StudyFacts>,
    /// The "Two hosts" section (the LQR loop's delay margin, and the sweep when `sweep` is given).
    pub two_hosts: bool,
    /// A two-host sweep result (`sweep.json` or its folder, from `acrobot sweep --out DIR`).
    pub sweep: Option<PathBuf>,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            out_dir: PathBuf::from("report"),
            runs: Vec::new(),
            study: None,
            generated_at: String::new(),
            ocp: true,
            params: AcrobotParams::default(),
            extra: Vec::new(),
            facts: None,
            two_hosts: false,
            sweep: None,
        }
    }
}

/// The generated report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ReportOutput {
    pub markdown: PathBuf,
    pub figures: Vec<PathBuf>,
    /// Sections in the report, in order.
    pub sections: Vec<String>,
    /// Every headline number, for `--json`.
    pub numbers: serde_json::Value,
}

fn fig(e: acrobot_viz::VizError) -> StudyError {
    StudyError::Figure(e.to_string())
}

fn sim(e: impl std::fmt::Display) -> StudyError {
    StudyError::design("simulation", e)
}

fn mat_md<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> String {
    let mut s = String::from("```\n");
    for i in 0..R {
        let row: Vec<String> = (0..C).map(|j| format!("{:>10.4}", m[(i, j)])).collect();
        s += &format!("[{}]\n", row.join(" "));
    }
    s + "```\n"
}

fn eig_md(ev: &[[f64; 2]]) -> String {
    ev.iter()
        .map(|[re, im]| {
            if im.abs() < 1e-12 {
                format!("{re:.4}")
            } else {
                format!("{re:.4} {} {:.4}i", if *im < 0.0 { "−" } else { "+" }, im.abs())
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

struct Ctx {
    md: String,
    figures: Vec<PathBuf>,
    sections: Vec<String>,
    numbers: serde_json::Map<String, serde_json::Value>,
    fig_dir: PathBuf,
}

impl Ctx {
    fn figure(&mut self, name: &str, title: &str, panels: &[Panel], columns: usize) -> Result<String> {
        let path = self.fig_dir.join(name);
        acrobot_viz::save_panels(&path, title, panels, columns).map_err(fig)?;
        self.figures.push(path);
        Ok(format!("![{title}](figures/{name})\n\n"))
    }
}

fn task1(c: &mut Ctx, p: &AcrobotParams) -> Result<()> {
    let x0 = State::new(0.3, 0.4, 0.0, 0.0);
    // max_step 0.02 s so the figure is smooth (scipy's default tolerances otherwise).
    let traj = acrobot_sim::simulate_continuous(
        p,
        |_, _| 0.0,
        &x0,
        10.0,
        Rk45Options { max_step: 0.02, ..Rk45Options::default() },
    )
    .map_err(sim)?;
    let e0 = energy(p, &x0);
    let drift = traj.x.iter().map(|x| (energy(p, x) - e0).abs()).fold(0.0_f64, f64::max);
    let th1: Vec<f64> = traj.x.iter().map(|x| x[0]).collect();
    let th2: Vec<f64> = traj.x.iter().map(|x| x[1]).collect();
    let e: Vec<f64> = traj.x.iter().map(|x| energy(p, x) - e0).collect();
    let img = c.figure(
        "task1_passive.svg",
        "Task 1: passive motion",
        &[
            Panel::new("Joint angles", "t [s]", "angle [rad]")
                .with(Series::line("θ1", traj.t.clone(), th1))
                .with(Series::line("θ2", traj.t.clone(), th2)),
            Panel::new("Energy drift", "t [s]", "E(t) − E(0) [J]").with(Series::line("E − E0", traj.t.clone(), e)),
        ],
        1,
    )?;
    let xf = traj.x.last().copied().unwrap_or(x0);
    writeln!(c.md, "## Task 1 — the model and passive motion\n").ok();
    writeln!(
        c.md,
        "Passive motion (u = 0) from x0 = [0.3, 0.4, 0, 0] for 10 s with the adaptive RK45 integrator (rtol/atol as scipy's defaults, max step 0.02 s, {} samples). \
         Without friction or input the total energy must stay constant: the largest |E(t) − E(0)| is **{drift:.3e} J** \
         (E(0) = {e0:.4} J), which is the integration error. Final state: [{:.4}, {:.4}, {:.4}, {:.4}].\n",
        traj.t.len(),
        xf[0],
        xf[1],
        xf[2],
        xf[3]
    )
    .ok();
    c.md += &img;
    c.numbers.insert(
        "task1".into(),
        serde_json::json!({"energy_drift_max_J": drift, "energy0_J": e0, "samples": traj.t.len()}),
    );
    c.sections.push("Task 1".into());
    Ok(())
}

fn task2(c: &mut Ctx, p: &AcrobotParams) -> Result<()> {
    let eq = upright_equilibrium(p);
    let x_eq = State::from_row_slice(&eq.x);
    let lin = linearize(p, &x_eq, eq.u);
    let rank = lin.controllability_rank();
    let ol = eigen_pairs(&lin.open_loop_eigenvalues());
    writeln!(c.md, "## Task 2 — linearization and LQR\n").ok();
    writeln!(
        c.md,
        "**Equilibrium check.** At x* = [π, 0, 0, 0] the static torque is u* = {:.3e} N·m and ‖f(x*, u*)‖₂ = **{:.3e}**, so the \
         upright is an equilibrium.\n\n**Linearization** ẋ ≈ A (x − x*) + B (u − u*):\n\nA =\n{}\nB =\n{}\n\
         Open-loop eigenvalues: {} — one is positive, so the upright is unstable.\n\n\
         **Controllability.** rank [B AB A²B A³B] = **{rank}** (of 4): the linearization is controllable, so LQR can place all poles.\n",
        eq.u,
        eq.residual_norm,
        mat_md(&lin.a),
        mat_md(&lin.b),
        eig_md(&ol)
    )
    .ok();
    let x0 = State::new(std::f64::consts::PI + 0.1, -0.1, 0.0, 0.0);
    let weights: [([f64; 4], f64); 3] =
        [([1.0, 1.0, 1.0, 1.0], 1.0), ([10.0, 10.0, 1.0, 1.0], 1.0), ([100.0, 100.0, 10.0, 10.0], 0.1)];
    writeln!(c.md, "**LQR weight comparison** (the course's Task 2.3: u = u* − K (x − x*) on the nonlinear plant, RK45 with the course tolerances, 10 s from x0 = [π + 0.1, −0.1, 0, 0]; 2 % settling times of each state):\n").ok();
    writeln!(c.md, "| Q | R | K | closed-loop eigenvalues | CARE residual | settling θ1 / θ2 / ω1 / ω2 [s] | ∫u² dt | peak \\|u\\| |\n|---|---|---|---|---|---|---|---|").ok();
    let mut panels = Vec::new();
    let mut nums = Vec::new();
    let mut rows: Vec<(String, f64, f64, f64)> = Vec::new();
    let mut u_panel = Panel::new("LQR torque", "t [s]", "u [N m]");
    for (q, r) in weights {
        let label = format!("Q = diag({}, {}, {}, {}), R = {r}", q[0], q[1], q[2], q[3]);
        let qm = diag_q(&q).map_err(|e| StudyError::design("lqr", e))?;
        let (ctrl, sol) =
            LqrController::upright_with_solution(p, &qm, r, None).map_err(|e| StudyError::design("lqr", e))?;
        let traj =
            acrobot_sim::simulate_continuous(p, |_, x| ctrl.law(x), &x0, 10.0, Rk45Options::course()).map_err(sim)?;
        let st = settling_times(&traj.t, &traj.x, &upright());
        let fmt = |v: Option<f64>| v.map_or("not settled".to_string(), |s| format!("{s:.2}"));
        let k: Vec<String> = sol.k.iter().map(|v| format!("{v:.3}")).collect();
        writeln!(
            c.md,
            "| diag({}, {}, {}, {}) | {r} | [{}] | {} | {:.1e} | {} / {} / {} / {} | {:.3} | {:.3} |",
            q[0],
            q[1],
            q[2],
            q[3],
            k.join(", "),
            eig_md(&eigen_pairs(&sol.closed_loop_eigenvalues)),
            sol.residual,
            fmt(st[0]),
            fmt(st[1]),
            fmt(st[2]),
            fmt(st[3]),
            traj.control_energy(),
            traj.peak_abs_u()
        )
        .ok();
        let worst = if st.iter().all(|v| v.is_some()) {
            st.iter().flatten().copied().fold(0.0, f64::max)
        } else {
            f64::INFINITY
        };
        rows.push((label.clone(), worst, traj.control_energy(), traj.peak_abs_u()));
        let th1: Vec<f64> = traj.x.iter().map(|x| x[0] - std::f64::consts::PI).collect();
        panels.push(
            Panel::new(format!("θ1 − π and θ2, {label}"), "t [s]", "rad")
                .with(Series::line("θ1 − π", traj.t.clone(), th1))
                .with(Series::line("θ2", traj.t.clone(), traj.x.iter().map(|x| x[1]).collect())),
        );
        let us: Vec<f64> = traj.x.iter().map(|x| ctrl.law(x)).collect();
        u_panel = u_panel.with(Series::line(label.clone(), traj.t.clone(), us));
        nums.push(serde_json::json!({"q": q, "r": r, "K": sol.k.iter().copied().collect::<Vec<_>>(), "settling_s": st, "int_u2": traj.control_energy(), "peak_abs_u": traj.peak_abs_u()}));
    }
    if let (Some(fast), Some(cheap)) =
        (rows.iter().min_by(|a, b| a.1.total_cmp(&b.1)), rows.iter().min_by(|a, b| a.2.total_cmp(&b.2)))
    {
        writeln!(
            c.md,
            "\nFastest settling (slowest state): **{}** ({:.2} s, ∫u² dt = {:.3}, peak |u| = {:.3} N·m); least control energy: **{}** (∫u² dt = {:.3}, slowest state settles in {:.2} s). \
             Larger state weights relative to R raise the gain and move the closed-loop poles left, trading torque for speed.\n",
            fast.0, fast.1, fast.2, fast.3, cheap.0, cheap.2, cheap.1
        )
        .ok();
    }
    panels.push(u_panel);
    let img = c.figure("task2_lqr.svg", "Task 2: LQR from a perturbed upright", &panels, 1)?;
    c.md += &img;
    c.numbers.insert(
        "task2".into(),
        serde_json::json!({"equilibrium_residual": eq.residual_norm, "u_eq": eq.u, "controllability_rank": rank, "open_loop_eigenvalues": ol, "lqr": nums}),
    );
    c.sections.push("Task 2".into());
    Ok(())
}

fn task3(c: &mut Ctx, p: &AcrobotParams) -> Result<()> {
    use acrobot_control::ocp::{solve, InitialGuess, SqpSettings, SwingUpProblem};
    let problem = SwingUpProblem { params: *p, ..SwingUpProblem::default() };
    let sol = solve(&problem, &SqpSettings::default(), &InitialGuess::LinearInterpolation)
        .map_err(|e| StudyError::design("swing-up OCP", e))?;
    let tr = &sol.trajectory;
    writeln!(c.md, "## Task 3.1 — minimum-effort swing-up (trajectory optimization)\n").ok();
    writeln!(
        c.md,
        "Multiple shooting over T = {} s with N = {} intervals (zero-order hold, |u| ≤ {} N·m), minimizing ∫ u² dt from hanging down to upright, \
         solved by SQP (Riccati interior-point QPs): status **{}** after {} SQP iterations ({} QP iterations, {:.2} s). Cost ∫u² dt = **{:.3}**, max |u| = **{:.3} N·m**, \
         constraint violation {:.1e}, terminal error of the RK45 replay of the input {:.2e}.\n",
        problem.horizon,
        problem.intervals,
        problem.u_max,
        sol.status.as_str(),
        sol.iterations,
        sol.qp_iterations,
        sol.solve_time_s,
        sol.cost,
        sol.max_abs_u,
        sol.constraint_violation,
        sol.terminal_error()
    )
    .ok();
    let img = c.figure(
        "task3_swingup.svg",
        "Task 3.1: swing-up trajectory",
        &[
            Panel::new("Angles", "t [s]", "rad")
                .with(Series::line("θ1", tr.t.clone(), tr.x.iter().map(|x| x[0]).collect()))
                .with(Series::line("θ2", tr.t.clone(), tr.x.iter().map(|x| x[1]).collect()))
                .hline(HLine::new(std::f64::consts::PI, "π")),
            Panel::new("Input", "t [s]", "u [N m]").with(Series::line(
                "u",
                tr.t[..tr.u.len().min(tr.t.len())].to_vec(),
                tr.u[..tr.u.len().min(tr.t.len())].to_vec(),
            )),
        ],
        1,
    )?;
    c.md += &img;
    c.numbers.insert(
        "task3_ocp".into(),
        serde_json::json!({"status": sol.status.as_str(), "cost": sol.cost, "max_abs_u": sol.max_abs_u, "iterations": sol.iterations, "terminal_error": sol.terminal_error(), "solve_time_s": sol.solve_time_s}),
    );
    c.sections.push("Task 3.1".into());
    Ok(())
}

fn task6(c: &mut Ctx, runs: &[RunSeries], out: &Path, facts: Option<&StudyFacts>) -> Result<()> {
    let dir = out.join("figures");
    let res = compare(runs, &dir, &MetricsSettings::default(), "svg")?;
    writeln!(c.md, "## Task 6 — model-based vs RL, from the recorded bags\n").ok();
    writeln!(
        c.md,
        "Runs: {}.\n",
        runs.iter().map(|r| format!("`{}`", r.path.display())).collect::<Vec<_>>().join(", ")
    )
    .ok();
    for (f, t) in res.figures.iter().zip(["Control inputs", "Joint angles", "Tip height"]) {
        let name = f.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        writeln!(c.md, "![{t}](figures/{name})\n").ok();
        c.figures.push(f.clone());
    }
    c.md += &table_markdown(&res.runs);
    c.md += "\n";
    let smooth: Vec<_> = runs.iter().map(smoothness).collect();
    c.md += &discussion(&res.runs, &smooth, facts);
    c.numbers.insert("task6".into(), serde_json::json!({"runs": res.runs, "smoothness": smooth, "facts": facts}));
    c.sections.push("Task 6".into());
    Ok(())
}

/// Generate the report into `opts.out_dir` (`report.md`, `figures/`).
pub fn generate(opts: &ReportOptions) -> Result<ReportOutput> {
    opts.params.validate().map_err(|e| StudyError::bad("params", e.to_string()))?;
    let fig_dir = opts.out_dir.join("figures");
    std::fs::create_dir_all(&fig_dir).map_err(|e| StudyError::io(&fig_dir, e))?;
    let (study_extra, study_facts) = match &opts.study {
        Some(o) => study_sections(&fig_dir, o)?,
        None => (vec![], None),
    };
    let facts = opts.facts.clone().or(study_facts);
    let mut c =
        Ctx { md: String::new(), figures: Vec::new(), sections: Vec::new(), numbers: serde_json::Map::new(), fig_dir };
    let p = opts.params;
    let mut body = Ctx { md: String::new(), ..c };
    task1(&mut body, &p)?;
    task2(&mut body, &p)?;
    if opts.ocp {
        task3(&mut body, &p)?;
    }
    for e in study_extra.iter().chain(&opts.extra) {
        body.md += &e.markdown;
        body.md += "\n";
        body.figures.extend(e.figures.iter().cloned());
        body.numbers.insert(e.name.clone(), e.numbers.clone());
        body.sections.push(e.name.clone());
    }
    if opts.two_hosts {
        let sweep = opts.sweep.as_ref().map(|p| crate::sweep::read(p).map(|r| (r, p.clone()))).transpose()?;
        let e = two_hosts::two_hosts_section(&p, sweep.as_ref().map(|(r, f)| (r, f.as_path())), &body.fig_dir)?;
        body.md += &e.markdown;
        body.md += "\n";
        body.figures.extend(e.figures);
        body.numbers.insert(e.name.clone(), e.numbers);
        body.sections.push(e.name);
    }
    if opts.runs.len() >= 2 {
        task6(&mut body, &opts.runs, &opts.out_dir, facts.as_ref())?;
    }
    c = body;
    let header = format!(
        "# Acrobot control study — the completed course notebook\n\nGenerated by `acrobot report` (version {}){}; every number below was computed \
         while this file was written. Plant: m1 = {}, m2 = {}, l1 = {}, l2 = {}, lc1 = {}, lc2 = {}, I1 = {}, I2 = {}, g = {}.\n\nSections: {}.\n\n",
        env!("CARGO_PKG_VERSION"),
        if opts.generated_at.is_empty() { String::new() } else { format!(" at {}", opts.generated_at) },
        p.m1,
        p.m2,
        p.l1,
        p.l2,
        p.lc1,
        p.lc2,
        p.i1,
        p.i2,
        p.g,
        c.sections.join(", ")
    );
    let md_path = opts.out_dir.join("report.md");
    std::fs::write(&md_path, header + &c.md).map_err(|e| StudyError::io(&md_path, e))?;
    Ok(ReportOutput {
        markdown: md_path,
        figures: c.figures,
        sections: c.sections,
        numbers: serde_json::Value::Object(c.numbers),
    })
}
