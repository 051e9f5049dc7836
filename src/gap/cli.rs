//! `xflex gap`: load flights, replay them through the model, localize the gap, diagnose the
//! unmodelled effect, report. `main.rs` flattens [`GapArgs`] into its `Gap` subcommand and calls
//! [`gap_command`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use nalgebra::DMatrix;

use super::data::{load_flight, write_csv, LoadOptions, ModelChannels};
use super::localize::{localize, LocalizeOptions, QualChannels, SensorNoise};
use super::replay::{replay_linear, replay_piloted, ReplayModel, TrimReference};
use super::report::{
    before_after, write_report_dir, DiagnosisSummary, FlightReport, GapReport, RunTimes,
};
use super::FlightData;
use crate::config::vehicle::VehicleConfig;
use crate::model::ss::StateSpace;

/// Which model replays the flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelArg {
    /// Both replays; the one closer to the flight on the TRAINING segments is the base (the
    /// linear model for flights it explains, the piloted Sim for flights with the vehicle's own
    /// nonlinearities in them, e.g. any `xflex run` log).
    Auto,
    /// The linear NDoF model (perturbation about the trim).
    Linear,
    /// The nonlinear piloted simulation; the diagnosis is then taken against it, with the
    /// vehicle's own actuator freeplay and rate limits in the fast simulator's base.
    Piloted,
}

/// Where the trim the flight is a perturbation about comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TrimArg {
    /// `trim_vehicle` at the flight's condition (a trim mismatch stays visible as a gap).
    Model,
    /// Means over the first quiet second of the flight.
    Data,
}

/// `xflex gap` arguments.
#[derive(Debug, Clone, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct GapArgs {
    /// `bench` or `convert`; without one, diagnose the flights given.
    #[command(subcommand)]
    pub command: Option<GapSubcommand>,
    /// Flight files: FLIGHT.csv (with FLIGHT.toml) or FLIGHT.mcap (xflex layout).
    pub flights: Vec<PathBuf>,
    /// Replay model (the base the gap and the diagnosis are taken against).
    #[arg(long, value_enum, default_value = "auto")]
    pub model: ModelArg,
    /// Write the machine-readable report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write report.md and SVG figures into this directory.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Resample to this rate, Hz (default: the flight's median step).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Gap threshold, s (default: 3 median steps).
    #[arg(long)]
    pub max_gap_s: Option<f64>,
    /// Trim the perturbations are taken about.
    #[arg(long, value_enum, default_value = "model")]
    pub trim: TrimArg,
    /// Localize only; do not run the effect diagnosis.
    #[arg(long)]
    pub no_diagnose: bool,
}

/// `xflex gap` subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum GapSubcommand {
    /// Withheld-effect benchmark on synthetic flights.
    Bench(BenchArgs),
    /// Convert a flight (e.g. an xflex MCAP log) to the CSV + sidecar format.
    Convert(ConvertArgs),
    /// Fly the example flight (doublets on the flexible Sim) and write it as CSV + sidecar.
    Example(ExampleArgs),
}

/// `xflex gap example` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ExampleArgs {
    /// Output CSV (the sidecar goes next to it).
    #[arg(short, long, default_value = "config/gap/example_flight.csv")]
    pub output: PathBuf,
    /// Sensor-noise seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `xflex gap bench` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Number of cases.
    #[arg(long, default_value_t = 60)]
    pub cases: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the benchmark JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Truth of the synthetic flights: `linear` (the model plus the hidden effect) or `sim` (the
    /// piloted flexible Sim with the effect in its signal path: model error in every flight).
    #[arg(long, value_enum, default_value = "linear")]
    pub truth: BenchTruthArg,
    /// Stick-to-surface mixer of the `--truth sim` flights: `standard` (the vehicle's own, as
    /// every `xflex run` flight: several surfaces move in proportion) or `excitation` (a
    /// flight-test excitation mixer: no two surfaces' commands proportional).
    #[arg(long, value_enum, default_value = "standard")]
    pub mixer: BenchMixerArg,
}

/// The mixer of the Sim-truth flights (`xflex gap bench --truth sim --mixer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchMixerArg {
    /// The vehicle's own mixer.
    Standard,
    /// Every surface on all three stick axes with its own weights.
    Excitation,
}

/// Where `xflex gap bench`'s synthetic flights come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchTruthArg {
    /// The linear model (the diagnosis' own) plus the hidden effect.
    Linear,
    /// The piloted flexible Sim (src/gap/simtruth.rs).
    Sim,
}

