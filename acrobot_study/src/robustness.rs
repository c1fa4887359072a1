//! The robustness protocol, ported from the RealAIGym acrobot robustness leaderboard
//! (dfki-ric-underactuated-lab `double_pendulum`, `leaderboard/acrobot/robustness_v1/
//! benchmark_controller.py` and `double_pendulum/analysis/benchmark_scores.py`).
//!
//! Each criterion is varied alone over `levels` (21) evenly spaced levels while the
//! controller keeps its nominal design; every run starts from the controller's nominal start
//! and lasts the scenario's duration (30 s), and is judged by the one success definition:
//!
//! | criterion | what is varied | range |
//! |---|---|---|
//! | `model` | the plant's m1·lc1 (through lc1), I1, m2·lc2 (through lc2), m2, I2 | 0.75–1.25 × nominal |
//! | | viscous damping b1, b2 | −0.1 … 0.1 N·m·s |
//! | | Coulomb friction cf1, cf2 | −0.2 … 0.2 N·m |
//! | `velocity_noise` | σ of the noise on the measured ω1, ω2 | 0 … 0.5 rad/s |
//! | `torque_noise` | σ of the noise on the applied torque | 0 … 1.1 N·m |
//! | `torque_response` | k of u = u_prev + k (u_des − u_prev) | 0.1 … 2.0 |
//! | `delay` | measurement delay of positions and velocities | 0 … 0.04 s |
//!
//! Scores as the leaderboard computes them: `model` = successes / runs over all parameters
//! and levels; a noise level succeeds when more than half of its `repetitions` (10) runs
//! succeed, and the noise score is the fraction of levels that succeed; `torque_response`
//! and `delay` = the fraction of levels that succeed (one run each). The overall score is
//! the mean of the five with equal weights (0.2 each).
//!
//! The leaderboard's plant (design C.0, model 3.0: m ≈ 0.6 / 0.6 kg, l = 0.3 / 0.2 m,
//! |u| ≤ 6 N·m, 10 s runs, success when any state is within ε) differs from the course
//! plant, the 5 N·m limit and the stricter success definition used here, so its published
//! scores are a reference point, not a like-for-like ranking.

use std::collections::BTreeMap;
use std::str::FromStr;

use acrobot_sim::{protocol, AcrobotParams};
use rayon::prelude::*;
use serde::Serialize;

use crate::design::Design;
use crate::error::{Result, StudyError};
use crate::runner::run_verdict;
use crate::scenario::{Disturbances, Scenario, Starts};

/// The five criteria of the protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    Model,
    VelocityNoise,
    TorqueNoise,
    TorqueResponse,
    Delay,
}

impl Criterion {
    pub const ALL: [Criterion; 5] = [
        Criterion::Model,
        Criterion::VelocityNoise,
        Criterion::TorqueNoise,
        Criterion::TorqueResponse,
        Criterion::Delay,
    ];

    pub fn as_str(&self) -> &'static str {
        match self {
            Criterion::Model => "model",
            Criterion::VelocityNoise => "velocity_noise",
            Criterion::TorqueNoise => "torque_noise",
            Criterion::TorqueResponse => "torque_response",
            Criterion::Delay => "delay",
        }
    }

    /// Axis label of a level.
    pub fn unit(&self) -> &'static str {
        match self {
            Criterion::Model => "factor / value",
            Criterion::VelocityNoise => "σ [rad/s]",
            Criterion::TorqueNoise => "σ [N·m]",
            Criterion::TorqueResponse => "k",
            Criterion::Delay => "delay [s]",
        }
    }

    fn noisy(&self) -> bool {
        matches!(self, Criterion::VelocityNoise | Criterion::TorqueNoise)
    }
}

impl FromStr for Criterion {
    type Err = StudyError;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|c| c.as_str() == s).ok_or_else(|| {
            StudyError::bad(
                "criterion",
                format!(
                    "unknown criterion `{s}` (expected model, velocity_noise, torque_noise, torque_response or delay)"
                ),
            )
        })
    }
}

/// The model parameters of the `model` criterion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelParam {
    M1Lc1,
    I1,
    B1,
    Cf1,
    M2Lc2,
    M2,
    I2,
    B2,
    Cf2,
}

impl ModelParam {
    pub const ALL: [ModelParam; 9] = [
        ModelParam::M1Lc1,
        ModelParam::I1,
        ModelParam::B1,
        ModelParam::Cf1,
        ModelParam::M2Lc2,
        ModelParam::M2,
        ModelParam::I2,
        ModelParam::B2,
        ModelParam::Cf2,
    ];

