//! Discrete-time signal-processing filters for the control law: second-order sections designed
//! in continuous time and mapped with the bilinear (Tustin) transform, pre-warped at the frequency
//! that matters (the corner of a low-pass, the centre of a notch), so that frequency lands exactly
//! where the design puts it despite the frame rate's warping.

use std::f64::consts::PI;

/// A second-order section `y = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) u`, direct form
/// II transposed, with its two states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

impl Biquad {
    /// The identity section.
    pub fn identity() -> Self {
        Self {
            b: [1.0, 0.0, 0.0],
            a: [0.0, 0.0],
            s: [0.0; 2],
        }
    }

    /// Maps `(n2 s^2 + n1 s + n0) / (d2 s^2 + d1 s + d0)` to discrete time at sample period `dt_s`,
    /// pre-warped so the response at `warp_radps` is exact.
    pub fn from_continuous(num: [f64; 3], den: [f64; 3], dt_s: f64, warp_radps: f64) -> Self {
        // s = c (1 - z^-1)/(1 + z^-1), c = w / tan(w dt / 2).
        let c = if warp_radps > 0.0 {
            warp_radps / (warp_radps * dt_s / 2.0).tan()
        } else {
            2.0 / dt_s
        };
        let [n0, n1, n2] = num;
        let [d0, d1, d2] = den;
        let c2 = c * c;
        let bn = [
            n2 * c2 + n1 * c + n0,
            2.0 * (n0 - n2 * c2),
            n2 * c2 - n1 * c + n0,
        ];
        let ad = [
            d2 * c2 + d1 * c + d0,
            2.0 * (d0 - d2 * c2),
            d2 * c2 - d1 * c + d0,
        ];
        Self {
            b: [bn[0] / ad[0], bn[1] / ad[0], bn[2] / ad[0]],
            a: [ad[1] / ad[0], ad[2] / ad[0]],
            s: [0.0; 2],
        }
    }

    /// Second-order low-pass with corner `freq_hz` and damping `zeta`, unit DC gain.
    pub fn low_pass(freq_hz: f64, zeta: f64, dt_s: f64) -> Self {
        let w = 2.0 * PI * freq_hz;
        Self::from_continuous([w * w, 0.0, 0.0], [w * w, 2.0 * zeta * w, 1.0], dt_s, w)
    }

    /// Notch at `freq_hz`: `(s^2 + 2 zeta_z w s + w^2) / (s^2 + 2 zeta_p w s + w^2)`; the depth at
    /// the centre is `zeta_z / zeta_p`, the width grows with `zeta_p`.
    pub fn notch(freq_hz: f64, zeta_zero: f64, zeta_pole: f64, dt_s: f64) -> Self {
        let w = 2.0 * PI * freq_hz;
        Self::from_continuous(
            [w * w, 2.0 * zeta_zero * w, 1.0],
            [w * w, 2.0 * zeta_pole * w, 1.0],
            dt_s,
            w,
        )
    }

    /// First-order lead-lag `(s/wz + 1)/(s/wp + 1)`, pre-warped at the geometric mean frequency.
    pub fn lead_lag(zero_hz: f64, pole_hz: f64, dt_s: f64) -> Self {
        let (wz, wp) = (2.0 * PI * zero_hz, 2.0 * PI * pole_hz);
        Self::from_continuous(
            [1.0, 1.0 / wz, 0.0],
            [1.0, 1.0 / wp, 0.0],
            dt_s,
            (wz * wp).sqrt(),
        )
    }

    /// Takes `other`'s coefficients and keeps this section's state (a quasi-static retune, e.g. a
    /// scheduled corner that moves with fuel).
    pub fn retune(&mut self, other: &Biquad) {
        self.b = other.b;
        self.a = other.a;
    }

    /// Sets the states so a constant input `u` gives a constant output (no start-up transient).
    pub fn reset(&mut self, u: f64) {
        let dc = (self.b[0] + self.b[1] + self.b[2]) / (1.0 + self.a[0] + self.a[1]);
        let y = dc * u;
        // Steady state of the transposed direct form II.
        self.s[1] = self.b[2] * u - self.a[1] * y;
        self.s[0] = self.b[1] * u - self.a[0] * y + self.s[1];
    }

    /// One sample.
    pub fn step(&mut self, u: f64) -> f64 {
        let y = self.b[0] * u + self.s[0];
        self.s[0] = self.b[1] * u - self.a[0] * y + self.s[1];
        self.s[1] = self.b[2] * u - self.a[1] * y;
        y
    }

    /// Complex gain at `freq_hz` for sample period `dt_s` (magnitude, phase rad).
    pub fn response(&self, freq_hz: f64, dt_s: f64) -> (f64, f64) {
        let w = 2.0 * PI * freq_hz * dt_s;
        let z1 = num_complex::Complex64::from_polar(1.0, -w);
        let z2 = z1 * z1;
        let h =
            (self.b[0] + self.b[1] * z1 + self.b[2] * z2) / (1.0 + self.a[0] * z1 + self.a[1] * z2);
        (h.norm(), h.arg())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 200.0;

    #[test]
    fn low_pass_has_unit_dc_gain_and_exact_corner() {
        let f = Biquad::low_pass(10.0, 0.7, DT);
        assert!((f.response(0.0, DT).0 - 1.0).abs() < 1e-12);
        // Continuous 2nd order at its natural frequency: |H| = 1/(2 zeta), phase -90 deg; the
        // pre-warp makes the discrete filter match there exactly.
        let (m, p) = f.response(10.0, DT);
        assert!(
            (m - 1.0 / 1.4).abs() < 1e-9 && (p + PI / 2.0).abs() < 1e-9,
            "{m} {p}"
        );
    }

    #[test]
    fn notch_depth_at_centre_is_the_damping_ratio() {
        let f = Biquad::notch(25.0, 0.02, 0.5, DT);
        let (m, _) = f.response(25.0, DT);
        assert!((m - 0.04).abs() < 1e-9, "{m}");
        assert!((f.response(0.0, DT).0 - 1.0).abs() < 1e-12);
        assert!(f.response(2.0, DT).0 > 0.95);
    }

    #[test]
    fn reset_gives_a_steady_output_and_step_response_settles_to_dc() {
        let mut f = Biquad::lead_lag(1.0, 5.0, DT);
        f.reset(2.0);
        for _ in 0..10 {
            assert!((f.step(2.0) - 2.0).abs() < 1e-12);
        }
        let mut g = Biquad::low_pass(5.0, 0.7, DT);
        let mut y = 0.0;
        for _ in 0..400 {
            y = g.step(1.0);
        }
        assert!((y - 1.0).abs() < 1e-9);
    }
}
