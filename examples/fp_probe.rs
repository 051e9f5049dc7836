// Temporary probe: Sim-replay freeplay difference vs the fast simulator's prediction.
use xflex::gap::data::{load_flight, LoadOptions};
use xflex::gap::effects::{Effect, EffectKind, ModalModel};
use xflex::gap::replay::{fast_outputs, replay_piloted, vehicle_base_effects, TrimReference};
fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).unwrap();
    let target = std::env::args().nth(2).unwrap();
    let width: f64 = std::env::args().nth(3).unwrap().parse()?;
    let (veh, ae) = xflex::analysis::model_cli::load_default()?;
    let chans = xflex::gap::cli::vehicle_channels(&veh);
    let data = load_flight(std::path::Path::new(&path), &chans, &LoadOptions::default())?;
    let c = data.condition;
    let ss = xflex::model::ndof::build_ndof(&veh, &ae, c.keas, c.altitude_m, c.fuel)?.to_state_space()?;
    let trim = TrimReference::from_model(&veh, &data)?;
    let pert = trim.perturbation_flight(&data);
    let nom = replay_piloted(&veh, &data)?;
    let mut v2 = veh.clone();
    for a in v2.actuators.iter_mut() { if a.name == target { a.freeplay_width = width; } }
    let fp = replay_piloted(&v2, &data)?;
    let rn = trim.output_perturbation(&data, &nom.outputs);
    let rf = trim.output_perturbation(&data, &fp.outputs);
    let modal = ModalModel::new(&ss, data.dt_s())?;
    let base = vehicle_base_effects(&veh, &data);
    let mut with = base.clone();
    with.retain(|e| !(e.kind == EffectKind::Freeplay && e.target == target));
    with.push(Effect::new(EffectKind::Freeplay, &target, vec![width]));
    let f0 = fast_outputs(&modal, &base, &pert)?;
    let f1 = fast_outputs(&modal, &with, &pert)?;
    for name in ["q", "Nz", "theta", "p", "Nx"] {
        let j = data.output_index(name).unwrap();
        let (mut ss_r, mut ss_e, mut ss_t) = (0.0, 0.0, 0.0);
        for k in 0..data.n_samples() {
            let r = rf[(k, j)] - rn[(k, j)];
            let d = f1[(k, j)] - f0[(k, j)];
            let t = pert.outputs[(k, j)] - rn[(k, j)];
            if r.is_finite() && d.is_finite() && t.is_finite() { ss_r += r * r; ss_e += (r - d) * (r - d); ss_t += (t-r)*(t-r); }
        }
        println!("{name}: |sim diff| {:.3e}  |sim diff - fast diff| / |sim diff| {:.3}  |flight - fp replay| {:.3e}", ss_r.sqrt(), (ss_e / ss_r).sqrt(), ss_t.sqrt());
    }
    {
        let j = data.output_index("q").unwrap();
        let jc = data.input_index(&target).unwrap();
        let mut o = String::new();
        for k in 0..data.n_samples() {
            o += &format!("{:.3},{:.6e},{:.6e},{:.6e}\n", k as f64 * data.dt_s(), pert.inputs[(k, jc)], rf[(k, j)] - rn[(k, j)], f1[(k, j)] - f0[(k, j)]);
        }
        std::fs::write("/tmp/uf/probe.csv", o)?;
    }
    // Forcing-model check: the linear actuator's states fed as forcing vs the command.
    let j = modal.input_names.iter().position(|n| *n == target).unwrap();
    let col: Vec<f64> = (0..pert.n_samples()).map(|k| pert.inputs[(k, data.input_index(&target).unwrap())]).collect();
    let c = xflex::gap::effects::actuator_coefficients_of(&ss, &target).unwrap();
    // Zero-width actuator vs a "null" actuator held at rest gives the linear states: use delta
    // against an actuator with huge freeplay (surface never moves) -> -linear position only.
    let d = xflex::gap::effects::actuator_nonlinearity_delta(c, &col, data.dt_s(), f64::INFINITY, 1e3);
    let fm = modal.forcing_model().unwrap();
    let nf = fm.input_names.len();
    let mut w = nalgebra::DMatrix::zeros(col.len(), nf);
    let c0 = fm.input_names.iter().position(|n| *n == format!("{target}.pos")).unwrap();
    for k in 0..col.len() { w[(k, c0)] = -d[0][k]; }
    let yf = fm.simulate_linear(&w);
    let yc = modal.simulate_input(j, &col);
    for name in ["q", "Nz", "theta"] {
        let i = modal.output_names.iter().position(|n| n == name).unwrap();
        let (mut a, mut e) = (0.0, 0.0);
        for k in 0..col.len() { a += yc[(k,i)]*yc[(k,i)]; e += (yc[(k,i)]-yf[(k,i)]).powi(2); }
        println!("pos-only forcing vs command {name}: rel err {:.3}", (e/a).sqrt());
    }
    Ok(())
}