    pub fn as_str(&self) -> &'static str {
        match self {
            ModelParam::M1Lc1 => "m1_lc1",
            ModelParam::I1 => "I1",
            ModelParam::B1 => "b1",
            ModelParam::Cf1 => "cf1",
            ModelParam::M2Lc2 => "m2_lc2",
            ModelParam::M2 => "m2",
            ModelParam::I2 => "I2",
            ModelParam::B2 => "b2",
            ModelParam::Cf2 => "cf2",
        }
    }

    /// Scaled (a factor of the nominal value) rather than set (damping, friction).
    pub fn is_scaled(&self) -> bool {
        !matches!(self, ModelParam::B1 | ModelParam::B2 | ModelParam::Cf1 | ModelParam::Cf2)
    }

    /// The plant with this parameter at `level` (a factor, or the value for b and cf).
    pub fn apply(&self, p: &AcrobotParams, level: f64) -> AcrobotParams {
        let mut q = *p;
        match self {
            ModelParam::M1Lc1 => q.lc1 = p.lc1 * level,
            ModelParam::I1 => q.i1 = p.i1 * level,
            ModelParam::B1 => q.b1 = level,
            ModelParam::Cf1 => q.cf1 = level,
            ModelParam::M2Lc2 => q.lc2 = p.lc2 * level,
            ModelParam::M2 => q.m2 = p.m2 * level,
            ModelParam::I2 => q.i2 = p.i2 * level,
            ModelParam::B2 => q.b2 = level,
            ModelParam::Cf2 => q.cf2 = level,
        }
        q
    }
}

/// A closed range of levels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Range {
    pub lo: f64,
    pub hi: f64,
}

impl Range {
    pub const fn new(lo: f64, hi: f64) -> Self {
        Self { lo, hi }
    }

    /// From a `(lo, hi)` pair ([`acrobot_sim::protocol`]'s ranges, shared with the RL
    /// training env's domain randomization).
    pub const fn of(r: (f64, f64)) -> Self {
        Self { lo: r.0, hi: r.1 }
    }

    /// Parse `LO:HI`.
    pub fn parse(field: &str, s: &str) -> Result<Self> {
        let (a, b) = s.split_once(':').ok_or_else(|| StudyError::bad(field, format!("`{s}`: expected LO:HI")))?;
        let num =
            |v: &str| v.trim().parse::<f64>().map_err(|_| StudyError::bad(field, format!("`{v}` is not a number")));
        let r = Self::new(num(a)?, num(b)?);
        r.validate(field)?;
        Ok(r)
    }

    pub fn validate(&self, field: &str) -> Result<()> {
        if !(self.lo.is_finite() && self.hi.is_finite()) {
            return Err(StudyError::bad(field, format!("range {}:{} is not finite", self.lo, self.hi)));
        }
        if self.lo > self.hi {
            return Err(StudyError::bad(field, format!("range {}:{} is empty (LO > HI)", self.lo, self.hi)));
        }
        Ok(())
    }

    /// `n` evenly spaced levels (np.linspace).
    pub fn levels(&self, n: usize) -> Vec<f64> {
        if n == 1 {
            return vec![self.lo];
        }
        (0..n).map(|i| self.lo + (self.hi - self.lo) * i as f64 / (n - 1) as f64).collect()
    }
}

/// The protocol's settings (defaults: the leaderboard's).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Protocol {
    pub criteria: Vec<Criterion>,
    pub levels: usize,
    /// Runs per noise level (the majority decides the level).
    pub repetitions: usize,
    pub seed: u64,
    /// Factor range of m1·lc1, I1, m2·lc2, m2, I2.
    pub model_factor: Range,
    pub damping: Range,
    pub friction: Range,
    pub velocity_noise: Range,
    pub torque_noise: Range,
    pub torque_response: Range,
    pub delay: Range,
    /// The runs' length and success criterion (starts are the controller's nominal start).
    pub scenario: Scenario,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            criteria: Criterion::ALL.to_vec(),
            levels: 21,
            repetitions: 10,
            seed: 0,
            model_factor: Range::of(protocol::MODEL_FACTOR),
            damping: Range::of(protocol::DAMPING),
            friction: Range::of(protocol::FRICTION),
            velocity_noise: Range::of(protocol::VELOCITY_NOISE),
            torque_noise: Range::of(protocol::TORQUE_NOISE),
            torque_response: Range::of(protocol::TORQUE_RESPONSE),
            delay: Range::of(protocol::DELAY),
            scenario: Scenario { starts: Starts::Nominal, ..Default::default() },
        }
    }
}

