//! The robot loop: the whole-body controller, the safety state machine and
//! the base shaping joined over the seam, one period at a time, and the
//! thread that runs it with the arm as the clock.
//!
//! [`RobotLoop::cycle`] is what runs inside the arm's control callback: it
//! reads the tactile cell and the base (both lock-free), steps the safety
//! machine and the controller, writes the base twist and a report, and
//! returns the arm torques. It allocates nothing and takes no lock.

use super::control::{BaseLimits, BaseShaper, WholeBodyController};
use super::safety::{ArmHealth, Decision, Safety, SafetyConfig, SafetyState};
use super::seqlock::{self, get_f64, put_f64, SeqReader, SeqWriter, Words};
use super::tactile::{TactileInput, TactileReader};
use super::{ArmCycle, ArmFaultKind, ArmReply, ArmState, BaseInterface, ClockedArm, RobotCommand, RobotState};
use crate::model::ARM_DOF;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Flags the rest of the process sets for the loop (atomics: no lock).
#[derive(Debug, Default)]
pub struct LoopControls {
    /// Enabled (`--enable`, the enable service).
    pub enabled: AtomicBool,
    /// A signal asked for a clean stop.
    pub shutdown: AtomicBool,
    /// The arm's health as its driver last saw it ([`ArmHealth`] as 0 ok,
    /// 1 fault, 2 lost).
    arm: AtomicU8,
}

impl LoopControls {
    /// Sets the arm's health.
    pub fn set_arm(&self, health: ArmHealth) {
        let v = match health {
            ArmHealth::Ok => 0,
            ArmHealth::Fault => 1,
            ArmHealth::Lost => 2,
        };
        self.arm.store(v, Ordering::Release);
    }

    /// The arm's health.
    pub fn arm(&self) -> ArmHealth {
        match self.arm.load(Ordering::Acquire) {
            0 => ArmHealth::Ok,
            1 => ArmHealth::Fault,
            _ => ArmHealth::Lost,
        }
    }
}

/// What the loop reports each period (for the view, the log and tests).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotReport {
    /// When.
    pub stamp: Instant,
    /// The safety state.
    pub safety: SafetyState,
    /// Periods so far.
    pub cycles: u64,
    /// The twist sent to the base.
    pub twist: [f64; 3],
    /// Base pose from odometry.
    pub base_pose: [f64; 3],
    /// Base velocity from odometry.
    pub base_velocity: [f64; 3],
    /// Odometry fresh.
    pub odometry_fresh: bool,
    /// Tactile data fresh.
    pub tactile_fresh: bool,
    /// The cover's wrench as read.
    pub wrench: [f64; 3],
    /// Arm joints.
    pub q: [f64; ARM_DOF],
    /// Arm torques commanded.
    pub torque: [f64; ARM_DOF],
    /// Arm external torques measured.
    pub tau_ext: [f64; ARM_DOF],
    /// Automatic arm recoveries so far.
    pub recoveries: u32,
}

const R_FLAGS: usize = 0;
const R_STAMP: usize = 1;
const R_CYCLES: usize = 2;
const R_TWIST: usize = 3;
const R_POSE: usize = 6;
const R_VEL: usize = 9;
const R_WRENCH: usize = 12;
const R_Q: usize = 15;
const R_TORQUE: usize = R_Q + ARM_DOF;
const R_EXT: usize = R_TORQUE + ARM_DOF;

impl Words for RobotReport {
    const WORDS: usize = R_EXT + ARM_DOF;

    fn store(&self, w: &mut [u64]) {
        w[R_FLAGS] = self.safety.code()
            | (self.odometry_fresh as u64) << 8
            | (self.tactile_fresh as u64) << 9
            | (self.recoveries as u64) << 32;
        w[R_STAMP] = super::instant_to_ns(Some(self.stamp));
        w[R_CYCLES] = self.cycles;
        put_f64(w, R_TWIST, &self.twist);
        put_f64(w, R_POSE, &self.base_pose);
        put_f64(w, R_VEL, &self.base_velocity);
        put_f64(w, R_WRENCH, &self.wrench);
        put_f64(w, R_Q, &self.q);
        put_f64(w, R_TORQUE, &self.torque);
        put_f64(w, R_EXT, &self.tau_ext);
    }

