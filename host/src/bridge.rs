//! Wiring: link thread → decoding task → tactile state → controller feed.

use crate::config::Config;
use crate::control::{self, admittance::BaseAdmittance, ControlOutput, Controller, FeedSettings};
use crate::frames::{FrameDecoder, Notice};
use crate::geometry::WrenchMap;
use crate::link::{Link, LinkEvent, LinkSettings, PortSpec};
use crate::output::record::{now_ns, Recorder};
use crate::tactile::TactileState;
use mocas_protocol::Command;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{broadcast, mpsc, watch};
use tokio::task::JoinHandle;

/// A running bridge.
pub struct Bridge {
    /// The latest tactile sample and health.
    pub tactile: watch::Receiver<TactileState>,
    /// The latest controller output.
    pub control: watch::Receiver<ControlOutput>,
    /// Hellos, events and compatibility notices from the device.
    pub notices: broadcast::Sender<Notice>,
    link: Link,
    tasks: Vec<JoinHandle<()>>,
    recorder: Arc<Mutex<Option<Recorder>>>,
}

/// Encodes a command frame.
pub fn command_frame(command: &Command) -> Vec<u8> {
    let mut out = [0u8; mocas_protocol::MAX_COMMAND_FRAME_LEN];
    let n = mocas_protocol::encode_frame(command, &mut out).expect("every command fits its frame");
    out[..n].to_vec()
}

impl Bridge {
    /// Starts the link on `port` and the tasks behind it, with the base
    /// admittance as the controller.
    pub fn start(config: &Config, port: PortSpec) -> Bridge {
        let controller = Box::new(BaseAdmittance::new(config.controller.admittance.clone()));
        Bridge::start_with(config, port, controller)
    }

    /// Starts the bridge with any controller.
    pub fn start_with(config: &Config, port: PortSpec, controller: Box<dyn Controller>) -> Bridge {
        Bridge::start_recording(config, port, controller, None)
    }

    /// Starts the bridge with any controller, recording to `recorder`.
    pub fn start_recording(
        config: &Config,
        port: PortSpec,
        controller: Box<dyn Controller>,
        recorder: Option<Recorder>,
    ) -> Bridge {
        let recorder = Arc::new(Mutex::new(recorder));
        let record = recorder.clone();
        let (events_tx, mut events) = mpsc::channel::<LinkEvent>(1024);
        let link = Link::spawn(
            LinkSettings {
                port,
                baud: config.link.baud,
                heartbeat_timeout: Duration::from_millis(config.link.heartbeat_timeout_ms),
                backoff: Duration::from_millis(config.link.backoff_ms),
                max_backoff: Duration::from_millis(config.link.max_backoff_ms),
            },
            events_tx,
        );
        let (state_tx, tactile) = watch::channel(TactileState::default());
        let (notices, _) = broadcast::channel(64);
        let mut decoder = FrameDecoder::new(config.calibration.clone(), WrenchMap::new(&config.geometry));
        let commands = link.sender();
        let notice_tx = notices.clone();
        let decode = tokio::spawn(async move {
            let mut last_health_s = 0;
            let mut event_log = crate::output::log::RateLimit::default();
            while let Some(event) = events.recv().await {
                match event {
                    LinkEvent::Connected { path } => {
                        tracing::info!("connected to {path}");
                        decoder.reset_stream();
                        let h = decoder.health_mut();
                        h.link_up = true;
                        h.connects += 1;
                        // Whatever the board said at boot is long gone.
                        let _ = commands.send(command_frame(&Command::RequestInfo));
                    }
                    LinkEvent::Disconnected { reason } => {
                        if reason == crate::link::STOPPED {
                            tracing::debug!("link closed");
                        } else {
                            tracing::warn!("link down: {reason}");
                        }
                        decoder.health_mut().link_up = false;
                        decoder.health_mut().frame_rate_hz = 0.0;
                    }
                    LinkEvent::Bytes(bytes, at) => {
                        let mut samples = Vec::new();
                        decoder.feed(
                            &bytes,
                            at,
                            |s| samples.push(s),
                            |n| {
                                log_notice(&n, &mut event_log);
                                let _ = notice_tx.send(n);
                            },
                        );
                        let health = decoder.health().clone();
                        if let Ok(mut guard) = record.lock() {
                            if let Some(r) = guard.as_mut() {
                                let t = now_ns();
                                let mut ok = r.raw(t, &bytes).is_ok();
                                for s in &samples {
                                    ok &= r.sample(t, s).is_ok();
                                }
                                if t / 1_000_000_000 != last_health_s {
                                    last_health_s = t / 1_000_000_000;
                                    ok &= r.health(t, &health).is_ok();
                                }
                                if !ok {
                                    tracing::error!("recording failed; stopping it");
                                    *guard = None;
                                }
                            }
                        }
                        let newest = samples.pop();
                        state_tx.send_modify(|state| {
                            if newest.is_some() {
                                state.sample = newest;
                            }
                            state.health = health;
                        });
                        continue;
                    }
                }
                let health = decoder.health().clone();
                state_tx.send_modify(|state| state.health = health);
            }
        });
        let (control_tx, control) = watch::channel(ControlOutput::default());
        let settings = FeedSettings {
            period: Duration::from_secs_f64(1.0 / config.controller.rate_hz),
            staleness: Duration::from_secs_f64(config.controller.staleness_ms / 1000.0),
        };
        let feed = tokio::spawn(control::run_feed(controller, tactile.clone(), control_tx, settings));
        let mut tasks = vec![decode, feed];
        if recorder.lock().map(|g| g.is_some()).unwrap_or(false) {
            let mut rx = control.clone();
            let record = recorder.clone();
            tasks.push(tokio::spawn(async move {
                let mut tick = tokio::time::interval(Duration::from_millis(10));
                loop {
                    tick.tick().await;
                    if rx.has_changed().is_err() {
                        break;
                    }
                    let out = rx.borrow_and_update().clone();
                    if let Ok(mut guard) = record.lock() {
                        if let Some(r) = guard.as_mut() {
                            // tick: a failure of the writer thread shows even when
                            // the link is down and nothing else is written.
                            if let Err(e) = r.control(now_ns(), &out).and_then(|()| r.tick()) {
                                tracing::error!("recording failed ({e}); stopping it");
                                *guard = None;
                            }
                        }
                    }
                }
            }));
        }
        Bridge {
            tactile,
            control,
            notices,
            link,
            tasks,
            recorder,
        }
    }

