//! The safety state machine of the robot loop. It holds no timer: every
//! call is fed the time, so it is tested with exact instants.
//!
//! States (docs/robot.md draws the transitions):
//!
//! - **hold**: not enabled (the start, or disabled again). The arm holds
//!   its pose by impedance; the base is brought to rest and sent zero
//!   twists.
//! - **active**: enabled and every input healthy for long enough: the
//!   controller drives the arm and the base.
//! - **stopped** (with a cause: tactile data stale or invalid, odometry
//!   stale, the arm silent for `arm_silence_s`, an arm fault or reflex, the
//!   arm connection lost): the base ramps
//!   down at its configured deceleration and is sent zero twists; the arm
//!   keeps holding. It stays stopped until the cause has been gone for
//!   `fresh_for_s`; an arm fault is recovered automatically at most
//!   `max_recoveries` times, each attempt at least `recovery_interval_s`
//!   after the fault began and after the attempt before (a lost
//!   connection is not retried at once: the server that just went away is
//!   rarely back within milliseconds, and each attempt uses one up).
//! - **shutting down** (a signal): the base ramps down, zero twists go out
//!   for `shutdown_zero_s` after it is at rest (the driver gets them), then
//!   **done**: the arm is released and the process exits.
//!
//! Priority when several hold: shutting down, an arm problem, hold (not
//! enabled), stale odometry, stale tactile data.

use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// `[safety]` of robot.toml.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// After stale tactile data, stale odometry or an arm fault, the input
    /// must be healthy this long (s) before the base moves again.
    pub fresh_for_s: f64,
    /// Odometry older than this (s) is stale. Robotnik's driver publishes
    /// it at 50 Hz (`publish_rate: 50`, rbsummit_steel_ros2_control.yaml):
    /// 0.2 s is ten missed messages.
    pub odometry_timeout_s: f64,
    /// At most this many automatic recoveries of the arm per run (0: none).
    pub max_recoveries: u32,
    /// Each at least this long (s) after the fault began and after the
    /// attempt before.
    pub recovery_interval_s: f64,
    /// On a signal: zero twists for at least this long (s) after the
    /// commanded twist is zero, and until the odometry shows the base
    /// standing still, then exit.
    pub shutdown_zero_s: f64,
    /// But exit at the latest this long (s) after the commanded twist is
    /// zero, even if the odometry still shows motion (the driver's own
    /// `cmd_vel_timeout` is 2 s: rbsummit_steel_ros2_control.yaml).
    pub shutdown_max_s: f64,
    /// The arm's callback silent this long (s) stops the base, on the
    /// loop's own clock, before the arm's driver reports anything (FCI
    /// declares a connection lost only after many missed packets).
    pub arm_silence_s: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            fresh_for_s: 0.5,
            odometry_timeout_s: 0.2,
            max_recoveries: 3,
            recovery_interval_s: 5.0,
            shutdown_zero_s: 0.5,
            shutdown_max_s: 2.0,
            arm_silence_s: 0.01,
        }
    }
}

/// Why the base is stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// Tactile data stale, invalid or missing (or not yet fresh long
    /// enough).
    TactileStale,
    /// Odometry stale or invalid.
    OdometryStale,
    /// The arm's callback has not run for `arm_silence_s`.
    ArmSilent,
    /// The arm reported an error or a reflex.
    ArmFault,
    /// The connection to the arm is lost.
    ArmLost,
}

/// The state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "state", content = "cause")]
pub enum SafetyState {
    /// Not enabled: arm holds, base at rest.
    Hold,
    /// The controller drives the robot.
    Active,
    /// Stopped by a cause.
    Stopped(Cause),
    /// A signal came: ramping down, then zero twists.
    ShuttingDown,
    /// Shut down: release the arm and exit.
    Done,
}

