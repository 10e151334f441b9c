//! The controller feed: a task at a fixed rate that reads the latest
//! tactile sample and runs a controller, with the fail-safe around it.
//!
//! If the newest sample is older than the staleness limit by the device's
//! clock (when the board took it, not when the host read it), has no known
//! age, is flagged invalid, or the link is down or the device unchecked
//! (no compatible hello), the output is marked stale and the base is
//! stopped: a plain controller's command is zero, a robot's base ramps down
//! at its deceleration (`Controller::stale_step`). The controllers themselves (a plain base admittance
//! here; the whole-body ones plug in the same way) only ever see fresh data.

pub mod admittance;
pub mod whole_body;

use crate::tactile::{TactileState, Wrench, TAXELS};
use serde::Serialize;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// What a controller gets each period.
#[derive(Clone, Debug)]
pub struct ControlInput {
    /// The base wrench from the cover.
    pub wrench: Wrench,
    /// Per-taxel forces.
    pub forces_n: [f64; TAXELS],
    /// Age of the sample when the step began, by the device's clock.
    pub age: Duration,
}

/// What a controller commands.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ControlOutput {
    /// Base velocity (x, y in m/s; yaw in rad/s), base frame.
    pub base_velocity: [f64; 3],
    /// Arm joint torques, N·m, when the controller drives the arm.
    pub arm_torque: Option<[f64; 7]>,
    /// The tactile input was stale or missing: the base is commanded to
    /// stop.
    pub stale: bool,
    /// Control steps so far.
    pub step: u64,
    /// Sequence number of the sample this output acted on (`None` when
    /// stale).
    pub sequence: Option<u32>,
    /// Device time of that sample, µs (wrapping).
    pub device_time_us: Option<u32>,
    /// Its age when the step ran, by the device's clock, ms.
    pub data_age_ms: Option<f64>,
    /// Taxels not healthy (bit i: taxel i): their sides are blind.
    pub blind_taxels: u16,
    /// The base velocity was limited to the blind speed towards a blind
    /// side.
    pub blind_limited: bool,
    /// When the step ran.
    #[serde(skip)]
    pub at: Option<Instant>,
}

/// A controller the feed can run.
pub trait Controller: Send {
    /// A short name for logs.
    fn name(&self) -> &'static str;
    /// One control period with fresh tactile input.
    fn step(&mut self, input: &ControlInput, dt: f64) -> ControlOutput;
    /// The input went stale: stop the base and forget any motion state, so
    /// that fresh data later starts from rest.
    fn halt(&mut self);
    /// One control period with stale input. By default [`Controller::halt`]
    /// and a zero command; a controller driving a robot instead ramps its
    /// base down at the base's deceleration (a real base cannot stop in one
    /// step, and must not be told to).
    fn stale_step(&mut self, dt: f64) -> ControlOutput {
        let _ = dt;
        self.halt();
        ControlOutput::default()
    }
}

/// Feed settings.
#[derive(Clone, Copy, Debug)]
pub struct FeedSettings {
    /// Control period.
    pub period: Duration,
    /// Samples older than this are stale.
    pub staleness: Duration,
    /// The base's speed towards a side with an unhealthy taxel (`None`: no
    /// limit).
    pub blind: Option<crate::cover::BlindLimit>,
}

/// Added to every sample's age before it is judged. The clock map places a
/// sample at its device time plus the smallest delay it has seen from the
/// board, so the link's own minimum latency is invisible to it and every
/// age would come out short by it. Counting 1 ms against each sample keeps
/// the judgement on the safe side for any link whose minimum latency is
/// below that: USB full speed moves bulk data in 1 ms frames, a
/// pseudo-terminal in tens of µs, USART1 a 30-byte frame in 0.3 ms at
/// 1 Mbaud.
pub const UNSEEN_LINK_LATENCY: Duration = Duration::from_millis(1);

/// One step of the fail-safe logic, separate from the timer so that it can
/// be tested directly.
pub fn feed_step(
    controller: &mut dyn Controller,
    state: &TactileState,
    settings: &FeedSettings,
    now: Instant,
    step: u64,
) -> ControlOutput {
    let usable = state.health.link_up && !state.health.incompatible && !state.health.awaiting_hello;
    let fresh = state.sample.as_ref().filter(|s| usable && !s.invalid).and_then(|s| {
        let age = s.age(now)? + UNSEEN_LINK_LATENCY;
        (age <= settings.staleness).then_some((s, age))
    });
    let mut out = match fresh {
        Some((sample, age)) => {
            let input = ControlInput {
                wrench: sample.wrench,
                forces_n: sample.forces_n,
                age,
            };
            let mut out = controller.step(&input, settings.period.as_secs_f64());
            out.stale = false;
            out.sequence = Some(sample.sequence);
            out.device_time_us = Some(sample.device_time_us);
            out.data_age_ms = Some(age.as_secs_f64() * 1000.0);
            out
        }
        _ => {
            let mut out = controller.stale_step(settings.period.as_secs_f64());
            out.stale = true;
            out.sequence = None;
            out.device_time_us = None;
            out.data_age_ms = None;
            out
        }
    };
    // Degraded coverage: towards a side whose taxel is not healthy the base
    // moves at the blind speed at most (docs/host.md).
    out.blind_taxels = state.health.cover.blind;
    if let Some(limit) = &settings.blind {
        out.blind_limited = limit.apply(&mut out.base_velocity, out.blind_taxels);
    }
    out.step = step;
    out.at = Some(now);
    out
}

/// The shortest control period the feed runs at; a shorter one (down to
/// zero, which would panic the timer) is raised to it.
pub const MIN_PERIOD: Duration = Duration::from_micros(100);
/// The longest control period the feed runs at (a longer one, up to
/// `Duration::MAX`, would overflow the timer's arithmetic).
pub const MAX_PERIOD: Duration = Duration::from_secs(3600);

/// Runs `controller` every `settings.period` until `tactile` closes;
/// publishes each output on `output`.
pub async fn run_feed(
    mut controller: Box<dyn Controller>,
    tactile: watch::Receiver<TactileState>,
    output: &watch::Sender<ControlOutput>,
    settings: FeedSettings,
) {
    let period = settings.period.clamp(MIN_PERIOD, MAX_PERIOD);
    if period != settings.period {
        tracing::warn!(
            "controller period {:?} is outside {MIN_PERIOD:?}..={MAX_PERIOD:?}; running at {period:?}",
            settings.period
        );
    }
    let settings = FeedSettings { period, ..settings };
    let mut interval = tokio::time::interval(settings.period);
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut step = 0u64;
    loop {
        interval.tick().await;
        if tactile.has_changed().is_err() {
            break;
        }
        let state = tactile.borrow().clone();
        let out = feed_step(controller.as_mut(), &state, &settings, Instant::now(), step);
        step += 1;
        if output.send(out).is_err() {
            break;
        }
    }
    tracing::debug!("controller {} stopped after {step} steps", controller.name());
}