impl Protocol {
    pub fn validate(&self) -> Result<()> {
        if self.levels == 0 {
            return Err(StudyError::bad("levels", "must be >= 1"));
        }
        if self.repetitions == 0 {
            return Err(StudyError::bad("repetitions", "must be >= 1"));
        }
        if self.criteria.is_empty() {
            return Err(StudyError::bad("criteria", "none selected"));
        }
        for (n, r) in [
            ("model", self.model_factor),
            ("damping", self.damping),
            ("friction", self.friction),
            ("velocity_noise", self.velocity_noise),
        ] {
            r.validate(n)?;
        }
        for (n, r) in
            [("torque_noise", self.torque_noise), ("torque_response", self.torque_response), ("delay", self.delay)]
        {
            r.validate(n)?;
        }
        if self.model_factor.lo <= 0.0 {
            return Err(StudyError::bad("model", "factors must be > 0"));
        }
        if self.velocity_noise.lo < 0.0 || self.torque_noise.lo < 0.0 || self.delay.lo < 0.0 {
            return Err(StudyError::bad("levels", "noise levels and delays must be >= 0"));
        }
        if self.torque_response.lo <= 0.0 {
            return Err(StudyError::bad("torque_response", "k must be > 0"));
        }
        self.scenario.validate()
    }

    /// The range a model parameter is moved over: damping and friction as values, the rest as
    /// factors of the nominal value.
    pub fn model_range(&self, p: ModelParam) -> Range {
        match p {
            ModelParam::B1 | ModelParam::B2 => self.damping,
            ModelParam::Cf1 | ModelParam::Cf2 => self.friction,
            _ => self.model_factor,
        }
    }

    /// Every (criterion, parameter, level, repetition) run of the protocol, in order.
    fn jobs(&self) -> Vec<Job> {
        let mut out = vec![];
        for &c in &self.criteria {
            match c {
                Criterion::Model => {
                    for p in ModelParam::ALL {
                        out.extend(self.model_range(p).levels(self.levels).into_iter().map(|level| Job {
                            criterion: c,
                            param: Some(p),
                            level,
                            rep: 0,
                        }));
                    }
                }
                _ => {
                    let r = match c {
                        Criterion::VelocityNoise => self.velocity_noise,
                        Criterion::TorqueNoise => self.torque_noise,
                        Criterion::TorqueResponse => self.torque_response,
                        _ => self.delay,
                    };
                    let reps = if c.noisy() { self.repetitions } else { 1 };
                    for level in r.levels(self.levels) {
                        out.extend((0..reps).map(|rep| Job { criterion: c, param: None, level, rep }));
                    }
                }
            }
        }
        out
    }
}

#[derive(Clone, Copy, Debug)]
struct Job {
    criterion: Criterion,
    param: Option<ModelParam>,
    level: f64,
    rep: usize,
}

/// One level of one criterion.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LevelResult {
    /// The model parameter (for the `model` criterion).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub param: Option<ModelParam>,
    pub level: f64,
    pub success: bool,
    pub successes: usize,
    pub runs: usize,
    /// The failed runs by the first condition of the success definition they missed (the
    /// [`crate::success::Failure`] names, e.g. `never_reached`).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub failures: BTreeMap<String, usize>,
}

/// Scores of the five criteria (absent criteria are not run).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Scores {
    pub model: Option<f64>,
    pub velocity_noise: Option<f64>,
    pub torque_noise: Option<f64>,
    pub torque_response: Option<f64>,
    pub delay: Option<f64>,
}

impl Scores {
    pub fn get(&self, c: Criterion) -> Option<f64> {
        match c {
            Criterion::Model => self.model,
            Criterion::VelocityNoise => self.velocity_noise,
            Criterion::TorqueNoise => self.torque_noise,
            Criterion::TorqueResponse => self.torque_response,
            Criterion::Delay => self.delay,
        }
    }
    fn set(&mut self, c: Criterion, v: f64) {
        let slot = match c {
            Criterion::Model => &mut self.model,
            Criterion::VelocityNoise => &mut self.velocity_noise,
            Criterion::TorqueNoise => &mut self.torque_noise,
            Criterion::TorqueResponse => &mut self.torque_response,
            Criterion::Delay => &mut self.delay,
        };
        *slot = Some(v);
    }
}

/// The protocol's result for one controller (the `acrobot robustness --json` object).
#[derive(Clone, Debug, Serialize)]
pub struct RobustnessResult {
    pub controller: &'static str,
    pub criteria: Scores,
    /// Mean of the criteria that were run (equal weights).
    pub overall: f64,
    pub levels: BTreeMap<&'static str, Vec<LevelResult>>,
    /// The model criterion per parameter: its fraction of successful levels.
    pub model_parameters: BTreeMap<&'static str, f64>,
    pub runs: usize,
    pub protocol: Protocol,
}

