//! The withheld-effect benchmark (`xflex gap bench`): synthetic flights of the default vehicle's
//! NDoF model with a hidden effect (or none, or two, or one outside the library), diagnosed
//! without being told, scored against the truth.
//!
//! Cases (deterministic from the seed; each case has its own ChaCha8 stream):
//! * `per_kind` cases of every library kind, random target and size (ranges in
//!   [`super::synth::random_effect`]), redrawn until the effect is visible on the held-out
//!   segments (noise-normalized MSE increase summed over channels >= `min_visibility`): an
//!   invisible effect is a "none" case in disguise;
//! * `none_cases` with no effect (false-positive rate);
//! * `two_effect_cases` with two effects of different kinds;
//! * one out-of-library case: a random 0.5-4 Hz disturbance on both body-flap deflections that the
//!   commands do not record (the seed's "landing-gear wake on the body flaps"), which no library
//!   effect of the commands can reproduce.
//!
//! Scoring: top-1 kind (the first verdict effect), target (given the kind), parameter error
//! `|est - true| / |true - null|` (`|true|` when the null is 0 or infinite; frequency for the
//! unmodelled mode), held-out shrink, false positives on "none", and whether the out-of-library
//! case is reported as "no candidate closes it".

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use super::diagnose::{diagnose_modal, DiagnoseOptions};
use super::effects::{resonance, Effect, EffectKind, ModalModel, ModalSummary};
use super::synth::{
    design_inputs, heldout_visibility, random_effect, synth_flight, InputDesign, SynthOptions,
};
use super::FlightData;
use crate::model::ss::StateSpace;

/// Options of [`run_bench`].
#[derive(Debug, Clone, Serialize)]
pub struct BenchOptions {
    /// Master seed.
    pub seed: u64,
    /// Cases per library kind.
    pub per_kind: usize,
    /// Cases with no effect.
    pub none_cases: usize,
    /// Cases with two effects.
    pub two_effect_cases: usize,
    /// Add the out-of-library case.
    pub out_of_library: bool,
    /// Worker threads.
    pub threads: usize,
    /// Least held-out visibility of a drawn effect.
    pub min_visibility: f64,
    /// Also time one diagnosis of a 120 s flight at 200 Hz.
    pub long_flight_timing: bool,
    /// Flight layout.
    pub synth: SynthOptions,
    /// Diagnosis options.
    pub diagnose: DiagnoseOptions,
    /// Only these kinds' single-effect cases (empty: all kinds).
    pub only_kinds: Vec<EffectKind>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            seed: 6,
            per_kind: 4,
            none_cases: 12,
            two_effect_cases: 5,
            out_of_library: true,
            threads: 2,
            min_visibility: 0.3,
            long_flight_timing: true,
            synth: SynthOptions::default(),
            diagnose: DiagnoseOptions::default(),
            only_kinds: Vec::new(),
        }
    }
}

/// Which truth the benchmark's flights come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchTruth {
    /// The diagnosis' own linear model plus the hidden effect ([`run_bench`]).
    #[default]
    Linear,
    /// The piloted flexible Sim plus the hidden effect
    /// ([`super::simtruth::run_sim_bench`]): model error is in every flight.
    Sim,
}

/// Options of [`super::simtruth::run_sim_bench`].
#[derive(Debug, Clone, Serialize)]
pub struct SimBenchOptions {
    /// Master seed.
    pub seed: u64,
    /// Cases per kind the Sim carries ([`super::simtruth::SIM_KINDS`]).
    pub per_kind: usize,
    /// Cases with no effect: the Sim as it is (the false-positive test under model error).
    pub none_cases: usize,
    /// Add the out-of-library case (a sensor delay).
    pub out_of_library: bool,
    /// Every this many cases is also diagnosed against the piloted replay (0: none).
    pub piloted_every: usize,
    /// Worker threads.
    pub threads: usize,
    /// Least held-out visibility of a drawn effect on the linear model.
    pub min_visibility: f64,
    /// Only these kinds' single-effect cases (empty: every kind the Sim carries).
    pub only_kinds: Vec<EffectKind>,
    /// The flights.
    pub sim: super::simtruth::SimTruthOptions,
    /// Diagnosis options.
    pub diagnose: DiagnoseOptions,
    /// Also time one diagnosis of a ~120 s Sim-truth flight at 200 Hz against the piloted
    /// replay (the timing case on the path `xflex run` logs take).
    pub long_flight_timing: bool,
}