    /// Why the port could not be opened, if it is not open.
    pub fn link_error(&self) -> Option<String> {
        self.link.last_error()
    }

    /// Sends a command to the device.
    pub fn send(&self, command: &Command) {
        self.link.send(command_frame(command));
    }

    /// Stops everything.
    pub async fn shutdown(self) {
        let Bridge {
            link, tasks, recorder, ..
        } = self;
        drop(link);
        for t in tasks {
            t.abort();
            let _ = t.await;
        }
        let taken = recorder.lock().ok().and_then(|mut g| g.take());
        if let Some(r) = taken {
            if let Err(e) = r.finish() {
                tracing::error!("recording: {e}");
            }
        }
    }
}

fn log_notice(notice: &Notice, events: &mut crate::output::log::RateLimit) {
    match notice {
        Notice::Hello(info) => tracing::info!(
            "device: protocol {}, firmware {}.{}.{}, {} electrodes, {} µs period",
            info.protocol_version,
            info.firmware_version.major,
            info.firmware_version.minor,
            info.firmware_version.patch,
            info.electrode_count,
            info.sample_period_us
        ),
        Notice::Incompatible {
            protocol_version,
            schema_hash,
        } => tracing::error!(
            "device speaks protocol {protocol_version} (schema {schema_hash:#010x}); this bridge speaks {} ({:#010x}): \
             ignoring its samples until it is reflashed",
            mocas_protocol::PROTOCOL_VERSION,
            mocas_protocol::SCHEMA_HASH
        ),
        Notice::Event(e) => {
            let text = format!("{e:?}");
            let kind = text.split([' ', '{', '(']).next().unwrap_or_default();
            match events.admit(kind, std::time::Instant::now()) {
                crate::output::log::Verdict::Log { suppressed: 0 } => tracing::info!("device event: {text}"),
                crate::output::log::Verdict::Log { suppressed } => {
                    tracing::info!("device event: {text} ({suppressed} more {kind} events not logged)")
                }
                crate::output::log::Verdict::Suppress => {}
            }
        }
    }
}
