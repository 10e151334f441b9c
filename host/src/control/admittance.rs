//! The base admittance of the paper's eq. 2, `M_v q̈_B + D_v q̇_B = τ_v`,
//! driven by the taxel wrench: what makes the base yield to a push.

use super::{ControlInput, ControlOutput, Controller};
use crate::config::AdmittanceConfig;

/// Per-axis virtual mass–damper integrated at the control rate.
pub struct BaseAdmittance {
    config: AdmittanceConfig,
    velocity: [f64; 3],
}

impl BaseAdmittance {
    /// At rest.
    pub fn new(config: AdmittanceConfig) -> Self {
        BaseAdmittance {
            config,
            velocity: [0.0; 3],
        }
    }

    /// The velocity now.
    pub fn velocity(&self) -> [f64; 3] {
        self.velocity
    }

    /// One step under the virtual torque `tau` for `dt` seconds:
    /// semi-implicit Euler of `q̈ = (τ − D q̇)/M`, then the acceleration and
    /// velocity limits.
    pub fn integrate(&mut self, tau: [f64; 3], dt: f64) -> [f64; 3] {
        for i in 0..3 {
            let m = self.config.mass[i];
            let d = self.config.damping[i];
            let v = self.velocity[i];
            // Implicit in the damping term: stable for any dt.
            let target = (m * v + tau[i] * dt) / (m + d * dt);
            let max_dv = self.config.max_acceleration[i] * dt;
            let limited = v + (target - v).clamp(-max_dv, max_dv);
            let vmax = self.config.max_velocity[i];
            self.velocity[i] = limited.clamp(-vmax, vmax);
        }
        self.velocity
    }
}

impl BaseAdmittance {
    /// Forgets the motion: the base is commanded to stand still.
    pub fn halt_motion(&mut self) {
        self.velocity = [0.0; 3];
    }
}

impl Controller for BaseAdmittance {
    fn name(&self) -> &'static str {
        "base-admittance"
    }

    fn step(&mut self, input: &ControlInput, dt: f64) -> ControlOutput {
        let v = self.integrate(input.wrench.to_array(), dt);
        ControlOutput {
            base_velocity: v,
            ..ControlOutput::default()
        }
    }

    fn halt(&mut self) {
        self.velocity = [0.0; 3];
    }
}