    fn load(w: &[u64]) -> Self {
        RobotReport {
            stamp: super::ns_to_instant(w[R_STAMP]).unwrap_or_else(super::epoch),
            safety: SafetyState::from_code(w[R_FLAGS] & 0xff),
            cycles: w[R_CYCLES],
            twist: get_f64(w, R_TWIST),
            base_pose: get_f64(w, R_POSE),
            base_velocity: get_f64(w, R_VEL),
            odometry_fresh: w[R_FLAGS] & 1 << 8 != 0,
            tactile_fresh: w[R_FLAGS] & 1 << 9 != 0,
            wrench: get_f64(w, R_WRENCH),
            q: get_f64(w, R_Q),
            torque: get_f64(w, R_TORQUE),
            tau_ext: get_f64(w, R_EXT),
            recoveries: (w[R_FLAGS] >> 32) as u32,
        }
    }
}

/// Odometry below this (m/s, rad/s on every axis) counts as standing
/// still.
pub const ODOMETRY_REST: f64 = 0.01;

/// Loop settings.
#[derive(Clone, Debug)]
pub struct LoopSettings {
    /// Tactile samples older than this are stale.
    pub staleness: Duration,
    /// The safety machine's settings.
    pub safety: SafetyConfig,
    /// The base's limits.
    pub limits: BaseLimits,
    /// The base's speed towards a side with an unhealthy taxel (`None`: no
    /// limit); see [`crate::pipeline::cover::BlindLimit`].
    pub blind: Option<crate::pipeline::cover::BlindLimit>,
}

/// The controller, the safety machine and the base, one period at a time.
pub struct RobotLoop {
    controller: WholeBodyController,
    base: Box<dyn BaseInterface>,
    tactile: TactileReader,
    safety: Safety,
    shaper: BaseShaper,
    controls: Arc<LoopControls>,
    report: SeqWriter<RobotReport>,
    staleness: Duration,
    blind: Option<crate::pipeline::cover::BlindLimit>,
    odometry_timeout: Duration,
    cycles: u64,
    last: Decision,
}

impl RobotLoop {
    /// A loop in hold; returns it and a reader of its reports.
    pub fn new(
        controller: WholeBodyController,
        base: Box<dyn BaseInterface>,
        tactile: TactileReader,
        controls: Arc<LoopControls>,
        settings: LoopSettings,
    ) -> (RobotLoop, SeqReader<RobotReport>) {
        let (report, reader) = seqlock::channel();
        let odometry_timeout = Duration::from_secs_f64(settings.safety.odometry_timeout_s);
        let safety = Safety::new(settings.safety);
        let last = Decision {
            state: safety.state(),
            base_follows: false,
            use_tactile: false,
            recover_arm: false,
            finished: false,
        };
        (
            RobotLoop {
                controller,
                base,
                tactile,
                safety,
                shaper: BaseShaper::new(settings.limits),
                controls,
                report,
                staleness: settings.staleness,
                blind: settings.blind,
                odometry_timeout,
                cycles: 0,
                last,
            },
            reader,
        )
    }

    /// The last decision.
    pub fn decision(&self) -> Decision {
        self.last
    }

    /// One period at `now`, `dt` after the last, with the arm's state
    /// (`None`: no arm state this period, the arm faulted or lost, as
    /// `arm_health` says). Returns the command and the decision.
    pub fn cycle_at(
        &mut self,
        arm: Option<&ArmState>,
        arm_health: ArmHealth,
        now: Instant,
        dt: f64,
    ) -> (RobotCommand, Decision) {
        let tactile = self.tactile.read();
        let tactile_fresh = tactile.is_some_and(|t: TactileInput| t.fresh_age(now, self.staleness).is_some());
        let base = self.base.read(now);
        let odometry_fresh = base.fresh(now, self.odometry_timeout);
        let arm_health = match arm {
            Some(a) if !a.valid => ArmHealth::Fault,
            _ => arm_health,
        };
        let decision = self.safety.update(&super::safety::Inputs {
            now,
            enabled: self.controls.enabled.load(Ordering::Acquire),
            shutdown: self.controls.shutdown.load(Ordering::Acquire),
            tactile_fresh,
            odometry_fresh,
            arm: arm_health,
            base_at_rest: self.shaper.at_rest(),
            odometry_at_rest: !odometry_fresh || base.velocity.iter().all(|v| v.abs() < ODOMETRY_REST),
        });
        let wrench = match (decision.use_tactile, tactile) {
            (true, Some(t)) => t.wrench,
            _ => [0.0; 3],
        };
        let state = RobotState {
            arm: arm.copied(),
            base,
            stamp: now,
        };
        if !decision.base_follows {
            // The admittance starts from rest when the base may move again.
            self.controller.halt();
        }
        let command = self.controller.step(&state, &wrench, dt);
        let mut wanted = if decision.base_follows {
            command.base_twist
        } else {
            [0.0; 3]
        };
        // Degraded coverage, as in the controller feed (docs/host.md).
        if let (Some(limit), Some(t)) = (&self.blind, tactile) {
            limit.apply(&mut wanted, t.blind);
        }
        let twist = self.shaper.next(&wanted, dt);
        self.base.write(&twist, now, dt);
        self.cycles += 1;
        self.report.write(&RobotReport {
            stamp: now,
            safety: decision.state,
            cycles: self.cycles,
            twist,
            base_pose: base.pose,
            base_velocity: base.velocity,
            odometry_fresh,
            tactile_fresh,
            wrench: tactile.map(|t| t.wrench).unwrap_or_default(),
            q: arm.map(|a| a.q).unwrap_or_default(),
            torque: command.arm_torque,
            tau_ext: arm.map(|a| a.tau_ext).unwrap_or_default(),
            recoveries: self.safety.recoveries(),
        });
        self.last = decision;
        (
            RobotCommand {
                arm_torque: command.arm_torque,
                base_twist: twist,
            },
            decision,
        )
    }
}

