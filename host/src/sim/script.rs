//! Who pushes where, when: force profiles for the simulated cover.

/// A touch script: forces per electrode as a function of time.
#[derive(Clone, Debug, PartialEq)]
pub enum TouchScript {
    /// Nobody touches the cover.
    Idle,
    /// The demo, repeating every 8 s: a push on T1 (left side), then T6
    /// (front centre), then T4 and T8 together (a pure yaw torque).
    Demo,
    /// Nothing until `at_s`, then constant forces (tests). The board locks
    /// its baseline in its first ~70 ms, so a push from time zero would
    /// become the baseline, as it would on the robot.
    Step {
        /// When the push starts, s.
        at_s: f64,
        /// Forces on ELE0..ELE11, N.
        forces: [f64; 12],
    },
    /// Nothing, then constant forces from `from_s` until `to_s`, then
    /// nothing again: a push and its release.
    Pulse {
        /// When the push starts, s.
        from_s: f64,
        /// When it ends, s.
        to_s: f64,
        /// Forces on ELE0..ELE11, N.
        forces: [f64; 12],
    },
}

/// Smooth 0 → 1 → 0 bump over `[start, end)`.
fn bump(t: f64, start: f64, end: f64) -> f64 {
    if t < start || t >= end {
        return 0.0;
    }
    let phase = (t - start) / (end - start);
    (std::f64::consts::PI * phase).sin().powi(2)
}

impl TouchScript {
    /// Forces (N) on ELE0..ELE11 at `t` seconds after start.
    pub fn forces(&self, t: f64) -> [f64; 12] {
        let mut f = [0.0; 12];
        match self {
            TouchScript::Idle => {}
            TouchScript::Step { at_s, forces } => {
                if t >= *at_s {
                    f = *forces;
                }
            }
            TouchScript::Pulse { from_s, to_s, forces } => {
                if t >= *from_s && t < *to_s {
                    f = *forces;
                }
            }
            TouchScript::Demo => {
                let t = t % 8.0;
                f[0] = 40.0 * bump(t, 0.5, 2.0); // T1
                f[5] = 50.0 * bump(t, 2.5, 4.0); // T6
                let yaw = 30.0 * bump(t, 4.5, 6.0);
                f[3] = yaw; // T4
                f[7] = yaw; // T8
            }
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_pushes_t1_then_t6_then_t4_and_t8() {
        let s = TouchScript::Demo;
        assert_eq!(s.forces(0.2), [0.0; 12]);
        assert!(s.forces(1.25)[0] > 39.0);
        assert!(s.forces(3.25)[5] > 49.0);
        let yaw = s.forces(5.25);
        assert!(yaw[3] > 29.0 && (yaw[3] - yaw[7]).abs() < 1e-12);
        assert!(s.forces(9.25)[0] > 39.0, "repeats");
    }

    #[test]
    fn a_pulse_pushes_then_releases() {
        let mut forces = [0.0; 12];
        forces[2] = 30.0;
        let s = TouchScript::Pulse {
            from_s: 1.0,
            to_s: 2.0,
            forces,
        };
        assert_eq!(s.forces(0.99), [0.0; 12]);
        assert_eq!(s.forces(1.0)[2], 30.0);
        assert_eq!(s.forces(2.0), [0.0; 12]);
    }
}