/// `xflex gap convert` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ConvertArgs {
    /// Input flight (.mcap or .csv).
    pub input: PathBuf,
    /// Output CSV (the sidecar goes next to it).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Resample to this rate, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
}

/// Loads the default vehicle and its condition-independent aeroelastic data.
fn vehicle() -> anyhow::Result<(VehicleConfig, crate::model::x56_aeroelastic::X56Aeroelastic)> {
    crate::analysis::model_cli::load_default()
}

/// The model's channel names from the vehicle (the NDoF model names its inputs and outputs by
/// the vehicle's actuators and sensors).
pub fn vehicle_channels(v: &VehicleConfig) -> ModelChannels {
    ModelChannels {
        inputs: v.actuator_names.clone(),
        outputs: v.sensors.iter().map(|s| s.name.clone()).collect(),
    }
}

/// Noise models of the flight's outputs from the vehicle's sensor table.
pub fn sensor_noise(v: &VehicleConfig, names: &[String]) -> Vec<SensorNoise> {
    names
        .iter()
        .map(|n| {
            v.sensors
                .iter()
                .find(|s| &s.name == n)
                .map(|s| SensorNoise {
                    rms: s.noise_rms,
                    frequency_hz: s.frequency_hz,
                    damping: s.damping,
                })
                .unwrap_or(SensorNoise {
                    rms: 0.0,
                    frequency_hz: f64::INFINITY,
                    damping: 1.0,
                })
        })
        .collect()
}

/// The piloted replay a diagnosis is taken against: its outputs as perturbations about the
/// flight's trim (flight column order) and the vehicle's own effects it carries
/// ([`crate::gap::replay::vehicle_base_effects`]).
pub struct PilotedBaseline<'a> {
    /// Piloted replay outputs, perturbations.
    pub outputs: &'a DMatrix<f64>,
    /// The base effects the fast simulator carries to match it.
    pub base_effects: Vec<crate::gap::effects::Effect>,
    /// The vehicle the replay flew (for the refinement on the Sim, [`crate::gap::refine`]).
    pub vehicle: &'a VehicleConfig,
    /// The flight, absolute values.
    pub flight: &'a FlightData,
    /// The trim the perturbations are about.
    pub trim: &'a TrimReference,
}

/// The effect diagnosis ([`crate::gap::diagnose::diagnose_modal`]) on the perturbation flight,
/// against the linear model or, with `piloted`, against the piloted replay; with the augmented
/// model's perturbation outputs for the "after" gap (the piloted Sim flying the verdict,
/// [`crate::gap::refine::diagnose_piloted`], or the fast simulator with the verdict).
pub fn run_diagnosis(
    base: &StateSpace,
    flight: &FlightData,
    noise_rms: &[f64],
    piloted: Option<PilotedBaseline>,
) -> anyhow::Result<Option<DiagnosisSummary>> {
    use crate::gap::diagnose::{diagnose_modal, DiagnoseOptions};
    use crate::gap::effects::ModalModel;
    use crate::gap::replay::fast_outputs;
    let modal = ModalModel::new(base, flight.dt_s())?;
    let (d, refined_after, refine_s) = match &piloted {
        Some(p) => {
            let opts = DiagnoseOptions {
                base_effects: p.base_effects.clone(),
                ..DiagnoseOptions::default()
            };
            let out = crate::gap::refine::diagnose_piloted(&crate::gap::refine::PilotedInputs {
                vehicle: p.vehicle,
                flight: p.flight,
                trim: p.trim,
                pert: flight,
                piloted_pert: p.outputs,
                modal: &modal,
                noise_rms,
                opts: &opts,
                progress: Some(&|m: &str| progress(&format!("  {m}"))),
            })?;
            (out.diagnosis, out.refined_after, out.refine_s)
        }
        None => (
            diagnose_modal(&modal, flight, noise_rms, &DiagnoseOptions::default())?,
            None,
            0.0,
        ),
    };
    let verdict = d
        .verdict
        .iter()
        .map(|e| super::report::VerdictItem {
            effect: e.kind.name().to_string(),
            target: e.target.clone(),
            params: e.named_params(&base.output_names),
            indistinguishable_from: crate::gap::diagnose::indistinguishable_targets(flight, e),
        })
        .collect::<Vec<_>>();
    let ranking = d
        .ranking
        .iter()
        .map(|c| {
            let mut v = serde_json::to_value(c).unwrap_or(serde_json::Value::Null);
            let named = crate::gap::effects::Effect::new(c.effect, &c.target, c.params.clone())
                .named_params(&base.output_names);
            if let Some(o) = v.as_object_mut() {
                o.insert("params".into(), named);
            }
            v
        })
        .collect();
    let mut notes = d.notes.clone();
    for v in verdict
        .iter()
        .filter(|v| !v.indistinguishable_from.is_empty())
    {
        notes.push(format!(
            "{} on `{}`: the flight's commands of {} are proportional to `{}`'s (|r| >= {}), so              the resonance's input could as well be any of them; fly independent surface              excitation to tell them apart",
            v.effect,
            v.target,
            v.indistinguishable_from.join(", "),
            v.target,
            crate::gap::diagnose::PROPORTIONAL_COMMAND_CORRELATION
        ));
    }
    notes.push(format!(
        "held-out normalized MSE before {:.3}, after {:.3}, floor {:.3}; shrink {}{}",
        d.gap_before,
        d.gap_after,
        d.noise_floor,
        d.shrink.map(|s| format!("{s:.3}")).unwrap_or("-".into()),
        if d.no_candidate_closes_it {
            "; no candidate in the library closes the gap"
        } else {
            ""
        }
    ));
    // Against the piloted replay the diagnosis returns them (the Sim flying the verdict).
    let after_outputs = match refined_after {
        Some(a) => Some(a),
        None if d.verdict.is_empty() => None,
        None => Some(fast_outputs(&modal, &d.verdict, flight)?),
    };
    Ok(Some(DiagnosisSummary {
        verdict,
        ranking,
        after_outputs,
        notes,
        refine_s,
    }))
}