impl Default for SimBenchOptions {
    fn default() -> Self {
        Self {
            seed: 6,
            per_kind: 4,
            none_cases: 12,
            out_of_library: true,
            piloted_every: 1,
            threads: 2,
            min_visibility: 0.3,
            only_kinds: Vec::new(),
            sim: super::simtruth::SimTruthOptions::default(),
            diagnose: DiagnoseOptions::default(),
            long_flight_timing: true,
        }
    }
}

/// What a case hides.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CaseKind {
    /// One library effect.
    Single,
    /// No effect.
    None,
    /// Two library effects.
    Two,
    /// An effect outside the library.
    OutOfLibrary,
}

/// One case's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Case number.
    pub index: usize,
    /// What it hides.
    pub case: CaseKind,
    /// Hidden library effects.
    pub truth: Vec<Effect>,
    /// Out-of-library description.
    pub out_of_library: Option<String>,
    /// Held-out visibility of the truth.
    pub visibility: f64,
    /// The diagnosis' verdict.
    pub verdict: Vec<Effect>,
    /// Top-1 kind correct (single), or all truths found (two), or empty verdict (none).
    pub kind_correct: bool,
    /// Target correct given the kind (single).
    pub target_correct: bool,
    /// Target correct or indistinguishable from the true one on this flight's commands
    /// ([`super::diagnose::indistinguishable_targets`]; single).
    pub target_up_to_indistinguishable: bool,
    /// Parameter error (single, kind correct and target correct or indistinguishable).
    pub param_error: Option<f64>,
    /// Held-out shrink.
    pub shrink: Option<f64>,
    /// The diagnosis flagged "no candidate closes it".
    pub no_candidate_closes_it: bool,
    /// Diagnosis notes.
    pub notes: Vec<String>,
    /// Diagnosis wall time, s.
    pub time_s: f64,
}

/// Per-kind row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct KindRow {
    /// Kind.
    pub kind: EffectKind,
    /// Cases.
    pub cases: usize,
    /// Kind correct.
    pub kind_correct: usize,
    /// Target correct.
    pub target_correct: usize,
    /// Target correct or indistinguishable from the true one on the flight's commands.
    pub target_up_to_indistinguishable: usize,
    /// Median parameter error.
    pub median_param_error: Option<f64>,
    /// Median shrink.
    pub median_shrink: Option<f64>,
}

/// Headline figures.
#[derive(Debug, Clone, Serialize)]
pub struct BenchSummary {
    /// Number of cases.
    pub cases: usize,
    /// Single-effect cases.
    pub single_cases: usize,
    /// Top-1 kind accuracy over single-effect cases.
    pub top1_accuracy: f64,
    /// Target accuracy among kind-correct single cases.
    pub target_accuracy: f64,
    /// The same, counting a target the flight's commands cannot tell from the true one
    /// (proportional commands, [`super::diagnose::indistinguishable_targets`]) as correct.
    pub target_accuracy_up_to_indistinguishable: f64,
    /// Median parameter error (kind and target correct).
    pub median_param_error: f64,
    /// Fraction of those with parameter error <= 15 %.
    pub param_within_15pct: f64,
    /// Median held-out shrink over single cases with a verdict.
    pub median_shrink: f64,
    /// Mean held-out shrink over the same.
    pub mean_shrink: f64,
    /// Fraction of those with shrink >= 0.7.
    pub shrink_at_least_0_7: f64,
    /// "None" cases.
    pub none_cases: usize,
    /// False positives among them.
    pub none_false_positives: usize,
    /// Two-effect cases.
    pub two_cases: usize,
    /// Two-effect cases with both effects found.
    pub two_both_found: usize,
    /// Out-of-library case flagged "no candidate closes it" (None: not run).
    pub out_of_library_flagged: Option<bool>,
    /// Mean diagnosis time per case, s.
    pub mean_time_s: f64,
    /// Longest diagnosis time, s.
    pub max_time_s: f64,
    /// One diagnosis of a ~120 s flight at 200 Hz, s (including the model reduction).
    pub long_flight_time_s: Option<f64>,
    /// Its duration, s, and rate, Hz.
    pub long_flight: Option<(f64, f64)>,
}

