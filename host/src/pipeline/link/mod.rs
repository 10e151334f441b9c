//! The serial link to the Touch Board, on a thread of its own (serialport
//! is blocking) that feeds the tokio side through a channel.
//!
//! The thread opens the port, reads with a short timeout, writes queued
//! commands, and treats a read error, end of stream or a silent heartbeat
//! period as a disconnect: it closes the port, waits (doubling back-off),
//! and opens again, by path (a udev symlink such as /dev/mocas-touchboard
//! follows a renamed port) or by USB id.

pub mod flash;
pub mod ports;

use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// A command as the bytes of its frame, ready for [`Link::send`] (or any
/// serial port).
pub fn command_frame(command: &mocas_protocol::Command) -> Vec<u8> {
    let mut out = [0u8; mocas_protocol::MAX_COMMAND_FRAME_LEN];
    let n = mocas_protocol::encode_command_frame(command, &mut out);
    out[..n].to_vec()
}

/// Which port to open.
#[derive(Clone, Debug, PartialEq)]
pub enum PortSpec {
    /// A device path (resolved again at every reconnect).
    Path(String),
    /// The first serial port with the Touch Board's USB vendor id.
    TouchBoard,
}

/// Link settings.
#[derive(Clone, Debug)]
pub struct LinkSettings {
    /// The port.
    pub port: PortSpec,
    /// Baud rate.
    pub baud: u32,
    /// Silence that counts as a disconnect.
    pub heartbeat_timeout: Duration,
    /// First reconnect delay.
    pub backoff: Duration,
    /// Longest reconnect delay.
    pub max_backoff: Duration,
}

/// Why the link closed its port.
#[derive(Debug, thiserror::Error)]
pub enum DisconnectReason {
    /// The link was shut down on purpose ([`Link`] dropped).
    #[error("stopped")]
    Stopped,
    /// The port reported end of stream (the device went away).
    #[error("end of stream")]
    EndOfStream,
    /// No byte arrived for the heartbeat timeout.
    #[error("no data for {} ms", .0.as_millis())]
    Silent(Duration),
    /// Reading the port failed (its error is in the message, so not the
    /// `source()`: a chain printed with `{:#}` says it once).
    #[error("read: {0}")]
    Read(std::io::Error),
}

/// What the link thread reports.
#[derive(Debug)]
pub enum LinkEvent {
    /// A port is open.
    Connected {
        /// Its path.
        path: String,
    },
    /// Bytes and the time they were read.
    Bytes(Vec<u8>, Instant),
    /// The port was closed.
    Disconnected {
        /// Why.
        reason: DisconnectReason,
    },
}