/// Run the protocol on `design`. `progress(done, total)` is called after every run.
pub fn evaluate(
    design: &Design,
    protocol: &Protocol,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<RobustnessResult> {
    protocol.validate()?;
    let jobs = protocol.jobs();
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let model = protocol.scenario.plant.unwrap_or_else(|| design.model());
    let x0 = design.nominal_start();
    let outcomes: Vec<Outcome> = jobs
        .par_iter()
        .enumerate()
        .map(|(i, job)| {
            let mut sc = protocol.scenario.clone();
            sc.starts = Starts::Nominal;
            let mut d = Disturbances::default();
            match job.criterion {
                Criterion::Model => {
                    sc.plant = Some(job.param.expect("model jobs name a parameter").apply(&model, job.level))
                }
                Criterion::VelocityNoise => d.velocity_noise = job.level,
                Criterion::TorqueNoise => d.torque_noise = job.level,
                Criterion::TorqueResponse => d.torque_response = job.level,
                Criterion::Delay => d.delay_s = job.level,
            }
            sc.disturbances = d;
            let r =
                run_verdict(design, &sc, &x0, protocol.seed, i).map(|r| (r.metrics.success, r.metrics.verdict.failure));
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, total);
            r
        })
        .collect::<Result<_>>()?;
    Ok(score(design.kind().as_str(), protocol, &jobs, &outcomes))
}

/// One run's success and, for a failure, why.
type Outcome = (bool, Option<crate::success::Failure>);

/// Group the runs by level and compute the scores.
fn score(controller: &'static str, protocol: &Protocol, jobs: &[Job], outcomes: &[Outcome]) -> RobustnessResult {
    let mut levels: BTreeMap<&'static str, Vec<LevelResult>> = BTreeMap::new();
    for (job, (ok, why)) in jobs.iter().zip(outcomes) {
        let list = levels.entry(job.criterion.as_str()).or_default();
        let l = match list.last_mut() {
            Some(l) if l.param == job.param && l.level == job.level && job.rep > 0 => l,
            _ => {
                let (param, level) = (job.param, job.level);
                list.push(LevelResult {
                    param,
                    level,
                    success: false,
                    successes: 0,
                    runs: 0,
                    failures: BTreeMap::new(),
                });
                list.last_mut().expect("just pushed")
            }
        };
        l.runs += 1;
        l.successes += *ok as usize;
        if let (false, Some(f)) = (ok, why) {
            let name = serde_json::to_value(f).ok().and_then(|v| v.as_str().map(String::from));
            *l.failures.entry(name.unwrap_or_else(|| f.as_str().into())).or_default() += 1;
        }
    }
    for list in levels.values_mut() {
        for l in list.iter_mut() {
            // One run: its verdict; repetitions: more than half succeed (benchmark_scores.py).
            l.success = 2 * l.successes > l.runs;
        }
    }
    let mut criteria = Scores::default();
    let mut model_parameters = BTreeMap::new();
    for &c in &protocol.criteria {
        let list = &levels[c.as_str()];
        let frac = |ls: &[&LevelResult]| ls.iter().filter(|l| l.success).count() as f64 / ls.len().max(1) as f64;
        criteria.set(c, frac(&list.iter().collect::<Vec<_>>()));
        if c == Criterion::Model {
            for p in ModelParam::ALL {
                model_parameters
                    .insert(p.as_str(), frac(&list.iter().filter(|l| l.param == Some(p)).collect::<Vec<_>>()));
            }
        }
    }
    let run: Vec<f64> = protocol.criteria.iter().filter_map(|c| criteria.get(*c)).collect();
    let overall = run.iter().sum::<f64>() / run.len().max(1) as f64;
    RobustnessResult {
        controller,
        criteria,
        overall,
        levels,
        model_parameters,
        runs: jobs.len(),
        protocol: protocol.clone(),
    }
}