/// The benchmark's report.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Options used.
    pub options: BenchOptions,
    /// The fast simulator's structure.
    pub model: ModalSummary,
    /// Every case.
    pub cases: Vec<CaseResult>,
    /// Per kind.
    pub per_kind: Vec<KindRow>,
    /// Headline figures.
    pub summary: BenchSummary,
    /// Total wall time, s.
    pub wall_s: f64,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// One progress line on stderr for a finished case: `[gap] LABEL: case K/N (truth) -> verdict,
/// time`, so a benchmark of many minutes shows where it is.
pub fn report_case_progress(label: &str, done: usize, total: usize, r: &CaseResult) {
    let names = |list: &[Effect]| {
        if list.is_empty() {
            "none".to_string()
        } else {
            list.iter()
                .map(|e| format!("{} {}", e.kind.name(), e.target))
                .collect::<Vec<_>>()
                .join(" + ")
        }
    };
    let truth = match &r.out_of_library {
        Some(o) => o.clone(),
        None => names(&r.truth),
    };
    eprintln!(
        "[gap] {label}: case {done}/{total} ({truth}) -> {}{} in {:.1} s",
        names(&r.verdict),
        if r.no_candidate_closes_it {
            ", no candidate closes it"
        } else {
            ""
        },
        r.time_s
    );
}

/// How a case's verdict scores against its truth (see [`CaseResult`]'s fields).
pub struct VerdictScore {
    /// Top-1 kind correct (single), all truths found (two), empty verdict (none and
    /// out-of-library).
    pub kind_correct: bool,
    /// Target correct given the kind (single; as `kind_correct` otherwise).
    pub target_correct: bool,
    /// Target correct or indistinguishable from the true one on the flight's commands.
    pub target_up_to_indistinguishable: bool,
    /// Parameter error (single, kind correct, target correct or indistinguishable).
    pub param_error: Option<f64>,
}

/// Scores `verdict` against `truth` for a case of kind `case` flown as `flight` (its commands
/// decide which targets are indistinguishable). Shared by both benchmarks' truths.
pub fn score_verdict(
    case: &CaseKind,
    truth: &[Effect],
    verdict: &[Effect],
    flight: &FlightData,
) -> VerdictScore {
    let all_found = |pred: bool| VerdictScore {
        kind_correct: pred,
        target_correct: pred,
        target_up_to_indistinguishable: pred,
        param_error: None,
    };
    match case {
        CaseKind::Single => {
            let t = &truth[0];
            match verdict.first() {
                Some(v) if v.kind == t.kind => {
                    let exact = v.target == t.target;
                    let equivalent = exact
                        || super::diagnose::indistinguishable_targets(flight, v)
                            .contains(&t.target);
                    VerdictScore {
                        kind_correct: true,
                        target_correct: exact,
                        target_up_to_indistinguishable: equivalent,
                        param_error: equivalent.then(|| param_error(t, v)),
                    }
                }
                _ => all_found(false),
            }
        }
        CaseKind::Two => all_found(truth.iter().all(|t| verdict.iter().any(|v| same(t, v)))),
        CaseKind::None | CaseKind::OutOfLibrary => all_found(verdict.is_empty()),
    }
}

