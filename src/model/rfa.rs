//! Roger rational-function approximation (RFA) of tabulated generalized aerodynamic forces.
//!
//! `Q(p) ~ A0 + A1 p + A2 p^2 + sum_j A_{j+2} p / (p + beta_j)`, `p = s b_ref / V` (reduced Laplace
//! variable on the reference semichord), fitted on `p = ik` (Roger, AGARD CP-228, 1977).
//!
//! * `A0 = Re Q(0)` exactly (the table must start at `k = 0`), so statics (divergence, trim) are
//!   unchanged by the fit.
//! * The other coefficients are one real linear least-squares problem per matrix element, all with
//!   the same design matrix (solved once by SVD), rows weighted by [`fit_weight`] (roughly
//!   relative residuals, so the low-k range of body-freedom flutter is fitted as well as the
//!   high-k range).
//! * Lag roots ([`LagRule`]): either the rule `beta_j = 1.7 k_max (j / (n_lags + 1))^2`, the
//!   Karpel/ZAERO suggestion quoted in DLR Loads Kernel `build_aero_functions.rfa` (research note
//!   §4.3; `k_max` = largest tabulated k), or (the default used for the benchmarks) a grid search
//!   over geometric families `beta_j = beta_1 r^(j-1)` (`beta_1` from `0.005 k_max` to `0.5 k_max`
//!   in 40 log steps, `r` in {1.5, 2, ..., 8}) minimising the largest element fit error. On
//!   Theodorsen strip GAFs the rule leaves ~1.6 % error (its smallest root is too large for the
//!   logarithmic low-k behaviour of C(k)); the grid search brings it to ~0.3 %.
//! * The fit error per element is reported as the RMS over the k grid of the weighted residual
//!   `w(k) |Q_fit - Q|`, normalised by the element's largest `w(k) |Q|` on the grid (the quantity
//!   the fit minimises; `w` = [`fit_weight`]).
//!
//! The seed's state-space form `D (I p - R)^-1 E p` is given by [`RogerRfa::minimum_state_form`]
//! with `R = blkdiag(-beta_j I)`, `E = [I; I; ...]`, `D = [A3 A4 ...]`.

use crate::model::strip::GafTable;
use nalgebra::DMatrix;
use num_complex::Complex64;

/// A fitted Roger RFA.
#[derive(Debug, Clone)]
pub struct RogerRfa {
    /// Stiffness-like term, equal to `Re Q(0)`.
    pub a0: DMatrix<f64>,
    /// Damping-like term.
    pub a1: DMatrix<f64>,
    /// Apparent-mass term.
    pub a2: DMatrix<f64>,
    /// Lag terms `A_{j+2}`, one per lag root.
    pub lag_terms: Vec<DMatrix<f64>>,
    /// Lag roots `beta_j` (reduced, on `b_ref_m`).
    pub betas: Vec<f64>,
    /// Reference semichord (m).
    pub b_ref_m: f64,
    /// Normalised RMS fit error per element (see module doc).
    pub fit_error: DMatrix<f64>,
}

/// RFA fitting errors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RfaError {
    /// The table does not start at k = 0, or has too few points.
    #[error(
        "RFA needs a GAF table starting at k = 0 with at least {needed} points above 0; {reason}"
    )]
    BadTable {
        /// Minimum number of k > 0 points.
        needed: usize,
        /// Detail.
        reason: String,
    },
    /// The least-squares solve failed.
    #[error("RFA least-squares solve failed")]
    Solve,
}

/// Floor `k_w` of the least-squares row weight [`fit_weight`].
pub const FIT_WEIGHT_K0: f64 = 0.1;

