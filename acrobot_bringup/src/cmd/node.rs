//! `acrobot node <kind>`: run one ROS 2 node of the graph (what `ros2 run`
//! users expect), as a thin wrapper over the libraries.
//!
//! Kinds: `simulator`, `lqr`, `mpc`, `hybrid` (the switcher), `constant` (a
//! constant-torque controller node, for tests and demos). Parameters come from
//! `--params FILE.toml` (the table of the node's settings, the same keys as a
//! scenario's `[nodes.params]`) with `--set key=value` overrides (TOML values,
//! dotted keys). Every parameter is declared on the ROS node.
//!
//! With `--json` the node prints one JSON object on stdout when it stops
//! (its counters; for the simulator also the run summary).

use std::path::PathBuf;

use acrobot_control::hybrid::{Mode, Switcher, SwitcherSettings};
use acrobot_control::lqr::{diag_q, LqrController};
use acrobot_control::mpc::{MpcSettings, MpcTracker, Terminal};
use acrobot_control::reference::Reference;
use acrobot_control::trajectory::ReferenceTrajectory;
use acrobot_ros::controller_node::{run_controller_node, ControllerNodeSettings};
use acrobot_ros::settings::{from_table, load_table, split_keys};
use acrobot_ros::simulator::{run_simulator, SimulatorSettings};
use acrobot_ros::switcher_node::{run_switcher_node, Decision, ModeLogic, SwitcherNodeSettings};
use acrobot_sim::{AcrobotParams, State};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::common::Common;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Node kind: simulator | lqr | mpc | hybrid | constant.
    pub kind: String,
    /// ROS node name (default: the kind; `hybrid` → `hybrid_switcher`).
    #[arg(long)]
    pub name: Option<String>,
    /// TOML file with the node's parameters.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Parameter override `key=value` (TOML value), repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// `lqr` node: the LQR balancing controller of `params` at upright.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LqrNodeParams {
    /// The controller's plant model.
    pub params: AcrobotParams,
    /// Q = diag(q).
    pub q: [f64; 4],
    pub r: f64,
    pub u_max: f64,
}

impl Default for LqrNodeParams {
    fn default() -> Self {
        Self { params: AcrobotParams::default(), q: [10.0, 10.0, 1.0, 1.0], r: 1.0, u_max: 5.0 }
    }
}

/// `mpc` node: the LTV-MPC tracker of a reference trajectory file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcNodeParams {
    /// Reference trajectory (the trajectory JSON format, e.g. from `acrobot swingup`).
    pub trajectory: String,
    pub horizon: usize,
    pub q: [f64; 4],
    pub r: f64,
    /// `sweep` (Riccati sweep along the reference) or `lqr` (the upright LQR's S).
    pub terminal: String,
    pub u_max: f64,
    /// Time cap of one QP solve [s] (raise it for bit-reproducible lockstep runs on a busy machine).
    pub max_time_s: f64,
    pub max_iter: u32,
}

impl Default for MpcNodeParams {
    fn default() -> Self {
        let d = MpcSettings::default();
        Self {
            trajectory: super::track::DEFAULT_TRAJECTORY.into(),
            horizon: d.horizon,
            q: [10.0, 10.0, 1.0, 1.0],
            r: d.r,
            terminal: "sweep".into(),
            u_max: d.u_max,
            max_time_s: d.max_time_s,
            max_iter: d.max_iter,
        }
    }
}

impl MpcNodeParams {
    /// The tracker these parameters describe (period from the node settings).
    pub fn build(&self, period: f64) -> anyhow::Result<MpcTracker> {
        let traj = ReferenceTrajectory::load(std::path::Path::new(&self.trajectory))
            .with_context(|| format!("mpc trajectory {}", self.trajectory))?;
        let reference = Reference::new(&traj)?;
        let q = diag_q(&self.q)?;
        let terminal = match self.terminal.as_str() {
            "sweep" => Terminal::RiccatiSweep { extension_s: 10.0 },
            "lqr" => Terminal::Fixed {
                p: LqrController::upright_with_solution(reference.params(), &q, self.r, Some(self.u_max))?.1.s,
            },
            other => anyhow::bail!("mpc terminal `{other}`: expected sweep or lqr"),
        };
        let s = MpcSettings {
            horizon: self.horizon,
            period,
            q,
            r: self.r,
            terminal,
            u_max: self.u_max,
            max_time_s: self.max_time_s,
            max_iter: self.max_iter,
        };
        s.validate()?;
        Ok(MpcTracker::new(reference, s)?)
    }
}

/// `hybrid` node: the switcher's rule (`acrobot_control::hybrid::Switcher`) over the candidates
/// `[swing-up, stabilize]` (default `["mpc", "lqr"]`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HybridNodeParams {
    /// Plant model of the LQR design.
    pub params: AcrobotParams,
    /// The stabilizer's LQR weights (V(x) = eᵀ S e uses its Riccati S).
    pub lqr_q: [f64; 4],
    pub lqr_r: f64,
    /// Inner switching level c_in; 0 = estimate from the saturated LQR's basin (as `acrobot hybrid`).
    pub enter_level: f64,
    pub basin_samples: usize,
    pub seed: u64,
    /// Grid of the basin's ω = 0 slice that can lower c_in.
    pub basin_grid: usize,
}

impl Default for HybridNodeParams {
    fn default() -> Self {
        Self {
            params: AcrobotParams::default(),
            lqr_q: [10.0, 10.0, 1.0, 1.0],
            lqr_r: 1.0,
            enter_level: 0.0,
            basin_samples: 400,
            seed: 0,
            basin_grid: 41,
        }
    }
}