/// A running link thread.
pub struct Link {
    commands: std::sync::mpsc::Sender<Vec<u8>>,
    stop: Arc<AtomicBool>,
    last_error: Arc<Mutex<Option<String>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Link {
    /// Starts the link thread; events arrive on `events`.
    pub fn spawn(settings: LinkSettings, events: mpsc::Sender<LinkEvent>) -> Link {
        let (commands, command_rx) = std::sync::mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let last_error = Arc::new(Mutex::new(None));
        let errors = last_error.clone();
        let thread = std::thread::Builder::new()
            .name("mocas-link".into())
            .spawn(move || run(settings, events, command_rx, flag, errors))
            .expect("spawn the link thread");
        Link {
            commands,
            stop,
            last_error,
            thread: Some(thread),
        }
    }

    /// Queues bytes for the device (sent while a port is open).
    pub fn send(&self, bytes: Vec<u8>) {
        let _ = self.commands.send(bytes);
    }

    /// Why the port could not be opened the last time it was tried (with a
    /// hint), or `None` once it is open.
    pub fn last_error(&self) -> Option<String> {
        self.last_error.lock().ok().and_then(|e| e.clone())
    }

    /// A handle that queues bytes, for other tasks.
    pub fn sender(&self) -> std::sync::mpsc::Sender<Vec<u8>> {
        self.commands.clone()
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn resolve(spec: &PortSpec) -> Option<String> {
    match spec {
        PortSpec::Path(p) => std::path::Path::new(p).exists().then(|| p.clone()),
        PortSpec::TouchBoard => ports::list().into_iter().find(|p| p.touch_board).map(|p| p.path),
    }
}

/// Sleeps for `d`, waking early when the link is stopped, so that a long
/// back-off never delays a shutdown.
fn pause(stop: &AtomicBool, d: Duration) {
    let until = Instant::now() + d;
    while !stop.load(Ordering::SeqCst) {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        std::thread::sleep(left.min(Duration::from_millis(10)));
    }
}

/// What went wrong opening `path`, with what usually fixes it.
pub fn describe_open_error(path: &str, error: &serialport::Error) -> String {
    let hint = match error.kind() {
        serialport::ErrorKind::Io(ErrorKind::PermissionDenied) => {
            " (hint: add your user to the `dialout` group — `sudo usermod -aG dialout $USER`, then log in again — \
             or install the udev rule of docs/flashing.md)"
        }
        serialport::ErrorKind::NoDevice | serialport::ErrorKind::Io(ErrorKind::NotFound) => {
            " (hint: `mocas devices` lists the serial ports)"
        }
        _ => "",
    };
    format!("cannot open {path}: {error}{hint}")
}

/// Records an open failure: logged at the default level when it is new,
/// kept for [`Link::last_error`].
fn note_error(last: &Mutex<Option<String>>, message: String) {
    if let Ok(mut slot) = last.lock() {
        if slot.as_deref() != Some(message.as_str()) {
            tracing::warn!("{message}; retrying");
            *slot = Some(message);
        }
    }
}

fn run(
    settings: LinkSettings,
    events: mpsc::Sender<LinkEvent>,
    commands: std::sync::mpsc::Receiver<Vec<u8>>,
    stop: Arc<AtomicBool>,
    last_error: Arc<Mutex<Option<String>>>,
) {
    let mut backoff = settings.backoff;
    let mut buf = vec![0u8; 4096];
    while !stop.load(Ordering::SeqCst) {
        let Some(path) = resolve(&settings.port) else {
            note_error(
                &last_error,
                match &settings.port {
                    PortSpec::Path(p) => {
                        format!("cannot open {p}: no such device (hint: `mocas devices` lists the serial ports)")
                    }
                    PortSpec::TouchBoard => "no Touch Board (USB 2A6E:8003) is plugged in".to_string(),
                },
            );
            pause(&stop, backoff);
            backoff = (backoff * 2).min(settings.max_backoff);
            continue;
        };
        let port = serialport::new(&path, settings.baud)
            .timeout(Duration::from_millis(5))
            .open_native();
        let mut port = match port {
            Ok(p) => p,
            Err(e) => {
                note_error(&last_error, describe_open_error(&path, &e));
                pause(&stop, backoff);
                backoff = (backoff * 2).min(settings.max_backoff);
                continue;
            }
        };
        if let Ok(mut slot) = last_error.lock() {
            *slot = None;
        }
        // Stale commands from before the disconnect are not for this board.
        while commands.try_recv().is_ok() {}
        if events
            .blocking_send(LinkEvent::Connected { path: path.clone() })
            .is_err()
        {
            return;
        }
        let mut last_byte = Instant::now();
        let reason = loop {
            if stop.load(Ordering::SeqCst) {
                break DisconnectReason::Stopped;
            }
            while let Ok(bytes) = commands.try_recv() {
                if let Err(e) = port.write_all(&bytes) {
                    tracing::warn!("write to {path}: {e}");
                }
            }
            match port.read(&mut buf) {
                Ok(0) => break DisconnectReason::EndOfStream,
                Ok(n) => {
                    let now = Instant::now();
                    last_byte = now;
                    if events.blocking_send(LinkEvent::Bytes(buf[..n].to_vec(), now)).is_err() {
                        return;
                    }
                }
                Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::WouldBlock => {
                    if last_byte.elapsed() > settings.heartbeat_timeout {
                        break DisconnectReason::Silent(settings.heartbeat_timeout);
                    }
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => break DisconnectReason::Read(e),
            }
        };
        drop(port);
        if events.blocking_send(LinkEvent::Disconnected { reason }).is_err() {
            return;
        }
        backoff = settings.backoff;
        pause(&stop, backoff);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_errors_carry_a_hint() {
        let denied = serialport::Error::new(
            serialport::ErrorKind::Io(ErrorKind::PermissionDenied),
            "Permission denied",
        );
        let text = describe_open_error("/dev/ttyACM0", &denied);
        assert!(text.contains("/dev/ttyACM0") && text.contains("Permission denied") && text.contains("dialout"));
        let gone = serialport::Error::new(serialport::ErrorKind::NoDevice, "gone");
        assert!(describe_open_error("/dev/x", &gone).contains("mocas devices"));
    }

    #[test]
    fn disconnect_reasons_read_as_before() {
        assert_eq!(DisconnectReason::Stopped.to_string(), "stopped");
        assert_eq!(DisconnectReason::EndOfStream.to_string(), "end of stream");
        assert_eq!(
            DisconnectReason::Silent(Duration::from_millis(500)).to_string(),
            "no data for 500 ms"
        );
        let read = DisconnectReason::Read(std::io::Error::other("broken"));
        assert_eq!(read.to_string(), "read: broken");
        assert_eq!(format!("{:#}", anyhow::Error::new(read)), "read: broken");
    }
}