/// Least-squares weight of the rows at reduced frequency `k`: `1 / (k_w + k + k^2)`, the inverse
/// of the typical growth of a GAF element (constant stiffness part, `k` damping, `k^2` apparent
/// mass), so residuals count roughly relative at every `k` instead of being dominated by the
/// large high-`k` apparent-mass values. Low-`k` accuracy decides body-freedom flutter (a
/// short-period coupling at `k ~ 0.03-0.05`): unweighted, the vehicle's RFA put the free-free
/// flutter speed 1.3 % away from exact-aero p-k; weighted, 0.1 %. `k_w` = [`FIT_WEIGHT_K0`] caps
/// the low-`k` weight at 10 (10x the weight near `k = 0.6`, 20x that at `k = 1`).
pub fn fit_weight(k: f64) -> f64 {
    1.0 / (FIT_WEIGHT_K0 + k + k * k)
}

/// Lag roots by `beta_j = 1.7 k_max (j/(n+1))^2`, j = 1..n.
pub fn lag_roots(k_max: f64, n_lags: usize) -> Vec<f64> {
    (1..=n_lags)
        .map(|j| 1.7 * k_max * (j as f64 / (n_lags + 1) as f64).powi(2))
        .collect()
}

/// How the lag roots are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LagRule {
    /// `beta_j = 1.7 k_max (j/(n+1))^2` (Karpel/ZAERO rule).
    Karpel,
    /// Grid search over geometric families minimising the largest element fit error.
    GridOptimised,
}

/// Fits a Roger RFA with `n_lags` lag roots chosen by `rule`.
pub fn fit_roger(table: &GafTable, n_lags: usize, rule: LagRule) -> Result<RogerRfa, RfaError> {
    let k_max = table.ks.iter().cloned().fold(0.0, f64::max);
    match rule {
        LagRule::Karpel => fit_roger_with_roots(table, &lag_roots(k_max, n_lags)),
        LagRule::GridOptimised => {
            // Screen every family by its largest element error computed from the least-squares
            // projection alone (no coefficient unpacking, no complex evaluation: ~100x cheaper
            // than a full fit), then fit the winner once. The criterion is the one a full fit
            // reports (`max_fit_error`), so the same roots win up to round-off ties.
            let screen = FitScreen::new(table, n_lags)?;
            let mut best: Option<(f64, Vec<f64>)> = None;
            for ib in 0..40 {
                let b1 = 0.005 * k_max * (100.0f64).powf(ib as f64 / 39.0);
                for ir in 0..14 {
                    let r = 1.5 + 0.5 * ir as f64;
                    let betas: Vec<f64> = (0..n_lags).map(|j| b1 * r.powi(j as i32)).collect();
                    let e = screen.max_fit_error(&betas);
                    if best.as_ref().is_none_or(|(b, _)| e < *b) {
                        best = Some((e, betas));
                    }
                }
            }
            let (_, betas) = best.ok_or(RfaError::Solve)?;
            fit_roger_with_roots(table, &betas)
        }
    }
}

/// Singular values below this are dropped by the least-squares solve (pseudo-inverse).
const LSQ_SV_TOL: f64 = 1e-13;

/// Weighted design matrix of the Roger fit for `betas` on the positive `ks`: rows (Re, Im) per
/// k, columns A1, A2, lags.
fn design_matrix(ks_pos: &[f64], betas: &[f64]) -> DMatrix<f64> {
    let nu = 2 + betas.len();
    let mut x = DMatrix::<f64>::zeros(2 * ks_pos.len(), nu);
    for (r, &k) in ks_pos.iter().enumerate() {
        x[(2 * r, 1)] = -k * k;
        x[(2 * r + 1, 0)] = k;
        for (j, &b) in betas.iter().enumerate() {
            let d = k * k + b * b;
            x[(2 * r, 2 + j)] = k * k / d;
            x[(2 * r + 1, 2 + j)] = k * b / d;
        }
        let w = fit_weight(k);
        for c in 0..nu {
            x[(2 * r, c)] *= w;
            x[(2 * r + 1, c)] *= w;
        }
    }
    x
}