impl SafetyState {
    /// A number for lock-free reports.
    pub fn code(self) -> u64 {
        match self {
            SafetyState::Hold => 0,
            SafetyState::Active => 1,
            SafetyState::Stopped(Cause::TactileStale) => 2,
            SafetyState::Stopped(Cause::OdometryStale) => 3,
            SafetyState::Stopped(Cause::ArmFault) => 4,
            SafetyState::Stopped(Cause::ArmLost) => 5,
            SafetyState::ShuttingDown => 6,
            SafetyState::Done => 7,
            SafetyState::Stopped(Cause::ArmSilent) => 8,
        }
    }

    /// The inverse of [`SafetyState::code`] (unknown codes: hold).
    pub fn from_code(code: u64) -> Self {
        match code {
            1 => SafetyState::Active,
            2 => SafetyState::Stopped(Cause::TactileStale),
            3 => SafetyState::Stopped(Cause::OdometryStale),
            4 => SafetyState::Stopped(Cause::ArmFault),
            5 => SafetyState::Stopped(Cause::ArmLost),
            6 => SafetyState::ShuttingDown,
            7 => SafetyState::Done,
            8 => SafetyState::Stopped(Cause::ArmSilent),
            _ => SafetyState::Hold,
        }
    }

    /// Its name for views and logs.
    pub fn describe(self) -> &'static str {
        match self {
            SafetyState::Hold => "hold (not enabled)",
            SafetyState::Active => "active",
            SafetyState::Stopped(Cause::TactileStale) => "stopped: tactile data stale",
            SafetyState::Stopped(Cause::OdometryStale) => "stopped: odometry stale",
            SafetyState::Stopped(Cause::ArmSilent) => "stopped: arm silent",
            SafetyState::Stopped(Cause::ArmFault) => "stopped: arm error or reflex",
            SafetyState::Stopped(Cause::ArmLost) => "stopped: arm connection lost",
            SafetyState::ShuttingDown => "shutting down",
            SafetyState::Done => "done",
        }
    }
}

/// The arm as the loop sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmHealth {
    /// Taking commands.
    Ok,
    /// Its callback has not run for `arm_silence_s` (frozen, or gone
    /// without its driver knowing yet).
    Silent,
    /// Stopped itself (error or reflex).
    Fault,
    /// Gone.
    Lost,
}

/// What the machine is told each period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inputs {
    /// Now.
    pub now: Instant,
    /// Enabled (`--enable`, or the enable service).
    pub enabled: bool,
    /// A stop was asked for (a signal).
    pub shutdown: bool,
    /// The tactile sample is fresh and valid.
    pub tactile_fresh: bool,
    /// The odometry is fresh and valid.
    pub odometry_fresh: bool,
    /// The arm.
    pub arm: ArmHealth,
    /// The base's last twist is zero.
    pub base_at_rest: bool,
    /// The base's odometry says it stands still (or there is no fresh
    /// odometry to say otherwise): the driver has the zero twist.
    pub odometry_at_rest: bool,
}

/// What the machine decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decision {
    /// The state.
    pub state: SafetyState,
    /// The base follows the controller (else it ramps to zero).
    pub base_follows: bool,
    /// The cover's wrench reaches the controller (else the arm holds with
    /// zero wrench).
    pub use_tactile: bool,
    /// Try the arm's automatic error recovery now.
    pub recover_arm: bool,
    /// Release the arm and end the loop.
    pub finished: bool,
}

/// The machine.
#[derive(Clone, Debug)]
pub struct Safety {
    config: SafetyConfig,
    state: SafetyState,
    tactile_since: Option<Instant>,
    odometry_since: Option<Instant>,
    arm_since: Option<Instant>,
    arm_faulted: bool,
    rest_since: Option<Instant>,
    recoveries: u32,
    last_recovery: Option<Instant>,
    fault_began: Option<Instant>,
}

fn healthy_since(since: &mut Option<Instant>, healthy: bool, now: Instant) -> Duration {
    if healthy {
        now.saturating_duration_since(*since.get_or_insert(now))
    } else {
        *since = None;
        Duration::ZERO
    }
}