/// Mean noise-normalized MSE of `model` (perturbation outputs, flight column order) against the
/// perturbation flight on its TRAINING segments, over the channels with a noise RMS (positions
/// excluded, as in the diagnosis): 1 for a model that explains the flight to the noise. What
/// `--model auto` picks the base by (held-out segments stay untouched for the diagnosis).
pub fn training_gap(pert: &FlightData, model: &DMatrix<f64>, noise_rms: &[f64]) -> f64 {
    let exclude = crate::gap::diagnose::DiagnoseOptions::default().exclude_outputs;
    let rows: Vec<usize> = pert
        .segments
        .iter()
        .filter(|s| s.role == super::SegmentRole::Train)
        .flat_map(|s| pert.segment_range(s))
        .collect();
    let mut total = 0.0;
    let mut channels = 0usize;
    for (c, name) in pert.output_names.iter().enumerate() {
        let sigma = noise_rms.get(c).copied().unwrap_or(f64::NAN);
        if !(sigma.is_finite() && sigma > 0.0) || exclude.contains(name) {
            continue;
        }
        let (mut acc, mut cnt) = (0.0, 0usize);
        for &k in &rows {
            let e = (pert.outputs[(k, c)] - model[(k, c)]) / sigma;
            if e.is_finite() {
                acc += e * e;
                cnt += 1;
            }
        }
        if cnt > 0 {
            total += acc / cnt as f64;
            channels += 1;
        }
    }
    if channels == 0 {
        f64::NAN
    } else {
        total / channels as f64
    }
}

/// `xflex gap bench`: the withheld-effect benchmark ([`crate::gap::bench::run_bench`]) with
/// about `cases` cases (one sixth "none", one twelfth two-effect, the rest spread over the 12
/// effects).
pub fn bench_command(args: &BenchArgs) -> anyhow::Result<i32> {
    if args.truth == BenchTruthArg::Sim {
        return crate::gap::simtruth::sim_bench_command(
            args.cases,
            args.seed,
            match args.mixer {
                BenchMixerArg::Standard => crate::gap::simtruth::TruthMixer::Standard,
                BenchMixerArg::Excitation => crate::gap::simtruth::TruthMixer::Excitation,
            },
            args.json.as_deref(),
        );
    }
    use crate::gap::bench::{run_bench, BenchOptions};
    let n_kinds = crate::gap::effects::EffectKind::ALL.len();
    let none_cases = (args.cases / 6).max(2);
    let two_effect_cases = (args.cases / 12).max(1);
    let per_kind = (args.cases.saturating_sub(none_cases + two_effect_cases) / n_kinds).max(1);
    let opts = BenchOptions {
        seed: args.seed,
        per_kind,
        none_cases,
        two_effect_cases,
        ..BenchOptions::default()
    };
    progress(&format!(
        "bench: {} single-effect, {none_cases} none, {two_effect_cases} two-effect cases",
        per_kind * n_kinds
    ));
    let rep = run_bench(&opts)?;
    let text = serde_json::to_string_pretty(&rep)?;
    if let Some(p) = &args.json {
        std::fs::write(p, &text).with_context(|| format!("writing {}", p.display()))?;
    }
    println!("{}", rep.table());
    let failures = rep.acceptance_failures();
    for f in &failures {
        println!("acceptance: {f}");
    }
    Ok(if failures.is_empty() { 0 } else { 1 })
}