/// The lag-root-independent part of the fit-error computation, for screening many root sets:
/// the weighted right-hand sides of the non-zero elements, their squared norms, the `k = 0`
/// residual (`A0 = Re Q(0)` leaves `Im Q(0)`) and each element's peak `w(k) |Q|`.
struct FitScreen {
    ks_pos: Vec<f64>,
    n_k: usize,
    /// Weighted right-hand sides, one column per element with a non-zero peak.
    y: DMatrix<f64>,
    /// `|y_e|^2 + (w(0) Im Q_e(0))^2` per kept element.
    ss_total: Vec<f64>,
    /// Peak `w(k) |Q_e|` per kept element.
    peak: Vec<f64>,
}

impl FitScreen {
    fn new(table: &GafTable, n_lags: usize) -> Result<Self, RfaError> {
        let pos: Vec<usize> = (0..table.ks.len()).filter(|&i| table.ks[i] > 0.0).collect();
        let nu = 2 + n_lags;
        if table.ks.first() != Some(&0.0) || table.q.len() != table.ks.len() || 2 * pos.len() < nu {
            return Err(RfaError::BadTable {
                needed: nu.div_ceil(2),
                reason: format!("got ks = {:?}", table.ks),
            });
        }
        let n = table.q[0].nrows();
        let mut elems = Vec::new();
        let mut peak = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let pk = table
                    .q
                    .iter()
                    .zip(&table.ks)
                    .map(|(q, &k)| fit_weight(k) * q[(i, j)].norm())
                    .fold(0.0, f64::max);
                if pk > 0.0 {
                    elems.push((i, j));
                    peak.push(pk);
                }
            }
        }
        let mut y = DMatrix::<f64>::zeros(2 * pos.len(), elems.len());
        let mut ss_total = vec![0.0; elems.len()];
        let w0 = fit_weight(0.0);
        for (e, &(i, j)) in elems.iter().enumerate() {
            let a0 = table.q[0][(i, j)].re;
            for (r, &ik) in pos.iter().enumerate() {
                let qv = table.q[ik][(i, j)];
                let w = fit_weight(table.ks[ik]);
                y[(2 * r, e)] = w * (qv.re - a0);
                y[(2 * r + 1, e)] = w * qv.im;
            }
            ss_total[e] = y.column(e).norm_squared() + (w0 * table.q[0][(i, j)].im).powi(2);
        }
        Ok(Self {
            ks_pos: pos.iter().map(|&i| table.ks[i]).collect(),
            n_k: table.ks.len(),
            y,
            ss_total,
            peak,
        })
    }

    /// Largest normalised element fit error of the Roger fit with roots `betas`: the residual of
    /// the weighted least squares is `|y_e|^2 - |U^T y_e|^2` (U: left singular vectors kept by the
    /// solve), the same quantity [`RogerRfa::fit_error`] measures by evaluating the fit.
    fn max_fit_error(&self, betas: &[f64]) -> f64 {
        let x = design_matrix(&self.ks_pos, betas);
        let svd = x.svd(true, false);
        let u = svd.u.expect("svd computed with u");
        let keep: Vec<usize> = (0..svd.singular_values.len())
            .filter(|&c| svd.singular_values[c] > LSQ_SV_TOL)
            .collect();
        let nr = self.y.nrows();
        let nk = keep.len();
        // U^T row by row (ut[r * nk + c] = U[r, keep[c]]) so one pass over an element's rows feeds
        // all `nk` dot products as independent accumulation chains; nalgebra's dynamic product
        // goes through gemv column by column and costs several times more here.
        let mut ut = vec![0.0; nr * nk];
        for (c, &kc) in keep.iter().enumerate() {
            for r in 0..nr {
                ut[r * nk + c] = u[(r, kc)];
            }
        }
        let mut acc = vec![0.0; nk];
        let mut worst: f64 = 0.0;
        for (e, y_e) in self.y.as_slice().chunks_exact(nr).enumerate() {
            acc.iter_mut().for_each(|a| *a = 0.0);
            for (yr, ur) in y_e.iter().zip(ut.chunks_exact(nk)) {
                for (a, u) in acc.iter_mut().zip(ur) {
                    *a += u * yr;
                }
            }
            let proj: f64 = acc.iter().map(|d| d * d).sum();
            let ss = (self.ss_total[e] - proj).max(0.0);
            worst = worst.max((ss / self.n_k as f64).sqrt() / self.peak[e]);
        }
        worst
    }
}