impl Safety {
    /// In hold.
    pub fn new(config: SafetyConfig) -> Self {
        Safety {
            config,
            state: SafetyState::Hold,
            tactile_since: None,
            odometry_since: None,
            arm_since: None,
            arm_faulted: false,
            rest_since: None,
            recoveries: 0,
            last_recovery: None,
            fault_began: None,
        }
    }

    /// The state now.
    pub fn state(&self) -> SafetyState {
        self.state
    }

    /// Its settings.
    pub fn config(&self) -> &SafetyConfig {
        &self.config
    }

    /// Automatic recoveries so far.
    pub fn recoveries(&self) -> u32 {
        self.recoveries
    }

    /// One period.
    pub fn update(&mut self, i: &Inputs) -> Decision {
        let settle = Duration::from_secs_f64(self.config.fresh_for_s);
        let tactile_ok = healthy_since(&mut self.tactile_since, i.tactile_fresh, i.now) >= settle;
        let odometry_ok = healthy_since(&mut self.odometry_since, i.odometry_fresh, i.now) >= settle;
        // The arm must settle after a fault, not at the start.
        if i.arm != ArmHealth::Ok {
            self.arm_faulted = true;
        }
        let arm_settled = healthy_since(&mut self.arm_since, i.arm == ArmHealth::Ok, i.now) >= settle;
        if arm_settled {
            self.arm_faulted = false;
        }
        if i.arm == ArmHealth::Ok {
            self.fault_began = None;
        }
        let arm_ok = i.arm == ArmHealth::Ok && !self.arm_faulted;
        let mut recover_arm = false;
        let state = if matches!(self.state, SafetyState::Done) {
            SafetyState::Done
        } else if i.shutdown || matches!(self.state, SafetyState::ShuttingDown) {
            if i.base_at_rest {
                let rest = healthy_since(&mut self.rest_since, true, i.now);
                let zero_long_enough = rest >= Duration::from_secs_f64(self.config.shutdown_zero_s);
                let waited_enough = rest >= Duration::from_secs_f64(self.config.shutdown_max_s);
                if (zero_long_enough && i.odometry_at_rest) || waited_enough {
                    SafetyState::Done
                } else {
                    SafetyState::ShuttingDown
                }
            } else {
                self.rest_since = None;
                SafetyState::ShuttingDown
            }
        } else if i.arm != ArmHealth::Ok || !arm_ok {
            // A silent arm is not recovered: it has reported nothing to
            // recover from, and its driver reports it lost if it is.
            if matches!(i.arm, ArmHealth::Fault | ArmHealth::Lost) {
                let interval = Duration::from_secs_f64(self.config.recovery_interval_s);
                let began = *self.fault_began.get_or_insert(i.now);
                let since = |t: Instant| i.now.saturating_duration_since(t) >= interval;
                let due = since(began) && self.last_recovery.is_none_or(since);
                if self.recoveries < self.config.max_recoveries && due {
                    recover_arm = true;
                    self.recoveries += 1;
                    self.last_recovery = Some(i.now);
                }
            }
            match (i.arm, self.state) {
                (ArmHealth::Lost, _) => SafetyState::Stopped(Cause::ArmLost),
                (ArmHealth::Fault, _) => SafetyState::Stopped(Cause::ArmFault),
                (ArmHealth::Silent, _) => SafetyState::Stopped(Cause::ArmSilent),
                // Recovered, settling: keep the cause it had.
                (ArmHealth::Ok, SafetyState::Stopped(c @ (Cause::ArmLost | Cause::ArmFault | Cause::ArmSilent))) => {
                    SafetyState::Stopped(c)
                }
                (ArmHealth::Ok, _) => SafetyState::Stopped(Cause::ArmFault),
            }
        } else if !i.enabled {
            SafetyState::Hold
        } else if !odometry_ok {
            SafetyState::Stopped(Cause::OdometryStale)
        } else if !tactile_ok {
            SafetyState::Stopped(Cause::TactileStale)
        } else {
            SafetyState::Active
        };
        // No logging here: this runs inside the arm's callback. The
        // transitions are logged from the loop's reports.
        self.state = state;
        Decision {
            state,
            base_follows: state == SafetyState::Active,
            use_tactile: state == SafetyState::Active,
            recover_arm,
            finished: state == SafetyState::Done,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(now: Instant) -> Inputs {
        Inputs {
            now,
            enabled: true,
            shutdown: false,
            tactile_fresh: true,
            odometry_fresh: true,
            arm: ArmHealth::Ok,
            base_at_rest: true,
            odometry_at_rest: true,
        }
    }

    fn ms(t0: Instant, ms: u64) -> Instant {
        t0 + Duration::from_millis(ms)
    }

    /// A machine with the default settings, enabled and healthy from `t0`,
    /// so active from 600 ms (the 0.5 s settle time passed); the inputs as
    /// at 600 ms.
    fn active_at_600_ms() -> (Instant, Safety, Inputs) {
        let t0 = Instant::now();
        let mut s = Safety::new(SafetyConfig::default());
        let mut i = inputs(t0);
        s.update(&i);
        i.now = ms(t0, 600);
        assert_eq!(s.update(&i).state, SafetyState::Active);
        (t0, s, i)
    }

    #[test]
    fn starts_in_hold_until_enabled_and_settled() {
        let t0 = Instant::now();
        let mut s = Safety::new(SafetyConfig::default());
        assert_eq!(s.state(), SafetyState::Hold);
        let mut i = inputs(t0);
        i.enabled = false;
        assert_eq!(s.update(&i).state, SafetyState::Hold);
        // Healthy but only just: every input must be fresh for 0.5 s.
        i.enabled = true;
        i.now = ms(t0, 100);
        let d = s.update(&i);
        assert!(matches!(d.state, SafetyState::Stopped(_)) && !d.base_follows, "{d:?}");
        i.now = ms(t0, 500);
        let d = s.update(&i);
        assert_eq!(d.state, SafetyState::Active);
        assert!(d.base_follows && d.use_tactile);
        // Disabled again: hold.
        i.enabled = false;
        assert_eq!(s.update(&i).state, SafetyState::Hold);
    }

    #[test]
    fn stale_tactile_data_stops_until_fresh_for_long_enough() {
        let (t0, mut s, mut i) = active_at_600_ms();
        i.tactile_fresh = false;
        i.now = ms(t0, 700);
        let d = s.update(&i);
        assert_eq!(d.state, SafetyState::Stopped(Cause::TactileStale));
        assert!(!d.base_follows && !d.use_tactile);
        // Fresh again at 800 ms: still stopped at 1299, active at 1300.
        i.tactile_fresh = true;
        i.now = ms(t0, 800);
        assert_eq!(s.update(&i).state, SafetyState::Stopped(Cause::TactileStale));
        i.now = ms(t0, 1299);
        assert_eq!(s.update(&i).state, SafetyState::Stopped(Cause::TactileStale));
        i.now = ms(t0, 1300);
        assert_eq!(s.update(&i).state, SafetyState::Active);
        // A flicker restarts the wait.
        i.tactile_fresh = false;
        i.now = ms(t0, 1301);
        s.update(&i);
        i.tactile_fresh = true;
        i.now = ms(t0, 1302);
        s.update(&i);
        i.now = ms(t0, 1700);
        assert_eq!(s.update(&i).state, SafetyState::Stopped(Cause::TactileStale));
    }

    #[test]
    fn stale_odometry_and_arm_faults_stop_with_their_cause() {
        let (t0, mut s, mut i) = active_at_600_ms();
        i.odometry_fresh = false;
        i.now = ms(t0, 601);
        assert_eq!(s.update(&i).state, SafetyState::Stopped(Cause::OdometryStale));
        // An arm problem outranks stale odometry.
        i.arm = ArmHealth::Lost;
        i.now = ms(t0, 602);
        assert_eq!(s.update(&i).state, SafetyState::Stopped(Cause::ArmLost));
        i.arm = ArmHealth::Fault;
        assert_eq!(s.update(&i).state, SafetyState::Stopped(Cause::ArmFault));
    }

    #[test]
    fn arm_recovery_at_most_as_often_as_configured() {
        let t0 = Instant::now();
        let config = SafetyConfig {
            max_recoveries: 2,
            recovery_interval_s: 1.0,
            ..SafetyConfig::default()
        };
        let mut s = Safety::new(config);
        let mut i = inputs(t0);
        i.arm = ArmHealth::Fault;
        let mut attempts = Vec::new();
        for k in 0..5000u64 {
            i.now = ms(t0, k);
            if s.update(&i).recover_arm {
                attempts.push(k);
            }
        }
        // Not at the fault's onset: a second after it, then a second later.
        assert_eq!(attempts, vec![1000, 2000]);
        assert_eq!(s.recoveries(), 2);
        // Recovered: stays stopped (same cause) until settled.
        i.arm = ArmHealth::Ok;
        i.now = ms(t0, 5000);
        assert_eq!(s.update(&i).state, SafetyState::Stopped(Cause::ArmFault));
        i.now = ms(t0, 5500);
        assert_eq!(s.update(&i).state, SafetyState::Active);
    }

    #[test]
    fn a_signal_ramps_down_then_holds_zero_then_finishes() {
        let (t0, mut s, mut i) = active_at_600_ms();
        i.shutdown = true;
        i.base_at_rest = false;
        i.now = ms(t0, 700);
        let d = s.update(&i);
        assert_eq!(d.state, SafetyState::ShuttingDown);
        assert!(!d.base_follows && !d.finished);
        // The signal is remembered even if the flag were to drop.
        i.shutdown = false;
        i.now = ms(t0, 900);
        assert_eq!(s.update(&i).state, SafetyState::ShuttingDown);
        // At rest from 1000 ms: zero twists until 1500 ms, then done.
        i.base_at_rest = true;
        i.now = ms(t0, 1000);
        assert_eq!(s.update(&i).state, SafetyState::ShuttingDown);
        i.now = ms(t0, 1499);
        assert!(!s.update(&i).finished);
        i.now = ms(t0, 1500);
        let d = s.update(&i);
        assert_eq!(d.state, SafetyState::Done);
        assert!(d.finished);
        i.now = ms(t0, 1600);
        assert!(s.update(&i).finished);
    }

    #[test]
    fn a_shutdown_waits_for_the_odometry_to_show_the_stop_but_not_forever() {
        let t0 = Instant::now();
        let mut s = Safety::new(SafetyConfig::default());
        let mut i = inputs(t0);
        i.shutdown = true;
        i.odometry_at_rest = false;
        // Commanded zero from 0 ms, the base still rolling by odometry.
        assert_eq!(s.update(&i).state, SafetyState::ShuttingDown);
        i.now = ms(t0, 1000);
        assert_eq!(s.update(&i).state, SafetyState::ShuttingDown);
        i.now = ms(t0, 1999);
        assert_eq!(s.update(&i).state, SafetyState::ShuttingDown);
        // At 2 s (shutdown_max_s) it gives up waiting.
        i.now = ms(t0, 2000);
        assert_eq!(s.update(&i).state, SafetyState::Done);
        // With the odometry at rest, 0.5 s of zeros is enough.
        let mut s = Safety::new(SafetyConfig::default());
        i.odometry_at_rest = false;
        i.now = t0;
        s.update(&i);
        i.now = ms(t0, 600);
        assert_eq!(s.update(&i).state, SafetyState::ShuttingDown);
        i.odometry_at_rest = true;
        i.now = ms(t0, 700);
        assert_eq!(s.update(&i).state, SafetyState::Done);
    }

    #[test]
    fn codes_round_trip() {
        for c in 0..9 {
            assert_eq!(SafetyState::from_code(c).code(), c);
        }
    }
}
