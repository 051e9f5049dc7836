//! Refining a verdict's actuator effects on the piloted Sim itself.
//!
//! A diagnosis against the piloted replay ([`super::replay::rereference_to_piloted`]) selects
//! effects by their signatures in the linear fast simulator. For the effects the Sim's own
//! actuator model carries (delay, rate limit, freeplay, bandwidth, effectiveness:
//! [`super::replay::sim_carries`]) that signature is an approximation of what the nonlinear
//! aircraft does with them: measured on an `xflex run` flight with 0.55 deg of freeplay on WF4L,
//! the fast simulator's change of q missed 58 % of the Sim's (the freeplay's steady offset turns
//! the aircraft, and the later manoeuvres fly from another state), so the right effect was named
//! but the held-out shrink stopped at 0.62, and on a neighbouring surface with a proportional
//! command the wrong target could fit as well. Here each such verdict effect is refitted with the
//! Sim flying it ([`super::replay::replay_piloted_with`]): a grid of 7 sizes around the fast
//! estimate (0.55x to 1.8x of its departure from "no effect") on its own target and, for the
//! nonlinear kinds, on the two runner-up targets of the same kind in its selection step, then a
//! parabolic step on the best three; the training cost decides, the held-out figures are then
//! recomputed with the Sim's prediction ([`super::diagnose::regap`]).

use nalgebra::DMatrix;

use super::diagnose::{
    heldout_cost, regap, training_cost, with_effect, DiagnoseOptions, Diagnosis,
};
use super::effects::{Effect, EffectKind, ModalModel};
use super::replay::{fast_outputs, replay_piloted_with, sim_carries, TrimReference};
use super::FlightData;
use crate::config::vehicle::VehicleConfig;

/// What a refinement needs: the flight, its trim and the diagnosis' inputs.
pub struct PilotedRefinement<'a> {
    /// The vehicle the piloted replay flies.
    pub vehicle: &'a VehicleConfig,
    /// The flight (absolute values).
    pub flight: &'a FlightData,
    /// The trim the perturbations are about.
    pub trim: &'a TrimReference,
    /// The flight as perturbations about `trim`.
    pub pert: &'a FlightData,
    /// The nominal piloted replay as perturbations (flight column order).
    pub piloted_pert: &'a DMatrix<f64>,
    /// The diagnosis' fast simulator.
    pub modal: &'a ModalModel,
    /// The re-referenced flight the diagnosis ran on.
    pub data: &'a FlightData,
    /// Noise RMS per output column of `data`.
    pub noise_rms: &'a [f64],
    /// The diagnosis' options (with the base effects).
    pub opts: &'a DiagnoseOptions,
}

/// Size factors of the grid (applied to the departure from "no effect").
const GRID: [f64; 7] = [0.55, 0.7, 0.85, 1.0, 1.2, 1.45, 1.8];

fn scaled(e: &Effect, f: f64) -> Effect {
    let x = e.main_param();
    let v = match e.kind {
        EffectKind::ControlEffectiveness => 1.0 + (x - 1.0) * f,
        _ => x * f,
    };
    Effect::new(e.kind, &e.target, vec![v])
}