fn progress(msg: &str) {
    eprintln!("[gap] {msg}");
}

/// Everything the pipeline produced for one flight (for tests and the report).
#[derive(Debug, Clone)]
pub struct FlightResult {
    /// The flight as loaded (absolute).
    pub flight: FlightData,
    /// The flight as perturbations about the trim.
    pub perturbation: FlightData,
    /// The replay's perturbation outputs.
    pub sim: DMatrix<f64>,
    /// The augmented model's perturbation outputs (with a verdict).
    pub after: Option<DMatrix<f64>>,
    /// The report part.
    pub report: FlightReport,
}

/// Runs the pipeline on the flight files and returns the report and per-flight results.
pub fn analyze(args: &GapArgs) -> anyhow::Result<(GapReport, Vec<FlightResult>)> {
    if args.flights.is_empty() {
        anyhow::bail!(
            "give at least one flight file (FLIGHT.csv with FLIGHT.toml, or FLIGHT.mcap)"
        );
    }
    let t_all = Instant::now();
    let mut times = RunTimes::default();
    let t = Instant::now();
    let (veh, ae) = vehicle()?;
    times.model_s += t.elapsed().as_secs_f64();
    let chans = vehicle_channels(&veh);
    let lopts = LocalizeOptions::default();
    let mut models: BTreeMap<String, StateSpace> = BTreeMap::new();
    let mut results = Vec::new();
    let nf = args.flights.len();
    for (fi, path) in args.flights.iter().enumerate() {
        progress(&format!(
            "flight {}/{nf}: loading {}",
            fi + 1,
            path.display()
        ));
        let t = Instant::now();
        let data = load_flight(
            path,
            &chans,
            &LoadOptions {
                rate_hz: args.rate,
                max_gap_s: args.max_gap_s,
            },
        )?;
        times.load_s += t.elapsed().as_secs_f64();
        let c = data.condition;
        let key = format!("{:.6}/{:.3}/{:.6}", c.keas, c.altitude_m, c.fuel);
        let t = Instant::now();
        if !models.contains_key(&key) {
            progress(&format!(
                "flight {}/{nf}: building the NDoF model at {:.1} KEAS, {:.0} m, fuel {:.2}",
                fi + 1,
                c.keas,
                c.altitude_m,
                c.fuel
            ));
            let m = crate::model::ndof::build_ndof(&veh, &ae, c.keas, c.altitude_m, c.fuel)
                .with_context(|| {
                    format!("building the model at the condition of {}", path.display())
                })?;
            models.insert(key.clone(), m.to_state_space()?);
        }
        times.model_s += t.elapsed().as_secs_f64();
        let ss = &models[&key];
        progress(&format!(
            "flight {}/{nf}: replaying {} samples ({:.1} s at {} Hz) through the {} model",
            fi + 1,
            data.n_samples(),
            data.n_samples() as f64 / data.sample_rate_hz,
            data.sample_rate_hz,
            match args.model {
                ModelArg::Auto => "linear and the piloted",
                ModelArg::Linear => "linear",
                ModelArg::Piloted => "piloted",
            }
        ));
        let t = Instant::now();
        let trim = match args.trim {
            TrimArg::Model => TrimReference::from_model(&veh, &data)?,
            TrimArg::Data => TrimReference::from_data(&data, 1.0)?,
        };
        let pert = trim.perturbation_flight(&data);
        let noise = sensor_noise(&veh, &data.output_names);
        let rms: Vec<f64> = noise.iter().map(|n| n.rms).collect();
        let mut choice_notes = Vec::new();
        let (mut replay, chosen) = match args.model {
            ModelArg::Linear => (replay_linear(ss, &data, &trim)?, ReplayModel::Linear),
            ModelArg::Piloted => (replay_piloted(&veh, &data)?, ReplayModel::Piloted),
            ModelArg::Auto => {
                let lin = replay_linear(ss, &data, &trim)?;
                match replay_piloted(&veh, &data) {
                    Ok(pil) => {
                        let gl = training_gap(
                            &pert,
                            &trim.output_perturbation(&data, &lin.outputs),
                            &rms,
                        );
                        let gp = training_gap(
                            &pert,
                            &trim.output_perturbation(&data, &pil.outputs),
                            &rms,
                        );
                        let piloted_wins = gp < gl || (gp.is_finite() && !gl.is_finite());
                        choice_notes.push(format!(
                            "--model auto: training-segment gap (mean normalized MSE, floor 1) \
                             {gl:.3} linear, {gp:.3} piloted: the {} model is the base",
                            if piloted_wins { "piloted" } else { "linear" }
                        ));
                        if piloted_wins {
                            (pil, ReplayModel::Piloted)
                        } else {
                            (lin, ReplayModel::Linear)
                        }
                    }
                    Err(e) => {
                        choice_notes.push(format!(
                            "--model auto: the piloted replay failed ({e:#}); the linear model \
                             is the base"
                        ));
                        (lin, ReplayModel::Linear)
                    }
                }
            }
        };
        replay.notes.extend(choice_notes);
        times.replay_s += t.elapsed().as_secs_f64();
        let sim = trim.output_perturbation(&data, &replay.outputs);
        progress(&format!("flight {}/{nf}: localizing", fi + 1));
        let t = Instant::now();
        let loc = localize(
            &pert,
            &sim,
            &noise,
            &QualChannels::by_name(&data.output_names),
            &lopts,
        );
        times.localize_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let diag = if args.no_diagnose {
            None
        } else {
            progress(&format!(
                "flight {}/{nf}: diagnosing against the {} model",
                fi + 1,
                match chosen {
                    ReplayModel::Linear => "linear",
                    ReplayModel::Piloted => "piloted",
                }
            ));
            let piloted = (chosen == ReplayModel::Piloted).then(|| PilotedBaseline {
                outputs: &sim,
                base_effects: crate::gap::replay::vehicle_base_effects(&veh, &data),
                vehicle: &veh,
                flight: &data,
                trim: &trim,
            });
            run_diagnosis(ss, &pert, &rms, piloted)?
        };
        times.diagnose_s += t.elapsed().as_secs_f64();
        let mut diagnosis_notes = Vec::new();
        let (verdict, ranking, after) = match diag {
            Some(d) => {
                times.refine_s += d.refine_s;
                diagnosis_notes.extend(d.notes);
                (d.verdict, d.ranking, d.after_outputs)
            }
            None => {
                diagnosis_notes.push(if args.no_diagnose {
                    "diagnosis skipped (--no-diagnose)".to_string()
                } else {
                    "no effect diagnosis in this build: localization only".to_string()
                });
                (Vec::new(), Vec::new(), None)
            }
        };
        let after_loc = after
            .as_ref()
            .map(|a| localize(&pert, a, &noise, &QualChannels::default(), &lopts));
        let gap = before_after(
            &pert,
            &sim,
            after.as_ref(),
            &loc,
            after_loc.as_ref().map(|l| l.residual_bands.as_slice()),
        );
        let report = FlightReport {
            name: data.name.clone(),
            file: path.display().to_string(),
            condition: data.condition.into(),
            sample_rate_hz: data.sample_rate_hz,
            n_samples: data.n_samples(),
            model: chosen,
            load_notes: data.load_notes.clone(),
            replay_notes: replay.notes.clone(),
            verdict,
            ranking,
            diagnosis_notes,
            gap,
            localization: loc,
        };
        results.push(FlightResult {
            flight: data,
            perturbation: pert,
            sim,
            after,
            report,
        });
    }
    times.total_s = t_all.elapsed().as_secs_f64();
    let rep = GapReport::new(results.iter().map(|r| r.report.clone()).collect(), times);
    Ok((rep, results))
}

