//! The ranges of robot.toml's values, checked once a file is parsed: each
//! error names the file and the dotted key.

use super::RobotConfig;
use crate::config::ConfigError;
use crate::robot::control::BaseLimits;
use std::path::Path;

struct Check<'a> {
    file: &'a Path,
}

impl Check<'_> {
    fn range(&self, key: &str, v: f64, min: f64, max: f64, unit: &str) -> Result<(), ConfigError> {
        if v.is_finite() && (min..=max).contains(&v) {
            Ok(())
        } else {
            Err(ConfigError {
                file: self.file.to_path_buf(),
                key: key.into(),
                problem: format!("{v} is out of range: must be {min} to {max} {unit}")
                    .trim_end()
                    .into(),
            })
        }
    }

    fn fail(&self, key: &str, problem: String) -> ConfigError {
        ConfigError {
            file: self.file.to_path_buf(),
            key: key.into(),
            problem,
        }
    }
}

impl RobotConfig {
    /// Checks every value against its range; errors name `file` and the key.
    pub(super) fn check(&self, file: &Path) -> Result<(), ConfigError> {
        let k = Check { file };
        if let Some(arm) = &self.arm {
            // The description is read here, so a broken one stops the load
            // with its own file and element named.
            arm.model().map_err(|e| k.fail("arm", e.to_string()))?;
        }
        let m = &self.mount;
        // A mobile manipulator's arm sits on its base: within 2 m.
        k.range("mount.x_m", m.x_m, -2.0, 2.0, "m")?;
        k.range("mount.y_m", m.y_m, -2.0, 2.0, "m")?;
        k.range("mount.z_m", m.z_m, 0.0, 2.0, "m")?;
        k.range(
            "mount.yaw_rad",
            m.yaw_rad,
            -std::f64::consts::PI,
            std::f64::consts::PI,
            "rad",
        )?;
        let l = &self.limits;
        for i in 0..3 {
            // Up to 10 m/s (rad/s) and 50 m/s² as for [controller.admittance].
            k.range(
                &format!("limits.max_velocity[{i}]"),
                l.max_velocity[i],
                0.001,
                10.0,
                "m/s or rad/s",
            )?;
            k.range(
                &format!("limits.max_acceleration[{i}]"),
                l.max_acceleration[i],
                0.001,
                50.0,
                "m/s² or rad/s²",
            )?;
            // The stop ramp from the velocity limit must fit in the
            // driver's own `cmd_vel_timeout` (2 s,
            // rbsummit_steel_ros2_control.yaml): a slower deceleration
            // would leave the base moving when a shutdown ends.
            k.range(
                &format!("limits.max_deceleration[{i}]"),
                l.max_deceleration[i],
                l.max_velocity[i] / BaseLimits::MAX_STOP_RAMP_S,
                50.0,
                "m/s² or rad/s² (the stop from the velocity limit within 2 s)",
            )?;
        }
        let s = &self.safety;
        k.range("safety.fresh_for_s", s.fresh_for_s, 0.0, 60.0, "s")?;
        k.range("safety.odometry_timeout_s", s.odometry_timeout_s, 0.005, 10.0, "s")?;
        k.range("safety.recovery_interval_s", s.recovery_interval_s, 0.0, 3600.0, "s")?;
        // Both inside the signal handler's 5 s grace (cli/stop.rs).
        k.range("safety.shutdown_zero_s", s.shutdown_zero_s, 0.0, 4.0, "s")?;
        k.range("safety.shutdown_max_s", s.shutdown_max_s, s.shutdown_zero_s, 4.0, "s")?;
        // At least two 1 kHz periods (one late packet is no silence); at
        // most what still stops the base within the 50 ms the design holds.
        k.range("safety.arm_silence_s", s.arm_silence_s, 0.002, 0.05, "s")?;
        if s.max_recoveries > 1000 {
            return Err(k.fail(
                "safety.max_recoveries",
                format!("{} is out of range: must be 0 to 1000", s.max_recoveries),
            ));
        }
        k.range("controller.rate_hz", self.controller.rate_hz, 10.0, 2000.0, "Hz")?;
        #[cfg(feature = "ros2")]
        {
            let b = &self.base;
            k.range("base.twist_rate_hz", b.twist_rate_hz, 1.0, 1000.0, "Hz")?;
            for (key, topic) in [
                ("base.twist_topic", &b.twist_topic),
                ("base.odometry_topic", &b.odometry_topic),
            ] {
                crate::robot::ros2::name(topic, "/mocas").map_err(|e| k.fail(key, e.to_string()))?;
            }
            if !b.enable_service.is_empty() {
                crate::robot::ros2::name(&b.enable_service, "/mocas")
                    .map_err(|e| k.fail("base.enable_service", e.to_string()))?;
            }
        }
        if let Some([a, b]) = self.simulation.tactile_pause_s {
            k.range("simulation.tactile_pause_s[0]", a, 0.0, 86_400.0, "s")?;
            k.range("simulation.tactile_pause_s[1]", b, a, 86_400.0, "s")?;
        }
        self.simulation
            .base
            .validate()
            .map_err(|(key, p)| k.fail(&format!("simulation.base.{key}"), p))?;
        if let Some(p) = &self.simulation.push {
            if !(1..=crate::pipeline::tactile::TAXELS as u32).contains(&p.taxel) {
                return Err(k.fail(
                    "simulation.push.taxel",
                    format!(
                        "{} is out of range: must be 1 to {}",
                        p.taxel,
                        crate::pipeline::tactile::TAXELS
                    ),
                ));
            }
            // The cover's rated range (paper Table I: 100 N over 11.4 mm).
            k.range("simulation.push.force_n", p.force_n, 0.0, 100.0, "N")?;
            k.range("simulation.push.during_s[0]", p.during_s[0], 0.0, 86_400.0, "s")?;
            k.range(
                "simulation.push.during_s[1]",
                p.during_s[1],
                p.during_s[0],
                86_400.0,
                "s",
            )?;
        }
        if let Some(arm) = &self.arm {
            if arm.address.trim().is_empty() {
                return Err(k.fail("arm.address", "empty: give the arm's FCI address".into()));
            }
            if !(1..=99).contains(&arm.priority) {
                return Err(k.fail(
                    "arm.priority",
                    format!("{} is out of range: must be 1 to 99", arm.priority),
                ));
            }
            k.range("arm.cutoff_frequency_hz", arm.cutoff_frequency_hz, 1.0, 1000.0, "Hz")?;
        }
        Ok(())
    }
}