impl PilotedRefinement<'_> {
    /// The model's prediction with the Sim flying `act` and the fast simulator adding the rest
    /// of `verdict`: in the re-referenced frame (simulator output order), and as perturbation
    /// outputs of the flight (its column order, for the report's "after").
    fn predict(
        &self,
        act: &[Effect],
        verdict: &[Effect],
    ) -> anyhow::Result<(DMatrix<f64>, DMatrix<f64>)> {
        let rp = replay_piloted_with(self.vehicle, self.flight, act)?;
        let rp = self.trim.output_perturbation(self.flight, &rp.outputs);
        let base = &self.opts.base_effects;
        let fold = |list: &[Effect]| {
            list.iter()
                .fold(base.clone(), |acc, e| with_effect(&acc, e))
        };
        let fast_base = fast_outputs(self.modal, base, self.pert)?;
        let others: Vec<Effect> = verdict
            .iter()
            .filter(|e| !sim_carries(e.kind))
            .cloned()
            .collect();
        let other_delta = if others.is_empty() {
            None
        } else {
            let with = fast_outputs(self.modal, &fold(verdict), self.pert)?;
            let without = fast_outputs(self.modal, &fold(act), self.pert)?;
            Some(with - without)
        };
        let n = self.pert.n_samples();
        let p = self.modal.output_names.len();
        let after = match &other_delta {
            Some(d) => &rp + d,
            None => rp.clone(),
        };
        let mut y = DMatrix::from_element(n, p, f64::NAN);
        for (i, name) in self.modal.output_names.iter().enumerate() {
            let Some(c) = self.pert.output_index(name) else {
                continue;
            };
            for k in 0..n {
                let mut v = fast_base[(k, c)] + rp[(k, c)] - self.piloted_pert[(k, c)];
                if let Some(d) = &other_delta {
                    v += d[(k, c)];
                }
                y[(k, i)] = v;
            }
        }
        Ok((y, after))
    }

    fn cost(&self, act: &[Effect], verdict: &[Effect]) -> f64 {
        self.predict(act, verdict)
            .and_then(|(y, _)| training_cost(self.modal, self.data, self.noise_rms, self.opts, &y))
            .unwrap_or(f64::INFINITY)
    }

    /// When the fast selection named nothing although a significant gap remains, the first
    /// step's Sim-carried candidates that passed the coloured-residual test but closed too little
    /// of the gap in the fast simulator (up to three, by held-out BIC gain) are flown by the Sim
    /// and refitted ([`PilotedRefinement::refine`]); the best one by training cost is named if,
    /// flown by the Sim, it closes at least `min_step_close` of the held-out excess over the
    /// noise floor. On the piloted Sim a loss of effectiveness on one flap rolls the aircraft
    /// away (control law off), and the later manoeuvres fly from a state the linear fast
    /// simulator's prediction does not reach: measured, the fast candidate closed 14.8 % of the
    /// excess. Returns the refined "after" outputs when it names one.
    pub fn rescue(
        &self,
        diag: &mut Diagnosis,
        threads: usize,
    ) -> anyhow::Result<Option<DMatrix<f64>>> {
        if !diag.verdict.is_empty() || !diag.no_candidate_closes_it {
            return Ok(None);
        }
        let Some(step) = diag.steps.first() else {
            return Ok(None);
        };
        let level = self.opts.alpha / step.len().max(1) as f64;
        let mut cands: Vec<_> = step
            .iter()
            .filter(|c| sim_carries(c.effect) && c.p_value < level && c.score > 0.0)
            .collect();
        cands.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut best: Option<(Diagnosis, DMatrix<f64>, f64)> = None;
        for c in cands.into_iter().take(3) {
            let mut trial = diag.clone();
            trial.verdict = vec![Effect::new(c.effect, &c.target, c.params.clone())];
            trial.notes.clear();
            let Some(after) = self.refine(&mut trial, threads)? else {
                continue;
            };
            let act: Vec<Effect> = trial.verdict.clone();
            let (y, _) = self.predict(&act, &act)?;
            let j = training_cost(self.modal, self.data, self.noise_rms, self.opts, &y)?;
            if best.as_ref().is_none_or(|b| j < b.2) {
                best = Some((trial, after, j));
            }
        }
        let Some((trial, after, _)) = best else {
            return Ok(None);
        };
        // Held-out: the Sim-flown candidate must close enough of the excess.
        let base_y = fast_outputs_modal(self)?;
        let (j_base, n_ho) =
            heldout_cost(self.modal, self.data, self.noise_rms, self.opts, &base_y)?;
        let act = trial.verdict.clone();
        let (y, _) = self.predict(&act, &act)?;
        let (j_after, _) = heldout_cost(self.modal, self.data, self.noise_rms, self.opts, &y)?;
        let excess = (j_base - n_ho).max(0.0);
        let closes = if excess > 0.0 {
            (j_base - j_after) / excess
        } else {
            0.0
        };
        let e = &trial.verdict[0];
        if closes < self.opts.min_step_close {
            diag.notes.push(format!(
                "flown by the piloted Sim, the best Sim-carried candidate ({} on `{}`) closes \
                 {:.1} % of the held-out excess (< {:.0} %): still no candidate closes it",
                e.kind.name(),
                e.target,
                100.0 * closes,
                100.0 * self.opts.min_step_close
            ));
            return Ok(None);
        }
        let mut notes = std::mem::take(&mut diag.notes);
        notes.retain(|n| !n.starts_with("no candidate closes it"));
        notes.push(format!(
            "named after the piloted Sim flew it: {} on `{}` {:?} closes {:.1} % of the held-out \
             excess (the fast simulator's version closed less than {:.0} %)",
            e.kind.name(),
            e.target,
            e.params,
            100.0 * closes,
            100.0 * self.opts.min_step_close
        ));
        notes.extend(trial.notes.iter().cloned());
        *diag = trial;
        diag.notes = notes;
        Ok(Some(after))
    }

    /// Refits `diag`'s Sim-carried verdict effects on the piloted Sim (module doc) and recomputes
    /// its held-out figures (the notes say what changed); returns the model's perturbation
    /// outputs with the refined verdict (flight column order). `None`: no such effect in the
    /// verdict, `diag` left as it is.
    pub fn refine(
        &self,
        diag: &mut Diagnosis,
        threads: usize,
    ) -> anyhow::Result<Option<DMatrix<f64>>> {
        let mut notes = Vec::new();
        if !diag.verdict.iter().any(|e| sim_carries(e.kind)) {
            return Ok(None);
        }
        let mut verdict = diag.verdict.clone();
        for i in 0..verdict.len() {
            let e = verdict[i].clone();
            if !sim_carries(e.kind) {
                continue;
            }
            // Its own target, and for the nonlinear kinds the two runners-up of its selection
            // step (with the vehicle's mixer several surfaces move in proportion, and the fast
            // simulator's ranking among them is not reliable for these kinds).
            let mut starts = vec![e.clone()];
            if matches!(e.kind, EffectKind::Freeplay | EffectKind::RateLimit) {
                if let Some(step) = diag.steps.get(i) {
                    let mut others: Vec<_> = step
                        .iter()
                        .filter(|c| c.effect == e.kind && c.target != e.target)
                        .collect();
                    others.sort_by(|a, b| b.score.total_cmp(&a.score));
                    for c in others.into_iter().take(2) {
                        starts.push(Effect::new(c.effect, &c.target, c.params.clone()));
                    }
                }
            }
            let act_without: Vec<Effect> = verdict
                .iter()
                .enumerate()
                .filter(|(k, x)| *k != i && sim_carries(x.kind))
                .map(|(_, x)| x.clone())
                .collect();
            let trials: Vec<Effect> = starts
                .iter()
                .flat_map(|s| GRID.iter().map(move |&f| scaled(s, f)))
                .collect();
            let eval = |t: &Effect| -> f64 {
                let mut act = act_without.clone();
                act.push(t.clone());
                let mut v = verdict.clone();
                v[i] = t.clone();
                self.cost(&act, &v)
            };
            let costs = par_costs(&trials, threads, &eval);
            let (bi, &bc) = costs
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(b.1))
                .expect("trials");
            let mut best = (trials[bi].clone(), bc);
            // Parabolic step in log-size through each target's best grid point and its
            // neighbours (targets with proportional commands can be close: each is refined).
            for s_i in 0..starts.len() {
                let off = s_i * GRID.len();
                let (g, _) = costs[off..off + GRID.len()]
                    .iter()
                    .enumerate()
                    .min_by(|a, b| a.1.total_cmp(b.1))
                    .expect("grid");
                let bi = off + g;
                if g > 0 && g + 1 < GRID.len() {
                    let (c0, c1, c2) = (costs[bi - 1], costs[bi], costs[bi + 1]);
                    let (x0, x1, x2) = (GRID[g - 1].ln(), GRID[g].ln(), GRID[g + 1].ln());
                    let den = (x0 - x1) * (x0 - x2) * (x1 - x2);
                    let a = (x2 * (c1 - c0) + x1 * (c0 - c2) + x0 * (c2 - c1)) / den;
                    let b = (x2 * x2 * (c0 - c1) + x1 * x1 * (c2 - c0) + x0 * x0 * (c1 - c2)) / den;
                    if a > 0.0 {
                        let xv = (-b / (2.0 * a)).clamp(x0, x2);
                        let start = &starts[bi / GRID.len()];
                        let t = scaled(start, xv.exp());
                        let c = eval(&t);
                        if c < best.1 {
                            best = (t, c);
                        }
                    }
                }
            }
            let fast_cost = costs[GRID.iter().position(|&f| f == 1.0).expect("1.0 in grid")];
            notes.push(format!(
                "refined on the piloted Sim: {} on `{}` {:?} -> `{}` {:?} (training cost {:.1} \
                 with the fast estimate flown by the Sim, {:.1} refined)",
                e.kind.name(),
                e.target,
                e.params,
                best.0.target,
                best.0.params,
                fast_cost,
                best.1
            ));
            verdict[i] = best.0;
        }
        let act: Vec<Effect> = verdict
            .iter()
            .filter(|e| sim_carries(e.kind))
            .cloned()
            .collect();
        let (y, after) = self.predict(&act, &verdict)?;
        diag.model_effects = verdict
            .iter()
            .fold(self.opts.base_effects.clone(), |acc, e| {
                with_effect(&acc, e)
            });
        diag.verdict = verdict;
        regap(self.modal, self.data, self.noise_rms, self.opts, &y, diag)?;
        diag.notes.extend(notes);
        Ok(Some(after))
    }
}