/// Parameter error of `est` against `truth` (see the module doc).
pub fn param_error(truth: &Effect, est: &Effect) -> f64 {
    let (t, e) = (truth.main_param(), est.main_param());
    let null = truth.kind.null_value();
    let den = if null.is_finite() && null != 0.0 {
        (t - null).abs()
    } else {
        t.abs()
    };
    (e - t).abs() / den.max(1e-300)
}

impl BenchReport {
    /// The acceptance checks of issue 6 that fail (empty: all pass).
    pub fn acceptance_failures(&self) -> Vec<String> {
        self.summary.acceptance_failures()
    }

    /// A plain-text table of the per-kind results and the headline figures.
    pub fn table(&self) -> String {
        table_text(&self.per_kind, &self.summary)
    }
}

impl BenchSummary {
    /// The acceptance checks of issue 6 that fail (empty: all pass).
    pub fn acceptance_failures(&self) -> Vec<String> {
        let s = self;
        let mut f = Vec::new();
        if s.top1_accuracy < 0.9 {
            f.push(format!("top-1 accuracy {:.2} < 0.90", s.top1_accuracy));
        }
        if s.target_accuracy < 0.9 {
            f.push(format!("target accuracy {:.2} < 0.90", s.target_accuracy));
        }
        if s.median_param_error > 0.15 {
            f.push(format!(
                "median parameter error {:.3} > 0.15",
                s.median_param_error
            ));
        }
        if s.median_shrink < 0.7 {
            f.push(format!("median shrink {:.2} < 0.7", s.median_shrink));
        }
        let allowed = s.none_cases.div_ceil(10);
        if s.none_false_positives > allowed {
            f.push(format!(
                "{} false positives in {} none cases (> {allowed})",
                s.none_false_positives, s.none_cases
            ));
        }
        if s.out_of_library_flagged == Some(false) {
            f.push("out-of-library case not reported as `no candidate closes it`".into());
        }
        if let Some(t) = s.long_flight_time_s {
            if t > 60.0 {
                f.push(format!("120 s flight diagnosis took {t:.1} s > 60 s"));
            }
        }
        f
    }
}

/// A plain-text table of per-kind rows and the headline figures.
pub fn table_text(per_kind: &[KindRow], s: &BenchSummary) -> String {
    let mut o = String::new();
    o.push_str(&format!(
        "{:<22} {:>5} {:>6} {:>7} {:>8} {:>10} {:>8}\n",
        "kind", "cases", "kind", "target", "target~", "param_err", "shrink"
    ));
    let fmt = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
    for r in per_kind {
        o.push_str(&format!(
            "{:<22} {:>5} {:>6} {:>7} {:>8} {:>10} {:>8}\n",
            r.kind.name(),
            r.cases,
            r.kind_correct,
            r.target_correct,
            r.target_up_to_indistinguishable,
            fmt(r.median_param_error),
            fmt(r.median_shrink)
        ));
    }
    o.push_str(&format!(
        "\ncases {} (single {}, none {}, two {}, out-of-library {})\n",
        s.cases,
        s.single_cases,
        s.none_cases,
        s.two_cases,
        if s.out_of_library_flagged.is_some() {
            1
        } else {
            0
        }
    ));
    o.push_str(&format!(
        "top-1 effect accuracy {:.1} %  (>= 90 %)\n",
        100.0 * s.top1_accuracy
    ));
    o.push_str(&format!(
        "target accuracy       {:.1} %  (>= 90 % of those; {:.1} % counting targets the \
         flight's commands cannot tell apart, target~)\n",
        100.0 * s.target_accuracy,
        100.0 * s.target_accuracy_up_to_indistinguishable
    ));
    o.push_str(&format!(
        "parameter error       median {:.3}, {:.0} % within 15 %\n",
        s.median_param_error,
        100.0 * s.param_within_15pct
    ));
    o.push_str(&format!(
        "held-out shrink       median {:.3}, mean {:.3}, {:.0} % >= 0.7\n",
        s.median_shrink,
        s.mean_shrink,
        100.0 * s.shrink_at_least_0_7
    ));
    o.push_str(&format!(
        "false positives       {} in {} none cases (<= 1 in 10)\n",
        s.none_false_positives, s.none_cases
    ));
    o.push_str(&format!(
        "two-effect cases      {} of {} with both found\n",
        s.two_both_found, s.two_cases
    ));
    if let Some(fl) = s.out_of_library_flagged {
        o.push_str(&format!(
            "out-of-library        flagged `no candidate closes it`: {fl}\n"
        ));
    }
    o.push_str(&format!(
        "time per case         mean {:.2} s, max {:.2} s\n",
        s.mean_time_s, s.max_time_s
    ));
    if let (Some(t), Some((d, r))) = (s.long_flight_time_s, s.long_flight) {
        o.push_str(&format!(
            "one {d:.0} s flight at {r:.0} Hz: {t:.1} s (< 60 s)\n"
        ));
    }
    o
}