/// Fits a Roger RFA with given lag roots.
pub fn fit_roger_with_roots(table: &GafTable, betas: &[f64]) -> Result<RogerRfa, RfaError> {
    let nl = betas.len();
    let nu = 2 + nl; // unknowns A1, A2, A3..
    let pos: Vec<usize> = (0..table.ks.len()).filter(|&i| table.ks[i] > 0.0).collect();
    if table.ks.first() != Some(&0.0) || table.q.len() != table.ks.len() || 2 * pos.len() < nu {
        return Err(RfaError::BadTable {
            needed: nu.div_ceil(2),
            reason: format!("got ks = {:?}", table.ks),
        });
    }
    let n = table.q[0].nrows();
    let a0 = table.q[0].map(|z| z.re);
    // Design matrix: rows (Re, Im) per positive k; columns A1, A2, lags.
    let nr = 2 * pos.len();
    let ks_pos: Vec<f64> = pos.iter().map(|&i| table.ks[i]).collect();
    let x = design_matrix(&ks_pos, betas);
    let wt = fit_weight;
    // Right-hand sides: one column per element (i, j), index i + n*j.
    let mut y = DMatrix::<f64>::zeros(nr, n * n);
    for (r, &ik) in pos.iter().enumerate() {
        for j in 0..n {
            for i in 0..n {
                let qv = table.q[ik][(i, j)];
                let w = wt(table.ks[ik]);
                y[(2 * r, i + n * j)] = w * (qv.re - a0[(i, j)]);
                y[(2 * r + 1, i + n * j)] = w * qv.im;
            }
        }
    }
    let svd = x.clone().svd(true, true);
    let coef = svd.solve(&y, LSQ_SV_TOL).map_err(|_| RfaError::Solve)?;
    let unpack = |u: usize| DMatrix::from_fn(n, n, |i, j| coef[(u, i + n * j)]);
    let mut rfa = RogerRfa {
        a0,
        a1: unpack(0),
        a2: unpack(1),
        lag_terms: (0..nl).map(|l| unpack(2 + l)).collect(),
        betas: betas.to_vec(),
        b_ref_m: table.b_ref_m,
        fit_error: DMatrix::zeros(n, n),
    };
    // Fit error per element.
    let fits: Vec<DMatrix<Complex64>> = table
        .ks
        .iter()
        .map(|&k| rfa.eval(Complex64::new(0.0, k)))
        .collect();
    for j in 0..n {
        for i in 0..n {
            let peak = table
                .q
                .iter()
                .zip(&table.ks)
                .map(|(q, &k)| fit_weight(k) * q[(i, j)].norm())
                .fold(0.0, f64::max);
            let ss: f64 = table
                .q
                .iter()
                .zip(&fits)
                .zip(&table.ks)
                .map(|((q, f), &k)| (fit_weight(k) * (q[(i, j)] - f[(i, j)]).norm()).powi(2))
                .sum();
            let rms = (ss / table.ks.len() as f64).sqrt();
            rfa.fit_error[(i, j)] = if peak > 0.0 { rms / peak } else { 0.0 };
        }
    }
    Ok(rfa)
}

impl RogerRfa {
    /// Evaluates the approximation at a reduced Laplace variable `p`.
    pub fn eval(&self, p: Complex64) -> DMatrix<Complex64> {
        let c = |m: &DMatrix<f64>| m.map(|v| Complex64::new(v, 0.0));
        let mut q = c(&self.a0) + c(&self.a1) * p + c(&self.a2) * (p * p);
        for (a, &b) in self.lag_terms.iter().zip(&self.betas) {
            q += c(a) * (p / (p + b));
        }
        q
    }