impl ArmCycle for RobotLoop {
    fn cycle(&mut self, arm: &ArmState, dt: f64) -> ArmReply {
        let (command, decision) = self.cycle_at(Some(arm), ArmHealth::Ok, Instant::now(), dt);
        ArmReply {
            torque: command.arm_torque,
            finished: decision.finished,
        }
    }
}

/// Why a run of the robot loop did not finish cleanly.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DriverError {
    /// The loop ended with the arm faulted: its last fault, not recovered.
    #[error("{arm}: {fault}")]
    Arm {
        /// The arm's name.
        arm: String,
        /// Its fault.
        fault: super::ArmFault,
    },
}

/// Runs `robot_loop` with `arm` as the clock until the loop is done: on an
/// arm fault the base is run on `period` by this thread (ramping down)
/// while the safety machine allows recoveries. Returns the reason the run
/// ended when it was not a clean finish.
pub fn run(arm: &mut dyn ClockedArm, robot_loop: &mut RobotLoop, period: Duration) -> Result<(), DriverError> {
    loop {
        robot_loop.controls.set_arm(ArmHealth::Ok);
        let fault = match arm.control(robot_loop) {
            Ok(()) if robot_loop.decision().finished => return Ok(()),
            Ok(()) => super::ArmFault {
                kind: ArmFaultKind::ConnectionLost,
                message: format!("{} ended its control loop", arm.name()),
            },
            Err(fault) => fault,
        };
        let health = match fault.kind {
            ArmFaultKind::Reflex => ArmHealth::Fault,
            ArmFaultKind::ConnectionLost | ArmFaultKind::Unavailable => ArmHealth::Lost,
        };
        tracing::error!("{}: {fault}; base stopping", arm.name());
        robot_loop.controls.set_arm(health);
        // The base alone, on this thread's clock, until a recovery works
        // or the loop is done.
        let mut next = Instant::now();
        let mut last = next;
        loop {
            let now = Instant::now();
            let dt = (now - last).as_secs_f64();
            last = now;
            let (_, decision) = robot_loop.cycle_at(None, health, now, dt);
            if decision.finished {
                return Err(DriverError::Arm {
                    arm: arm.name().to_string(),
                    fault,
                });
            }
            if decision.recover_arm {
                match arm.recover() {
                    Ok(()) => {
                        tracing::info!("{}: recovered", arm.name());
                        break;
                    }
                    Err(e) => tracing::warn!("{}: recovery failed: {e}", arm.name()),
                }
            }
            next += period;
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            } else {
                next = now;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::whole_body::Gains;
    use crate::model::whole_body::Mount;
    use crate::pipeline::tactile::TAXELS;
    use crate::robot::control::LawKind;
    use crate::robot::sim::{SimArm, SimBase};
    use crate::robot::PolledArm;

    fn push(now: Instant, fy: f64) -> TactileInput {
        TactileInput {
            usable: true,
            invalid: false,
            taken: Some(now),
            sequence: 1,
            device_time_us: 0,
            wrench: [0.0, fy, 0.0],
            forces_n: [0.0; TAXELS],
            blind: 0,
        }
    }

    /// The follow-me law on the simulated base, fed by `reader`.
    fn follow_me_on_sim_base(
        reader: crate::robot::tactile::TactileReader,
        controls: &Arc<LoopControls>,
        settings: LoopSettings,
    ) -> (RobotLoop, SeqReader<RobotReport>) {
        let controller = WholeBodyController::new(Gains::default(), Mount::default(), LawKind::FollowMe);
        RobotLoop::new(
            controller,
            Box::new(SimBase::default()),
            reader,
            controls.clone(),
            settings,
        )
    }

    #[test]
    fn the_base_moves_towards_a_blind_side_at_the_blind_speed_only() {
        let (mut tactile, reader) = crate::robot::tactile::channel();
        let controls = Arc::new(LoopControls::default());
        controls.enabled.store(true, Ordering::Release);
        let settings = LoopSettings {
            staleness: Duration::from_millis(20),
            safety: SafetyConfig::default(),
            limits: BaseLimits::default(),
            blind: Some(crate::pipeline::cover::BlindLimit::new(
                &crate::pipeline::geometry::Layout::default(),
                0.1,
            )),
        };
        let (mut l, _reports) = follow_me_on_sim_base(reader, &controls, settings);
        let mut arm = SimArm::ready();
        let t0 = Instant::now();
        let mut fastest: f64 = 0.0;
        for k in 0..2000 {
            let now = t0 + Duration::from_millis(k);
            // A push to −y (towards the right side) with T9 (right) blind.
            let mut input = push(now, -40.0);
            input.blind = 1 << 8;
            tactile.write(&input);
            let a = arm.read(now);
            let (cmd, _) = l.cycle_at(Some(&a), ArmHealth::Ok, now, 0.001);
            arm.write(&cmd.arm_torque, 0.001);
            fastest = fastest.max(-cmd.base_twist[1]);
        }
        // Unlimited, the same push drives the base past 0.3 m/s.
        assert!(fastest <= 0.1 + 1e-9 && fastest > 0.05, "{fastest}");
    }

    #[test]
    fn holds_until_enabled_follows_the_push_and_ramps_down_on_stale_data() {
        let (mut tactile, reader) = crate::robot::tactile::channel();
        let controls = Arc::new(LoopControls::default());
        let settings = LoopSettings {
            staleness: Duration::from_millis(20),
            safety: SafetyConfig::default(),
            limits: BaseLimits::default(),
            blind: None,
        };
        let (mut l, mut reports) = follow_me_on_sim_base(reader, &controls, settings);
        let mut arm = SimArm::ready();
        let t0 = Instant::now();
        let dt = 0.001;
        let mut step = |l: &mut RobotLoop, k: u64, fresh: bool| {
            let now = t0 + Duration::from_millis(k);
            if fresh {
                tactile.write(&push(now, -40.0));
            }
            let a = arm.read(now);
            let (cmd, d) = l.cycle_at(Some(&a), ArmHealth::Ok, now, dt);
            arm.write(&cmd.arm_torque, dt);
            (cmd, d)
        };
        // Pushed but not enabled: hold, zero twist.
        for k in 0..1000 {
            let (cmd, d) = step(&mut l, k, true);
            assert_eq!(d.state, SafetyState::Hold);
            assert_eq!(cmd.base_twist, [0.0; 3]);
        }
        // Enabled: the base yields (−y), within the limits.
        controls.enabled.store(true, Ordering::Release);
        let mut v = [0.0; 3];
        for k in 1000..2000 {
            let (cmd, d) = step(&mut l, k, true);
            assert_eq!(d.state, SafetyState::Active);
            v = cmd.base_twist;
        }
        assert!(v[1] < -0.3 && v[1] >= -1.0, "{v:?}");
        // Stale from 2000 ms (last sample at 1999): after 20 ms the ramp,
        // at 3 m/s² and no faster, down to zero; then zero.
        let mut last = v;
        let mut stopped_at = None;
        for k in 2000..2600 {
            let (cmd, d) = step(&mut l, k, false);
            let dv = (cmd.base_twist[1] - last[1]).abs() / dt;
            assert!(dv <= 3.0 + 1e-9, "{dv} at {k}");
            if k > 2020 {
                assert_eq!(d.state, SafetyState::Stopped(crate::robot::safety::Cause::TactileStale));
            }
            if cmd.base_twist == [0.0; 3] && stopped_at.is_none() {
                stopped_at = Some(k);
            }
            last = cmd.base_twist;
        }
        let stopped_at = stopped_at.expect("the base stopped");
        let expected = 2019 + (-v[1] / 3.0 * 1000.0).ceil() as u64;
        assert!(stopped_at.abs_diff(expected) <= 2, "{stopped_at} vs {expected}");
        let r = reports.read().unwrap();
        assert_eq!(r.twist, [0.0; 3]);
        assert!(!r.tactile_fresh);
        assert_eq!(r.cycles, 2600);
    }

    /// An arm that trips a reflex after `trip_after` cycles, once.
    struct Tripping {
        trip_after: u32,
        tripped: bool,
        recoveries: u32,
        cycles: u32,
    }

    impl ClockedArm for Tripping {
        fn name(&self) -> &str {
            "tripping arm"
        }

        fn control(&mut self, cycle: &mut dyn ArmCycle) -> Result<(), crate::robot::ArmFault> {
            let q = crate::model::panda::Q_READY;
            loop {
                let reply = cycle.cycle(&ArmState::at_rest(q, Instant::now()), 0.001);
                self.cycles += 1;
                if reply.finished {
                    return Ok(());
                }
                if !self.tripped && self.cycles >= self.trip_after {
                    self.tripped = true;
                    return Err(crate::robot::ArmFault {
                        kind: ArmFaultKind::Reflex,
                        message: "cartesian_reflex".into(),
                    });
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }

        fn recover(&mut self) -> Result<(), crate::robot::ArmFault> {
            self.recoveries += 1;
            Ok(())
        }
    }

    #[test]
    fn an_arm_reflex_stops_the_base_is_recovered_and_a_shutdown_releases_the_arm() {
        let (mut tactile, reader) = crate::robot::tactile::channel();
        let controls = Arc::new(LoopControls::default());
        controls.enabled.store(true, Ordering::Release);
        let settings = LoopSettings {
            staleness: Duration::from_secs(3600),
            safety: SafetyConfig {
                fresh_for_s: 0.05,
                recovery_interval_s: 0.1,
                ..SafetyConfig::default()
            },
            limits: BaseLimits::default(),
            blind: None,
        };
        tactile.write(&push(Instant::now(), -40.0));
        let (mut l, mut reports) = follow_me_on_sim_base(reader, &controls, settings);
        let mut arm = Tripping {
            trip_after: 300,
            tripped: false,
            recoveries: 0,
            cycles: 0,
        };
        let stopper = {
            let controls = controls.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(900));
                controls.shutdown.store(true, Ordering::Release);
            })
        };
        let observer = {
            let mut reports = reports.clone();
            let controls = controls.clone();
            std::thread::spawn(move || {
                let mut seen = Vec::new();
                let until = Instant::now() + Duration::from_secs(4);
                while Instant::now() < until {
                    if let Some(r) = reports.read() {
                        if seen.last() != Some(&r.safety) {
                            seen.push(r.safety);
                        }
                        if r.safety == SafetyState::Done {
                            break;
                        }
                    }
                    let _ = controls.arm();
                    std::thread::sleep(Duration::from_micros(200));
                }
                seen
            })
        };
        let started = Instant::now();
        let result = run(&mut arm, &mut l, Duration::from_millis(1));
        stopper.join().unwrap();
        let seen = observer.join().unwrap();
        use crate::robot::safety::Cause;
        // Active, stopped by the reflex, active again after the recovery,
        // then the shutdown.
        let pos = |s: SafetyState| seen.iter().position(|x| *x == s);
        let fault = pos(SafetyState::Stopped(Cause::ArmFault)).expect("never stopped for the reflex");
        assert!(pos(SafetyState::Active).is_some_and(|a| a < fault), "{seen:?}");
        assert!(
            seen[fault..].contains(&SafetyState::Active),
            "not active again: {seen:?}"
        );
        assert!(seen.contains(&SafetyState::ShuttingDown), "{seen:?}");
        assert_eq!(result, Ok(()));
        assert_eq!(arm.recoveries, 1);
        assert!(arm.tripped);
        // It finished on the shutdown: at rest, the loop done.
        let r = reports.read().unwrap();
        assert_eq!(r.safety, SafetyState::Done);
        assert_eq!(r.twist, [0.0; 3]);
        assert_eq!(r.recoveries, 1);
        assert!(started.elapsed() < Duration::from_secs(5));
    }
}