/// The default vehicle's NDoF model at the synth options' condition and its sensor noise RMS (SI,
/// from config/x56/sensors.toml, the seed table), in model output order.
pub fn default_model(synth: &SynthOptions) -> anyhow::Result<(StateSpace, Vec<f64>)> {
    let (v, ae) = crate::analysis::model_cli::load_default()?;
    let c = synth.condition;
    let m = crate::model::ndof::build_ndof(&v, &ae, c.keas, c.altitude_m, c.fuel)?;
    let ss = m.to_state_space()?;
    let noise = ss
        .output_names
        .iter()
        .map(|n| {
            v.sensors
                .iter()
                .find(|s| s.name == *n)
                .map(|s| s.noise_rms)
                .ok_or_else(|| anyhow::anyhow!("no sensor spec for output `{n}`"))
        })
        .collect::<anyhow::Result<Vec<f64>>>()?;
    Ok((ss, noise))
}

/// Everything a case draw needs, computed once per bench.
struct Prep<'a> {
    base: &'a StateSpace,
    modal: &'a ModalModel,
    design: InputDesign,
    base_y: DMatrix<f64>,
    noise: Vec<f64>,
    channels: Vec<usize>,
    modes: Vec<usize>,
    eta_rms_large: Vec<f64>,
}

impl Prep<'_> {
    fn draw(&self, kind: EffectKind, o: &BenchOptions, rng: &mut ChaCha8Rng) -> (Effect, f64) {
        let mut last = None;
        for _ in 0..40 {
            let e = random_effect(
                kind,
                self.modal,
                &self.design,
                &self.channels,
                &self.modes,
                &self.noise,
                &self.eta_rms_large,
                &self.modal.sensor_bandwidth_hz,
                &o.synth,
                rng,
            );
            let vis = heldout_visibility(
                self.modal,
                &self.design,
                std::slice::from_ref(&e),
                &self.base_y,
                &self.noise,
                &self.channels,
            );
            if vis >= o.min_visibility {
                return (e, vis);
            }
            last = Some((e, vis));
        }
        last.expect("at least one draw")
    }
}