    /// The RFA of the sub-table of rows and columns `idx` (same lag roots; the Roger fit is
    /// element-wise, so the sub-block of a fit is the fit of the sub-block).
    pub fn select(&self, idx: &[usize]) -> RogerRfa {
        let sub =
            |m: &DMatrix<f64>| DMatrix::from_fn(idx.len(), idx.len(), |i, j| m[(idx[i], idx[j])]);
        RogerRfa {
            a0: sub(&self.a0),
            a1: sub(&self.a1),
            a2: sub(&self.a2),
            lag_terms: self.lag_terms.iter().map(sub).collect(),
            betas: self.betas.clone(),
            b_ref_m: self.b_ref_m,
            fit_error: sub(&self.fit_error),
        }
    }

    /// Largest normalised element fit error.
    pub fn max_fit_error(&self) -> f64 {
        self.fit_error.max()
    }

    /// The seed's form: `(D, R, E)` with `Q(p) = A0 + A1 p + A2 p^2 + D (I p - R)^-1 E p`,
    /// `R = blkdiag(-beta_j I_n)`, `E = [I_n; I_n; ...]`, `D = [A3 A4 ...]`.
    pub fn minimum_state_form(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let n = self.a0.nrows();
        let nl = self.betas.len();
        let mut d = DMatrix::zeros(n, n * nl);
        let mut r = DMatrix::zeros(n * nl, n * nl);
        let mut e = DMatrix::zeros(n * nl, n);
        for (l, (a, &b)) in self.lag_terms.iter().zip(&self.betas).enumerate() {
            d.view_mut((0, l * n), (n, n)).copy_from(a);
            for i in 0..n {
                r[(l * n + i, l * n + i)] = -b;
                e[(l * n + i, i)] = 1.0;
            }
        }
        (d, r, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::strip::{AeroTheory, Strip, StripAero, StripColumn};

    fn table() -> GafTable {
        let aero = StripAero {
            strips: (0..5)
                .map(|i| Strip {
                    span_pos_m: i as f64,
                    width_m: 1.0,
                    semichord_m: 0.5 - 0.05 * i as f64,
                    ea_aft_of_midchord: -0.2,
                    flap_hinge_aft_of_midchord: None,
                })
                .collect(),
            b_ref_m: 0.5,
            theory: AeroTheory::Theodorsen,
        };
        let cols = vec![
            StripColumn {
                name: "b".into(),
                heave_up_m: (0..5).map(|i| (i * i) as f64 * 0.1).collect(),
                pitch_rad: vec![0.0; 5],
                flap_rad: Vec::new(),
            },
            StripColumn {
                name: "t".into(),
                heave_up_m: vec![0.0; 5],
                pitch_rad: (0..5).map(|i| i as f64 * 0.2).collect(),
                flap_rad: Vec::new(),
            },
        ];
        let ks: Vec<f64> = [
            0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 1.5,
        ]
        .to_vec();
        aero.gaf_table(&cols, &ks)
    }

    /// Exact at k = 0 by construction (A0 = Q(0)), for both lag rules. With grid-optimised roots
    /// the fit of Theodorsen strip GAFs with 3 lags is within 0.5 % normalised RMS (R. T. Jones
    /// fits C(k) itself to ~1 % with 2 fixed lags; 3 fitted lags do better); the Karpel rule is
    /// within 2 % and never better than the optimised set (the optimum searched includes nearby
    /// families).
    #[test]
    fn fit_is_exact_at_zero_and_small_on_grid() {
        let t = table();
        let opt = fit_roger(&t, 3, LagRule::GridOptimised).unwrap();
        let rule = fit_roger(&t, 3, LagRule::Karpel).unwrap();
        for rfa in [&opt, &rule] {
            let q0 = rfa.eval(Complex64::new(0.0, 0.0));
            assert!((q0 - &t.q[0]).norm() < 1e-12 * t.q[0].norm());
        }
        assert!(
            opt.max_fit_error() < 0.005,
            "optimised max fit error {}",
            opt.max_fit_error()
        );
        assert!(
            rule.max_fit_error() < 0.02,
            "rule max fit error {}",
            rule.max_fit_error()
        );
        assert!(opt.max_fit_error() <= rule.max_fit_error());
    }

    /// The weighted fit is accurate at low reduced frequency, where body-freedom flutter lives:
    /// at every tabulated `0 < k <= 0.1` each element above 5 % of the matrix's largest is within
    /// 1 % of the table relative to its own magnitude at that k (R. T. Jones' fit of C(k) itself is
    /// ~1 %). The unweighted fit misses this (1.9 %), the weighted one meets it (0.75 %).
    #[test]
    fn fit_is_relatively_accurate_at_low_k() {
        let t = table();
        let opt = fit_roger(&t, 3, LagRule::GridOptimised).unwrap();
        let mut worst: f64 = 0.0;
        for (q, &k) in t.q.iter().zip(&t.ks) {
            if k == 0.0 || k > 0.1 {
                continue;
            }
            let f = opt.eval(Complex64::new(0.0, k));
            let scale = q.iter().map(|z| z.norm()).fold(0.0, f64::max);
            for (a, b) in q.iter().zip(f.iter()) {
                if a.norm() > 0.05 * scale {
                    worst = worst.max((a - b).norm() / a.norm());
                }
            }
        }
        assert!(worst < 0.01, "worst low-k relative error {worst}");
    }

    /// The lag-root screen measures what a full fit reports: for several root sets its largest
    /// element error equals `fit_roger_with_roots(..).max_fit_error()` to round-off (the same
    /// least-squares residual computed by projection instead of by evaluating the fit), and the
    /// grid search picks exactly the roots the exhaustive search over full fits picks.
    #[test]
    fn lag_screen_matches_full_fits() {
        let t = table();
        let screen = FitScreen::new(&t, 3).unwrap();
        for betas in [[0.01, 0.05, 0.2], [0.1, 0.3, 0.9], [0.02, 0.16, 1.28]] {
            let full = fit_roger_with_roots(&t, &betas).unwrap().max_fit_error();
            let fast = screen.max_fit_error(&betas);
            // Round-off of |y|^2 - |U^T y|^2 relative to |y|^2 ~ 1e-16, error^2 ~ 1e-6 of it.
            assert!(
                (fast - full).abs() < 1e-6 * full,
                "{betas:?}: {fast} vs {full}"
            );
        }
        let k_max = 1.5;
        let mut best: Option<RogerRfa> = None;
        for ib in 0..40 {
            let b1 = 0.005 * k_max * (100.0f64).powf(ib as f64 / 39.0);
            for ir in 0..14 {
                let r = 1.5 + 0.5 * ir as f64;
                let betas: Vec<f64> = (0..3i32).map(|j| b1 * r.powi(j)).collect();
                let fit = fit_roger_with_roots(&t, &betas).unwrap();
                if best
                    .as_ref()
                    .is_none_or(|b| fit.max_fit_error() < b.max_fit_error())
                {
                    best = Some(fit);
                }
            }
        }
        let exhaustive = best.unwrap();
        let fast = fit_roger(&t, 3, LagRule::GridOptimised).unwrap();
        assert_eq!(fast.betas, exhaustive.betas);
        assert_eq!(fast.a1, exhaustive.a1);
    }

    /// The minimum-state form reproduces the lag sum exactly (algebraic identity).
    #[test]
    fn minimum_state_form_matches_eval() {
        let t = table();
        let rfa = fit_roger(&t, 3, LagRule::Karpel).unwrap();
        let (d, r, e) = rfa.minimum_state_form();
        let p = Complex64::new(0.1, 0.6);
        let n = rfa.a0.nrows();
        let c = |m: &DMatrix<f64>| m.map(|v| Complex64::new(v, 0.0));
        let ipr = DMatrix::<Complex64>::identity(r.nrows(), r.ncols()) * p - c(&r);
        let lag = c(&d) * ipr.try_inverse().unwrap() * c(&e) * p;
        let q = c(&rfa.a0) + c(&rfa.a1) * p + c(&rfa.a2) * p * p + lag;
        assert!((q - rfa.eval(p)).norm() < 1e-12 * (n as f64));
    }
}
