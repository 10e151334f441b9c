//! A taxel of the MOCA-S cover: a parallel-plate capacitor whose dielectric
//! is PU foam (paper Section II-A, eq. 1: C = εA/d).
//!
//! Figures from the paper (Table I, PU foam LD30): 11.4 mm deformation and
//! 84 raw counts at 100 N, with a near-linear force/count relation. The
//! paper gives no electrode size, permittivity or wiring capacitance, so the
//! defaults here are ours: a 40 × 180 mm electrode, 15 mm elastic layer
//! (Table II), foam permittivity 1.4, and 138 pF of cable and stray
//! capacitance, which with the MPR121's auto-configured charge at 3.3 V
//! puts 100 N at about 84 counts.
//!
//! The foam is hardening: its compression follows
//! `x(F) = d0 − εA / (C0 + βF)`, chosen so that it reaches 11.4 mm at 100 N
//! and the plate capacitance grows linearly with force, which is what makes
//! the measured relation near-linear as the paper reports. A linear spring
//! would give a strongly convex curve (18 counts at 50 N, 84 at 100 N).

/// Vacuum permittivity, F/m (CODATA 2018).
pub const EPSILON_0: f64 = 8.854_187_812_8e-12;

/// Physical parameters of one taxel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FoamTaxel {
    /// Electrode area, m².
    pub area_m2: f64,
    /// Relative permittivity of the foam.
    pub relative_permittivity: f64,
    /// Uncompressed elastic layer, m (paper Table II: 15 mm).
    pub thickness_m: f64,
    /// Compression at the reference force, m (paper Table I: 11.4 mm).
    pub reference_deformation_m: f64,
    /// The reference force, N (paper Table I: 100 N).
    pub reference_force_n: f64,
    /// Capacitance of the cable and electrode to ground, pF.
    pub parasitic_pf: f64,
}

impl Default for FoamTaxel {
    fn default() -> Self {
        FoamTaxel {
            area_m2: 0.040 * 0.180,
            relative_permittivity: 1.4,
            thickness_m: 0.015,
            reference_deformation_m: 0.0114,
            reference_force_n: 100.0,
            parasitic_pf: 138.0,
        }
    }
}

impl FoamTaxel {
    fn epsilon_area(&self) -> f64 {
        EPSILON_0 * self.relative_permittivity * self.area_m2
    }

    /// Plate capacitance at rest, pF.
    pub fn rest_plate_pf(&self) -> f64 {
        self.epsilon_area() / self.thickness_m * 1e12
    }

    /// Plate capacitance growth per newton, pF/N.
    fn slope_pf_per_n(&self) -> f64 {
        let d_ref = self.thickness_m - self.reference_deformation_m;
        let c_ref = self.epsilon_area() / d_ref * 1e12;
        (c_ref - self.rest_plate_pf()) / self.reference_force_n
    }

    /// Foam compression under a normal force, m. Negative forces (pulling)
    /// do nothing: the cover is not glued to the hand.
    pub fn deformation_m(&self, force_n: f64) -> f64 {
        let f = if force_n.is_finite() { force_n.max(0.0) } else { 0.0 };
        let c = self.rest_plate_pf() + self.slope_pf_per_n() * f;
        self.thickness_m - self.epsilon_area() / (c * 1e-12)
    }

    /// Total capacitance seen by the electrode, pF.
    pub fn capacitance_pf(&self, force_n: f64) -> f64 {
        let d = self.thickness_m - self.deformation_m(force_n);
        self.parasitic_pf + self.epsilon_area() / d * 1e12
    }
}

/// Creep of the foam under a held load: viscoelastic PU foam keeps
/// compressing for a while at a constant force and recovers as slowly when
/// released. Modelled as an extra force-equivalent compression `s` that
/// follows `fraction · F` with time constant `time_constant_s` (a first-order
/// Kelvin–Voigt element). The paper gives no creep figure; both numbers are
/// inputs (default: none).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Creep {
    /// Extra compression after a long hold, as a fraction of the force.
    pub fraction: f64,
    /// How fast it creeps and recovers, s.
    pub time_constant_s: f64,
}

impl Creep {
    /// The creep state after `dt_s` at `force_n`, from `state_n`.
    pub fn step(&self, state_n: f64, force_n: f64, dt_s: f64) -> f64 {
        if !(self.fraction.is_finite() && self.time_constant_s.is_finite() && self.time_constant_s > 0.0) {
            return 0.0;
        }
        let f = if force_n.is_finite() { force_n.max(0.0) } else { 0.0 };
        let target = self.fraction * f;
        let k = 1.0 - (-dt_s.max(0.0) / self.time_constant_s).exp();
        state_n + (target - state_n) * k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn creep_rises_under_load_and_recovers() {
        let c = Creep {
            fraction: 0.05,
            time_constant_s: 20.0,
        };
        let mut s = 0.0;
        for _ in 0..60_000 {
            s = c.step(s, 20.0, 0.001);
        }
        // 1 − e^(−3) of the full 1 N after three time constants.
        assert!((s - 1.0 * (1.0 - (-3.0f64).exp())).abs() < 1e-3, "{s}");
        for _ in 0..60_000 {
            s = c.step(s, 0.0, 0.001);
        }
        assert!(s < 0.05 && s > 0.0);
        assert_eq!(Creep::default().step(3.0, 20.0, 1.0), 0.0);
    }

    #[test]
    fn reaches_the_papers_deformation_at_100_n() {
        let t = FoamTaxel::default();
        assert!(t.deformation_m(0.0).abs() < 1e-12);
        assert!((t.deformation_m(100.0) - 0.0114).abs() < 1e-9);
        assert!(t.deformation_m(50.0) > 0.0 && t.deformation_m(50.0) < 0.0114);
        // Parallel plates: C = εA/d at the compressed gap.
        let d = 0.015 - 0.0114;
        let plate = EPSILON_0 * 1.4 * 0.0072 / d * 1e12;
        assert!((t.capacitance_pf(100.0) - (138.0 + plate)).abs() < 1e-6);
    }

    #[test]
    fn monotonic_and_safe_on_odd_input() {
        let t = FoamTaxel::default();
        let mut last = 0.0;
        for f in 0..=150 {
            let c = t.capacitance_pf(f as f64);
            assert!(c > last);
            last = c;
        }
        assert_eq!(t.capacitance_pf(-20.0), t.capacitance_pf(0.0));
        assert_eq!(t.capacitance_pf(f64::NAN), t.capacitance_pf(0.0));
    }
}