/// Body-flap wake: a 0.5-4 Hz random deflection of both body flaps (RMS 0.6 deg), unrecorded.
fn wake_disturbance(base: &StateSpace, n: usize, dt: f64, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    let white: Vec<f64> = (0..n).map(|_| StandardNormal.sample(rng)).collect();
    let (q, _) = resonance(&white, 1.5, 0.6, dt);
    let hp: Vec<f64> = {
        // Remove the slow content (< ~0.5 Hz) with a first-order high-pass.
        let a = (-2.0 * std::f64::consts::PI * 0.5 * dt).exp();
        let mut y = 0.0;
        let mut prev = 0.0;
        q.iter()
            .map(|&x| {
                y = a * (y + x - prev);
                prev = x;
                y
            })
            .collect()
    };
    let rms = (hp.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let s = 0.6_f64.to_radians() / rms.max(1e-300);
    let mut d = DMatrix::zeros(n, base.n_inputs());
    for (j, name) in base.input_names.iter().enumerate() {
        if name.starts_with("BF") {
            for k in 0..n {
                d[(k, j)] = hp[k] * s;
            }
        }
    }
    d
}

/// Runs the benchmark on the default vehicle.
pub fn run_bench(opts: &BenchOptions) -> anyhow::Result<BenchReport> {
    let (base, noise) = default_model(&opts.synth)?;
    run_bench_on(&base, &noise, opts)
}

/// Runs the benchmark on `base` with sensor noise `noise` (model output order).
pub fn run_bench_on(
    base: &StateSpace,
    noise: &[f64],
    opts: &BenchOptions,
) -> anyhow::Result<BenchReport> {
    let t0 = Instant::now();
    let dt = 1.0 / opts.synth.sample_rate_hz;
    let modal = ModalModel::new(base, dt)?;
    let design = design_inputs(&base.input_names, &opts.synth);
    let base_run = modal.simulate(&[], &design.u)?;
    let channels: Vec<usize> = (0..base.n_outputs())
        .filter(|&i| {
            !opts
                .diagnose
                .exclude_outputs
                .contains(&base.output_names[i])
        })
        .collect();
    let eta_rms_large: Vec<f64> = (0..modal.elastic.len())
        .map(|e| {
            let (mut s, mut c) = (0.0, 0usize);
            for r in &design.large {
                for k in r.clone() {
                    s += base_run.eta[(k, e)].powi(2);
                    c += 1;
                }
            }
            (s / c.max(1) as f64).sqrt()
        })
        .collect();
    let fs = opts.synth.sample_rate_hz;
    let mut prep = Prep {
        base,
        modal: &modal,
        design,
        base_y: base_run.y.clone(),
        noise: noise.to_vec(),
        channels,
        modes: Vec::new(),
        eta_rms_large,
    };
    // Eligible modes: a kept root below 0.35 fs whose 6 % frequency shift is visible.
    prep.modes = (0..modal.elastic.len())
        .filter(|&e| {
            let em = &modal.elastic[e];
            em.root.is_some() && em.omega_radps < 0.35 * 2.0 * std::f64::consts::PI * fs && {
                let eff = Effect::new(EffectKind::ModeFrequency, &em.name, vec![0.06]);
                heldout_visibility(
                    &modal,
                    &prep.design,
                    &[eff],
                    &prep.base_y,
                    &prep.noise,
                    &prep.channels,
                ) >= opts.min_visibility
            }
        })
        .collect();
    anyhow::ensure!(
        !prep.modes.is_empty(),
        "no elastic mode is visible in the design"
    );
    // The case list.
    let kinds: Vec<EffectKind> = if opts.only_kinds.is_empty() {
        EffectKind::ALL.to_vec()
    } else {
        opts.only_kinds.clone()
    };
    let mut plan: Vec<(CaseKind, Vec<EffectKind>)> = Vec::new();
    for r in 0..opts.per_kind {
        for &k in &kinds {
            let _round = r;
            plan.push((CaseKind::Single, vec![k]));
        }
    }
    for _ in 0..opts.none_cases {
        plan.push((CaseKind::None, vec![]));
    }
    let pairs = [
        (EffectKind::TransportDelay, EffectKind::ModeFrequency),
        (EffectKind::ControlEffectiveness, EffectKind::SensorBias),
        (EffectKind::Freeplay, EffectKind::SensorScale),
        (EffectKind::ModeDamping, EffectKind::ActuatorBandwidth),
        (EffectKind::RateLimit, EffectKind::SensorBandwidth),
    ];
    for i in 0..opts.two_effect_cases {
        let (a, b) = pairs[i % pairs.len()];
        plan.push((CaseKind::Two, vec![a, b]));
    }
    if opts.out_of_library {
        plan.push((CaseKind::OutOfLibrary, vec![]));
    }
    // Cases run in parallel; each diagnosis single-threaded.
    let mut opts_case = opts.clone();
    opts_case.diagnose.threads = 1;
    let opts_case = &opts_case;
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<CaseResult>> = Mutex::new(Vec::new());
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..opts.threads.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= plan.len() {
                    break;
                }
                match run_case(&prep, opts_case, i, &plan[i]) {
                    Ok(r) => {
                        let mut all = results.lock().expect("results");
                        report_case_progress("bench", all.len() + 1, plan.len(), &r);
                        all.push(r);
                    }
                    Err(e) => errors
                        .lock()
                        .expect("errors")
                        .push(format!("case {i}: {e}")),
                }
            });
        }
    });
    let errors = errors.into_inner().expect("errors");
    anyhow::ensure!(
        errors.is_empty(),
        "bench cases failed: {}",
        errors.join("; ")
    );
    let mut cases = results.into_inner().expect("results");
    cases.sort_by_key(|c| c.index);
    // Long flight timing.
    let (long_t, long_desc) = if opts.long_flight_timing {
        let lo = SynthOptions::long_flight();
        let d = design_inputs(&base.input_names, &lo);
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5eed_1209);
        let m200 = ModalModel::new(base, 1.0 / lo.sample_rate_hz)?;
        let truth = [Effect::new(EffectKind::TransportDelay, "all", vec![0.04])];
        let flight = synth_flight(base, &m200, &d, &truth, None, noise, &lo, &mut rng, "long")?;
        // Timed: what `diagnose` does (model reduction included).
        let t = Instant::now();
        let _ = super::diagnose::diagnose(base, &flight, noise, &opts.diagnose)?;
        (
            Some(t.elapsed().as_secs_f64()),
            Some((
                flight.n_samples() as f64 / lo.sample_rate_hz,
                lo.sample_rate_hz,
            )),
        )
    } else {
        (None, None)
    };
    let summary = summarize(&cases, long_t, long_desc);
    let per_kind = per_kind_rows(&cases);
    Ok(BenchReport {
        options: opts.clone(),
        model: modal.summary.clone(),
        cases,
        per_kind,
        summary,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

fn same(a: &Effect, b: &Effect) -> bool {
    a.kind == b.kind && a.target == b.target
}

fn run_case(
    prep: &Prep,
    opts: &BenchOptions,
    index: usize,
    plan: &(CaseKind, Vec<EffectKind>),
) -> anyhow::Result<CaseResult> {
    let mut rng = ChaCha8Rng::seed_from_u64(
        opts.seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(index as u64 * 0xD1B5_4A32_D192_ED03 + 1),
    );
    let (case, kinds) = plan;
    let mut truth = Vec::new();
    let mut vis = 0.0;
    for &k in kinds {
        let (e, v) = prep.draw(k, opts, &mut rng);
        truth.push(e);
        vis += v;
    }
    let n = prep.design.u.nrows();
    let dt = prep.modal.dt_s;
    let (dist, ool) = if *case == CaseKind::OutOfLibrary {
        (
            Some(wake_disturbance(prep.base, n, dt, &mut rng)),
            Some(
                "body-flap wake: unrecorded 0.5-4 Hz deflection of both body flaps, 0.6 deg RMS"
                    .to_string(),
            ),
        )
    } else {
        (None, None)
    };
    let flight = synth_flight(
        prep.base,
        prep.modal,
        &prep.design,
        &truth,
        dist.as_ref(),
        &prep.noise,
        &opts.synth,
        &mut rng,
        &format!("case{index}"),
    )?;
    let d = diagnose_modal(prep.modal, &flight, &prep.noise, &opts.diagnose)?;
    let sc = score_verdict(case, &truth, &d.verdict, &flight);
    Ok(CaseResult {
        index,
        case: case.clone(),
        truth,
        out_of_library: ool,
        visibility: vis,
        verdict: d.verdict.clone(),
        kind_correct: sc.kind_correct,
        target_correct: sc.target_correct,
        target_up_to_indistinguishable: sc.target_up_to_indistinguishable,
        param_error: sc.param_error,
        shrink: d.shrink,
        no_candidate_closes_it: d.no_candidate_closes_it,
        notes: d.notes.clone(),
        time_s: d.time_s,
    })
}

/// Per-kind rows of the single-effect cases.
pub fn per_kind_rows(cases: &[CaseResult]) -> Vec<KindRow> {
    EffectKind::ALL
        .iter()
        .filter_map(|&k| {
            let cs: Vec<&CaseResult> = cases
                .iter()
                .filter(|c| c.case == CaseKind::Single && c.truth[0].kind == k)
                .collect();
            if cs.is_empty() {
                return None;
            }
            Some(KindRow {
                kind: k,
                cases: cs.len(),
                kind_correct: cs.iter().filter(|c| c.kind_correct).count(),
                target_correct: cs.iter().filter(|c| c.target_correct).count(),
                target_up_to_indistinguishable: cs
                    .iter()
                    .filter(|c| c.target_up_to_indistinguishable)
                    .count(),
                median_param_error: median(cs.iter().filter_map(|c| c.param_error).collect()),
                median_shrink: median(cs.iter().filter_map(|c| c.shrink).collect()),
            })
        })
        .collect()
}

/// Headline figures of `cases` (with the optional long-flight timing).
pub fn summarize(
    cases: &[CaseResult],
    long_t: Option<f64>,
    long_desc: Option<(f64, f64)>,
) -> BenchSummary {
    let single: Vec<&CaseResult> = cases
        .iter()
        .filter(|c| c.case == CaseKind::Single)
        .collect();
    let ns = single.len().max(1) as f64;
    let kc = single.iter().filter(|c| c.kind_correct).count();
    let tc = single.iter().filter(|c| c.target_correct).count();
    let tc_eq = single
        .iter()
        .filter(|c| c.target_up_to_indistinguishable)
        .count();
    let perr: Vec<f64> = single.iter().filter_map(|c| c.param_error).collect();
    let shr: Vec<f64> = single
        .iter()
        .filter(|c| !c.verdict.is_empty())
        .filter_map(|c| c.shrink)
        .collect();
    let none: Vec<&CaseResult> = cases.iter().filter(|c| c.case == CaseKind::None).collect();
    let two: Vec<&CaseResult> = cases.iter().filter(|c| c.case == CaseKind::Two).collect();
    let ool = cases.iter().find(|c| c.case == CaseKind::OutOfLibrary);
    let times: Vec<f64> = cases.iter().map(|c| c.time_s).collect();
    BenchSummary {
        cases: cases.len(),
        single_cases: single.len(),
        top1_accuracy: kc as f64 / ns,
        target_accuracy: tc as f64 / kc.max(1) as f64,
        target_accuracy_up_to_indistinguishable: tc_eq as f64 / kc.max(1) as f64,
        median_param_error: median(perr.clone()).unwrap_or(f64::NAN),
        param_within_15pct: perr.iter().filter(|&&e| e <= 0.15).count() as f64
            / perr.len().max(1) as f64,
        median_shrink: median(shr.clone()).unwrap_or(f64::NAN),
        mean_shrink: shr.iter().sum::<f64>() / shr.len().max(1) as f64,
        shrink_at_least_0_7: shr.iter().filter(|&&s| s >= 0.7).count() as f64
            / shr.len().max(1) as f64,
        none_cases: none.len(),
        none_false_positives: none.iter().filter(|c| !c.verdict.is_empty()).count(),
        two_cases: two.len(),
        two_both_found: two.iter().filter(|c| c.kind_correct).count(),
        out_of_library_flagged: ool.map(|c| c.no_candidate_closes_it),
        mean_time_s: times.iter().sum::<f64>() / times.len().max(1) as f64,
        max_time_s: times.iter().cloned().fold(0.0, f64::max),
        long_flight_time_s: long_t,
        long_flight: long_desc,
    }
}