/// Success against level, one panel per criterion (one per model parameter), the
/// controllers overlaid: 1 = the level succeeds (noise: the fraction of its repetitions).
pub fn plot(results: &[RobustnessResult], path: &std::path::Path) -> Result<()> {
    use acrobot_viz::{palette, Panel, Series};
    let mut panels: Vec<Panel> = vec![];
    let mut add = |title: String, unit: &str, pick: &dyn Fn(&RobustnessResult) -> Vec<(f64, f64)>| {
        let mut p = Panel::new(title, unit, "success").y_range(-0.05, 1.05);
        for (i, r) in results.iter().enumerate() {
            let pts = pick(r);
            if pts.is_empty() {
                continue;
            }
            let (x, y): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
            p = p.with(Series::line(r.controller, x, y).with_color(palette(i)));
        }
        panels.push(p);
    };
    let frac = |l: &LevelResult| if l.runs > 1 { l.successes as f64 / l.runs as f64 } else { l.success as u8 as f64 };
    for c in Criterion::ALL {
        if c == Criterion::Model {
            for p in ModelParam::ALL {
                let unit = if p.is_scaled() { "factor of the nominal value" } else { "value" };
                add(format!("model: {}", p.as_str()), unit, &|r| {
                    r.levels
                        .get("model")
                        .map(|ls| ls.iter().filter(|l| l.param == Some(p)).map(|l| (l.level, frac(l))).collect())
                        .unwrap_or_default()
                });
            }
        } else {
            add(c.as_str().to_string(), c.unit(), &|r| {
                r.levels.get(c.as_str()).map(|ls| ls.iter().map(|l| (l.level, frac(l))).collect()).unwrap_or_default()
            });
        }
    }
    acrobot_viz::save_panels(path, "Robustness: success against the perturbation level", &panels, 4)?;
    Ok(())
}

/// One Markdown table of the scores, with the leaderboard's best entry for reference.
pub fn table(results: &[RobustnessResult]) -> String {
    let pct = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{:.0} %", 100.0 * x));
    let mut s = String::from("| controller | model | velocity noise | torque noise | torque response | delay | overall |\n|---|---|---|---|---|---|---|\n");
    for r in results {
        let c = &r.criteria;
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | **{:.3}** |\n",
            r.controller,
            pct(c.model),
            pct(c.velocity_noise),
            pct(c.torque_noise),
            pct(c.torque_response),
            pct(c.delay),
            r.overall
        );
    }
    let (name, v, overall) = LEADERBOARD_BEST;
    s += &format!(
        "| {name} | {} | {} | {} | {} | {} | {overall:.3} |\n",
        pct(Some(v[0])),
        pct(Some(v[1])),
        pct(Some(v[2])),
        pct(Some(v[3])),
        pct(Some(v[4]))
    );
    s
}

/// The leaderboard's published best acrobot entry (robustness_v1, TVLQR), for comparison.
pub const LEADERBOARD_BEST: (&str, [f64; 5], f64) =
    ("TVLQR (RealAIGym leaderboard)", [0.59, 0.95, 1.00, 1.00, 0.76], 0.861);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_ranges_and_names() {
        assert_eq!(Range::new(0.0, 0.04).levels(21).len(), 21);
        assert!((Range::new(0.0, 0.04).levels(21)[20] - 0.04).abs() < 1e-15);
        assert!(Range::parse("delay", "0.1:0").unwrap_err().to_string().contains("empty"));
        assert!(Range::parse("delay", "0:inf").unwrap_err().to_string().contains("not finite"));
        assert!(Range::parse("delay", "0-1").is_err());
        assert!("speed".parse::<Criterion>().unwrap_err().to_string().starts_with("criterion"));
        let p = Protocol::default();
        // 9 parameters × 21 + 2 × 21 × 10 + 2 × 21 runs.
        assert_eq!(p.jobs().len(), 9 * 21 + 2 * 21 * 10 + 2 * 21);
        let q = ModelParam::M2Lc2.apply(&AcrobotParams::default(), 1.2);
        assert!((q.lc2 * q.m2 - 0.6).abs() < 1e-12);
    }

    #[test]
    fn scores_follow_the_leaderboard() {
        let p = Protocol {
            criteria: vec![Criterion::TorqueNoise, Criterion::Delay],
            levels: 2,
            repetitions: 3,
            ..Default::default()
        };
        let jobs = p.jobs();
        assert_eq!(jobs.len(), 2 * 3 + 2);
        // Noise level 0: 2 of 3 succeed → success; level 1: 1 of 3 → failure. Delay: ok, fail.
        let f = Some(crate::success::Failure::NeverReached);
        let outcomes = [true, true, false, true, false, false, true, false].map(|ok| (ok, if ok { None } else { f }));
        let r = score("x", &p, &jobs, &outcomes);
        assert_eq!(r.levels["torque_noise"][1].failures["never_reached"], 2);
        assert_eq!(r.criteria.torque_noise, Some(0.5));
        assert_eq!(r.criteria.delay, Some(0.5));
        assert_eq!(r.criteria.model, None);
        assert!((r.overall - 0.5).abs() < 1e-12);
    }
}