/// `xflex gap ...`: returns the process exit code (0 ok).
pub fn gap_command(args: &GapArgs) -> anyhow::Result<i32> {
    match &args.command {
        Some(GapSubcommand::Bench(b)) => return bench_command(b),
        Some(GapSubcommand::Convert(c)) => return convert_command(c),
        Some(GapSubcommand::Example(e)) => return example_command(e),
        None => {}
    }
    let (rep, results) = analyze(args)?;
    if let Some(p) = &args.json {
        std::fs::write(p, rep.to_json()).with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(d) = &args.report {
        let flights: Vec<FlightData> = results.iter().map(|r| r.perturbation.clone()).collect();
        let base: Vec<DMatrix<f64>> = results.iter().map(|r| r.sim.clone()).collect();
        let after: Vec<Option<DMatrix<f64>>> = results.iter().map(|r| r.after.clone()).collect();
        write_report_dir(
            d,
            &rep,
            &flights,
            &base,
            &after,
            &LocalizeOptions::default(),
        )
        .with_context(|| format!("writing the report into {}", d.display()))?;
    }
    print!("{}", summary_text(&rep));
    Ok(0)
}

/// A short text summary for stdout.
pub fn summary_text(rep: &GapReport) -> String {
    let mut s = String::new();
    for f in &rep.flights {
        s += &format!(
            "{}: {:.1} KEAS, {:.0} m, fuel {:.2}; {} samples at {} Hz\n",
            f.name,
            f.condition.keas,
            f.condition.altitude_m,
            f.condition.fuel,
            f.n_samples,
            f.sample_rate_hz
        );
        if f.verdict.is_empty() {
            s += "  verdict: no significant unmodelled effect found (or no diagnosis)\n";
        }
        for v in &f.verdict {
            s += &format!("  verdict: {} on {} {}\n", v.effect, v.target, v.params);
        }
        if let Some(w) = &f.localization.worst {
            s += &format!(
                "  largest gap: {} in {:.2}-{:.2} Hz ({})\n",
                w.output, w.band_hz.0, w.band_hz.1, w.reason
            );
        }
        let mut ch: Vec<_> = f
            .localization
            .channels
            .iter()
            .filter(|c| c.nrmse.is_finite())
            .collect();
        ch.sort_by(|a, b| (b.nrmse - b.floor_nrmse).total_cmp(&(a.nrmse - a.floor_nrmse)));
        for c in ch.iter().take(5) {
            s += &format!(
                "  {:<12} NRMSE {:.3} (floor {:.3}), fit {:.1} %, TIC {:.3}\n",
                c.output, c.nrmse, c.floor_nrmse, c.fit_percent, c.theil
            );
        }
    }
    s += &format!("run time {:.2} s\n", rep.run_time_s.total_s);
    s
}

/// `xflex gap convert`: a flight in any supported format to CSV + sidecar.
pub fn convert_command(args: &ConvertArgs) -> anyhow::Result<i32> {
    let v =
        crate::config::vehicle::load_vehicle(&crate::analysis::model_cli::default_vehicle_path())?;
    let data = load_flight(
        &args.input,
        &vehicle_channels(&v),
        &LoadOptions {
            rate_hz: args.rate,
            max_gap_s: None,
        },
    )?;
    write_csv(&data, &args.output).with_context(|| format!("writing {}", args.output.display()))?;
    for n in &data.load_notes {
        eprintln!("note: {n}");
    }
    println!(
        "wrote {} and {} ({} samples at {} Hz)",
        args.output.display(),
        super::data::sidecar_path(&args.output).display(),
        data.n_samples(),
        data.sample_rate_hz
    );
    Ok(0)
}

/// `xflex gap example`: flies [`crate::gap::replay::ExampleProgram::default`] on the default
/// flexible vehicle ([`crate::gap::replay::fly_example`]) and writes it (the repository's
/// config/gap/example_flight.{csv,toml} is this command's output with the defaults).
pub fn example_command(args: &ExampleArgs) -> anyhow::Result<i32> {
    use crate::gap::replay::{fly_example, ExampleProgram};
    let v =
        crate::config::vehicle::load_vehicle(&crate::analysis::model_cli::default_vehicle_path())?;
    let prog = ExampleProgram {
        seed: args.seed,
        ..ExampleProgram::default()
    };
    let data = fly_example(&v, &prog)?;
    write_csv(&data, &args.output).with_context(|| format!("writing {}", args.output.display()))?;
    println!(
        "wrote {} and {} ({} samples at {} Hz, {} s at {} KEAS)",
        args.output.display(),
        super::data::sidecar_path(&args.output).display(),
        data.n_samples(),
        data.sample_rate_hz,
        prog.duration_s,
        prog.condition.keas
    );
    Ok(0)
}

/// Convenience for tests: the pipeline on one file with default options.
pub fn analyze_file(
    path: &Path,
    model: ModelArg,
) -> anyhow::Result<(GapReport, Vec<FlightResult>)> {
    analyze(&GapArgs {
        command: None,
        flights: vec![path.to_path_buf()],
        model,
        json: None,
        report: None,
        rate: None,
        max_gap_s: None,
        trim: TrimArg::Model,
        no_diagnose: true,
    })
}