/// The diagnosis' base run (the fast simulator with the base effects) in the re-referenced
/// frame, simulator output order: what reproduces the piloted replay there.
/// No Sim replay is needed for it: with no effect flown, the prediction is the fast base run.
fn fast_outputs_modal(r: &PilotedRefinement) -> anyhow::Result<DMatrix<f64>> {
    let fast_base = fast_outputs(r.modal, &r.opts.base_effects, r.pert)?;
    let n = r.pert.n_samples();
    let mut y = DMatrix::from_element(n, r.modal.output_names.len(), f64::NAN);
    for (i, name) in r.modal.output_names.iter().enumerate() {
        if let Some(c) = r.pert.output_index(name) {
            y.set_column(i, &fast_base.column(c));
        }
    }
    Ok(y)
}

/// `f` over `items` on up to `threads` threads, in order.
fn par_costs<T: Sync>(items: &[T], threads: usize, f: &(dyn Fn(&T) -> f64 + Sync)) -> Vec<f64> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out = std::sync::Mutex::new(vec![f64::INFINITY; items.len()]);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1).min(items.len()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                if i >= items.len() {
                    break;
                }
                let c = f(&items[i]);
                out.lock().expect("costs")[i] = c;
            });
        }
    });
    out.into_inner().expect("costs")
}