impl HybridNodeParams {
    /// The switching rule: S from the LQR design, c_in given or estimated with the study's
    /// [`acrobot_study::design::switch_level`] (what `acrobot hybrid` uses).
    pub fn switcher(&self, period: f64, u_max: f64) -> anyhow::Result<SwitcherSettings> {
        let fixed = (self.enter_level > 0.0).then_some(self.enter_level);
        let sl = acrobot_study::design::switch_level(
            &self.params,
            &self.lqr_q,
            self.lqr_r,
            period,
            u_max,
            self.basin_samples,
            self.seed,
            self.basin_grid,
            fixed,
        )?;
        let s = SwitcherSettings::new(sl.s, sl.level);
        s.validate()?;
        Ok(s)
    }
}

/// [`Switcher`] as the switcher node's [`ModeLogic`]: candidate 0 swings up, candidate 1 stabilizes;
/// the stabilizer counts as available when it has a fresh finite answer.
pub struct HybridLogic(pub Switcher);

impl ModeLogic for HybridLogic {
    fn decide(&mut self, t: f64, x: &State, available: &[bool]) -> Decision {
        let m = self.0.decide_with(t, x, available.get(1).copied().unwrap_or(false));
        Decision { mode: m, candidate: if m == Mode::Stabilize { 1 } else { 0 } }
    }
    fn switches(&self) -> (u32, Option<f64>) {
        (self.0.events().len() as u32, self.0.events().last().map(|e| e.t))
    }
}

/// `constant` node: u(t, x) = value (may be `nan` or `inf` in TOML, for fault tests).
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantNodeParams {
    pub value: f64,
}

pub fn run(args: &Args, common: &Common) -> anyhow::Result<()> {
    let mut table = load_table(args.params.as_deref(), &args.set)?;
    let kind = args.kind.as_str();
    let name =
        args.name.clone().unwrap_or_else(|| if kind == "hybrid" { "hybrid_switcher".into() } else { kind.to_string() });
    let out = match kind {
        "simulator" => {
            let s: SimulatorSettings = from_table(&name, table)?;
            let r = run_simulator(&name, &s)?;
            json!({"node": name, "kind": kind, "steps": r.stats.steps, "stats": r.stats, "loop_wall_s": r.loop_wall_s, "discovery_wall_s": r.discovery_wall_s, "roundtrip_us": r.roundtrip_us,
                   "final_state": r.x.last()})
        }
        "lqr" => {
            let node: ControllerNodeSettings = from_table(&name, split_keys::<ControllerNodeSettings>(&mut table))?;
            let p: LqrNodeParams = from_table(&name, table)?;
            let q = diag_q(&p.q).context("lqr q")?;
            let mut c = LqrController::upright(&p.params, &q, p.r, Some(p.u_max)).context("lqr design")?;
            let st = run_controller_node(&name, &mut c, &node)?;
            json!({"node": name, "kind": kind, "stats": st})
        }
        "mpc" => {
            let node: ControllerNodeSettings = from_table(&name, split_keys::<ControllerNodeSettings>(&mut table))?;
            let p: MpcNodeParams = from_table(&name, table)?;
            let mut c = p.build(node.period)?;
            let st = run_controller_node(&name, &mut c, &node)?;
            json!({"node": name, "kind": kind, "stats": st})
        }
        "hybrid" => {
            let node: SwitcherNodeSettings = from_table(&name, split_keys::<SwitcherNodeSettings>(&mut table))?;
            let p: HybridNodeParams = from_table(&name, table)?;
            anyhow::ensure!(
                node.candidates.len() == 2,
                "hybrid: candidates must be [swing-up, stabilize], got {:?}",
                node.candidates
            );
            let sw = p.switcher(node.period, node.u_max)?;
            eprintln!("[{name}] switching level c_in = {}", sw.enter_level);
            let mut logic = HybridLogic(Switcher::new(sw)?);
            let st = run_switcher_node(&name, &mut logic, &node)?;
            json!({"node": name, "kind": kind, "stats": st})
        }
        "constant" => {
            let node: ControllerNodeSettings = from_table(&name, split_keys::<ControllerNodeSettings>(&mut table))?;
            let p: ConstantNodeParams = from_table(&name, table)?;
            // Bypass FnController's finiteness check on purpose: this node exists to send what it is told.
            let mut c = RawConstant { u: p.value };
            let st = run_controller_node(&name, &mut c, &node)?;
            json!({"node": name, "kind": kind, "stats": st})
        }
        "recorder" => {
            let p: bags::recorder_node::RecorderNodeParams = from_table(&name, table)?;
            let r = bags::recorder_node::run_recorder_node(&name, &p)?;
            json!({"node": name, "kind": kind, "report": r})
        }
        "foxglove" => {
            let p: acrobot_foxglove::FoxgloveNodeParams = from_table(&name, table)?;
            json!({"node": name, "kind": kind, "report": acrobot_foxglove::run_foxglove_node(&name, &p)?})
        }
        "rl" => super::rl_node::run(&name, table)?,
        other => {
            anyhow::bail!("unknown node kind `{other}` (expected simulator, lqr, mpc, hybrid, constant, rl, recorder)")
        }
    };
    common.emit(&out, || format!("node {name} ({kind}) stopped: {out}"));
    Ok(())
}

/// A controller that answers a fixed torque, finite or not (fault injection).
struct RawConstant {
    u: f64,
}

impl acrobot_sim::Controller for RawConstant {
    fn control(&mut self, _t: f64, _x: &acrobot_sim::State) -> acrobot_sim::Control {
        acrobot_sim::Control::new(self.u, acrobot_sim::Mode::Other)
    }
    fn name(&self) -> &str {
        "constant"
    }
}
