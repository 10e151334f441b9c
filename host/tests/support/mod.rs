//! A fake Touch Board written from docs/protocol.md alone: its own COBS,
//! CRC-16/IBM-3740 and postcard varint encoding (nothing from
//! mocas-protocol or mocas-firmware), on a pseudo-terminal the bridge opens
//! as a serial port. It checks our decoder against the spec, and lets tests
//! do what a real board rarely does on cue: stall, send old samples, step
//! its counters back, never say hello, flood events.
#![allow(dead_code)]

use serialport::{SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// CRC-16/IBM-3740: poly 0x1021, init 0xFFFF, no reflection, xorout 0
/// (docs/protocol.md, "Frames", item 2).
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Consistent Overhead Byte Stuffing of `data` (no delimiters).
pub fn cobs(data: &[u8]) -> Vec<u8> {
    let mut out = vec![0];
    let mut code_at = 0;
    let mut code = 1u8;
    for &b in data {
        if b == 0 {
            out[code_at] = code;
            code_at = out.len();
            out.push(0);
            code = 1;
        } else {
            out.push(b);
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = out.len();
                out.push(0);
                code = 1;
            }
        }
    }
    out[code_at] = code;
    out
}

/// `0x00 | COBS(payload | crc_lo crc_hi) | 0x00`.
pub fn frame(payload: &[u8]) -> Vec<u8> {
    let mut body = payload.to_vec();
    body.extend_from_slice(&crc16(payload).to_le_bytes());
    let mut out = vec![0];
    out.extend(cobs(&body));
    out.push(0);
    out
}

/// Unsigned LEB128 (postcard's u16/u32).
pub fn varint(out: &mut Vec<u8>, mut v: u32) {
    loop {
        let b = (v & 0x7F) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

/// Zigzag then varint (postcard's i16).
pub fn zigzag(out: &mut Vec<u8>, v: i16) {
    varint(out, u32::from(((v << 1) ^ (v >> 15)) as u16));
}

/// One sample's fields (docs/protocol.md, `Sample`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FakeSample {
    pub sequence: u32,
    pub timestamp_us: u32,
    pub status: u16,
    pub dropped_frames: u32,
    pub deltas: [i16; 12],
}

/// `DeviceMessage::Sample` (variant 1).
pub fn sample_payload(s: &FakeSample) -> Vec<u8> {
    let mut p = vec![1];
    varint(&mut p, s.sequence);
    varint(&mut p, s.timestamp_us);
    varint(&mut p, u32::from(s.status));
    varint(&mut p, s.dropped_frames);
    for d in s.deltas {
        zigzag(&mut p, d);
    }
    p
}

/// Protocol version 2, schema hash 0xbd05a4df (docs/protocol.md,
/// "Versioning").
pub const PROTOCOL_VERSION: u16 = 2;
pub const SCHEMA_HASH: u32 = 0xbd05_a4df;

/// `DeviceMessage::Hello` (variant 0) with the given version and hash.
pub fn hello_payload(protocol_version: u16, schema_hash: u32) -> Vec<u8> {
    let mut p = vec![0];
    varint(&mut p, u32::from(protocol_version));
    varint(&mut p, schema_hash);
    p.extend_from_slice(&[0, 3, 1]); // firmware 0.3.1
    p.push(12); // electrodes
    varint(&mut p, 1000); // sample period, µs
    p.push(0); // filter shift
               // SensorConfig: afe1, afe2, ecr, auto_config, usl, lsl, target_level.
    p.extend_from_slice(&[0x10, 0x24, 0x4C, 0x0B, 200, 130, 180]);
    p.extend_from_slice(&[16; 12]); // cdc
    p.extend_from_slice(&[1; 6]); // cdt
    varint(&mut p, 0); // out_of_range: every electrode configured
    p
}

/// `DeviceMessage::Event(Boot { cause })` (variant 2, event 0).
pub fn boot_payload(cause: u8) -> Vec<u8> {
    vec![2, 0, cause]
}

/// `DeviceMessage::Event(BusFault { fault, consecutive })` (event 1).
pub fn bus_fault_payload(fault: u8, consecutive: u16) -> Vec<u8> {
    let mut p = vec![2, 1, fault];
    varint(&mut p, u32::from(consecutive));
    p
}

/// `DeviceMessage::Event(CommandLinkErrors { total })` (event 7).
pub fn command_link_errors_payload(total: u16) -> Vec<u8> {
    let mut p = vec![2, 7];
    varint(&mut p, u32::from(total));
    p
}

/// What the streaming thread does.
#[derive(Clone, Debug)]
pub struct Behaviour {
    /// Send a sample every period.
    pub streaming: bool,
    /// Hold samples instead of sending them (a stalled transport); they go
    /// out in one burst when this is cleared.
    pub holding: bool,
    /// Answer RequestInfo with a hello.
    pub answer_hello: bool,
    /// Protocol version and schema hash in the hello.
    pub version: (u16, u32),
    /// Deltas of the next samples.
    pub deltas: [i16; 12],
    /// Added to the dropped-frames counter the board reports.
    pub dropped_bias: i64,
    /// Frames sent per period, oldest first, from the queue that holding
    /// filled (a transport that catches up at this multiple of real time).
    pub drain_per_period: usize,
    /// Added (wrapping) to the board's clock.
    pub clock_shift_us: u32,
}

impl Default for Behaviour {
    fn default() -> Self {
        Behaviour {
            streaming: true,
            holding: false,
            answer_hello: true,
            version: (PROTOCOL_VERSION, SCHEMA_HASH),
            deltas: [0; 12],
            dropped_bias: 0,
            drain_per_period: usize::MAX,
            clock_shift_us: 0,
        }
    }
}

struct Shared {
    behaviour: Behaviour,
    /// Frames to send before the next sample.
    inject: VecDeque<Vec<u8>>,
    held: VecDeque<Vec<u8>>,
    /// Every sample taken: its fields and the host time it was taken.
    taken: Vec<(FakeSample, Instant)>,
    requests: u32,
    sequence: u32,
    dropped: u32,
}

/// A fake board on a pseudo-terminal, streaming at 1 kHz with its clock
/// running from `epoch` (so a test knows when each sample was taken).
pub struct FakeBoard {
    path: String,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    epoch: Instant,
    clock_base_us: u32,
    _slave: TTYPort,
}

impl FakeBoard {
    /// Starts the board. Its clock reads `clock_base_us` at start.
    pub fn start(behaviour: Behaviour, clock_base_us: u32) -> FakeBoard {
        let (mut master, slave) = TTYPort::pair().expect("pseudo-terminal");
        let path = slave.name().expect("pty name");
        master.set_timeout(Duration::from_millis(0)).unwrap();
        let mut reader = master.try_clone_native().unwrap();
        reader.set_timeout(Duration::from_millis(20)).unwrap();
        let shared = Arc::new(Mutex::new(Shared {
            behaviour,
            inject: VecDeque::new(),
            held: VecDeque::new(),
            taken: Vec::new(),
            requests: 0,
            sequence: 0,
            dropped: 0,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let epoch = Instant::now();
        let (s1, t1) = (shared.clone(), stop.clone());
        let rx = std::thread::spawn(move || {
            let mut buf = [0u8; 256];
            let mut pending = Vec::new();
            while !t1.load(Ordering::SeqCst) {
                match reader.read(&mut buf) {
                    Ok(n) if n > 0 => pending.extend_from_slice(&buf[..n]),
                    Ok(_) => {}
                    Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::WouldBlock => {}
                    Err(_) => std::thread::sleep(Duration::from_millis(20)),
                }
                // Command frames: RequestInfo is the payload [0].
                while let Some(end) = pending.iter().position(|&b| b == 0) {
                    let body: Vec<u8> = pending.drain(..=end).collect();
                    let body = &body[..body.len() - 1];
                    // COBS of [0x00, crc_lo, crc_hi]: 01 03 lo hi.
                    if body.len() == 4 && body[0] == 1 && body[1] == 3 {
                        let crc = crc16(&[0]).to_le_bytes();
                        if body[2..] == crc {
                            let mut s = s1.lock().unwrap();
                            s.requests += 1;
                            if s.behaviour.answer_hello {
                                let (v, h) = s.behaviour.version;
                                s.inject.push_back(frame(&hello_payload(v, h)));
                            }
                        }
                    }
                }
            }
        });
        let (s2, t2) = (shared.clone(), stop.clone());
        let tx = std::thread::spawn(move || {
            let mut next = Instant::now();
            while !t2.load(Ordering::SeqCst) {
                next += Duration::from_millis(1);
                let now = Instant::now();
                if next > now {
                    std::thread::sleep(next - now);
                } else if now - next > Duration::from_millis(50) {
                    // Far behind (a loaded machine): a real board's timer
                    // does not replay missed periods either.
                    next = now;
                }
                let mut out = Vec::new();
                {
                    let mut s = s2.lock().unwrap();
                    while let Some(f) = s.inject.pop_front() {
                        out.extend(f);
                    }
                    if s.behaviour.streaming {
                        let at = Instant::now();
                        let sample = FakeSample {
                            sequence: s.sequence,
                            timestamp_us: clock_base_us
                                .wrapping_add((at - epoch).as_micros() as u32)
                                .wrapping_add(s.behaviour.clock_shift_us),
                            status: 0,
                            dropped_frames: (i64::from(s.dropped) + s.behaviour.dropped_bias) as u32,
                            deltas: s.behaviour.deltas,
                        };
                        s.sequence = s.sequence.wrapping_add(1);
                        s.taken.push((sample, at));
                        s.held.push_back(frame(&sample_payload(&sample)));
                    }
                    if !s.behaviour.holding {
                        let n = s.behaviour.drain_per_period.min(s.held.len());
                        for f in s.held.drain(..n) {
                            out.extend(f);
                        }
                    }
                }
                if !out.is_empty() {
                    write_all_patiently(&mut master, &out, &t2);
                }
            }
        });
        FakeBoard {
            path,
            shared,
            stop,
            threads: vec![rx, tx],
            epoch,
            clock_base_us,
            _slave: slave,
        }
    }

    /// The device path the bridge opens.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Changes what the board does.
    pub fn behave(&self, f: impl FnOnce(&mut Behaviour)) {
        f(&mut self.shared.lock().unwrap().behaviour);
    }

    /// Frames to send before the next sample.
    pub fn inject(&self, payload: &[u8]) {
        self.shared.lock().unwrap().inject.push_back(frame(payload));
    }

    /// Several frames sent together, before the next sample.
    pub fn inject_many(&self, payloads: impl IntoIterator<Item = Vec<u8>>) {
        let mut all = Vec::new();
        for p in payloads {
            all.extend(frame(&p));
        }
        self.shared.lock().unwrap().inject.push_back(all);
    }

    /// The board resets: sequence, drop counter and clock start again from
    /// zero; with `announce`, it sends a Boot event and a hello first (as
    /// the firmware does), otherwise the Boot event is lost.
    pub fn reboot(&self, announce: bool) {
        let mut s = self.shared.lock().unwrap();
        let now = self
            .clock_base_us
            .wrapping_add(Instant::now().saturating_duration_since(self.epoch).as_micros() as u32);
        s.behaviour.clock_shift_us = 0u32.wrapping_sub(now);
        s.sequence = 0;
        s.dropped = 0;
        s.held.clear();
        if announce {
            let (v, h) = s.behaviour.version;
            let mut f = frame(&boot_payload(3));
            f.extend(frame(&hello_payload(v, h)));
            s.inject.push_back(f);
        }
    }

    /// RequestInfo commands received.
    pub fn requests(&self) -> u32 {
        self.shared.lock().unwrap().requests
    }

    /// Next sequence number and the device clock now.
    pub fn now(&self) -> (u32, u32) {
        let s = self.shared.lock().unwrap();
        (s.sequence, self.device_time(Instant::now()))
    }

    /// The device clock at host time `at`.
    pub fn device_time(&self, at: Instant) -> u32 {
        self.clock_base_us
            .wrapping_add(at.saturating_duration_since(self.epoch).as_micros() as u32)
    }

    /// When the sample stamped `timestamp_us` was taken (host time), if
    /// this board took it.
    pub fn taken_at(&self, sequence: u32, timestamp_us: u32) -> Option<Instant> {
        let s = self.shared.lock().unwrap();
        s.taken
            .iter()
            .rev()
            .find(|(x, _)| x.sequence == sequence && x.timestamp_us == timestamp_us)
            .map(|(_, at)| *at)
    }

    /// The host time of device time `timestamp_us` on this board's clock
    /// (for stamps it made up, such as old samples).
    pub fn host_time_of(&self, timestamp_us: u32) -> Instant {
        let us = timestamp_us.wrapping_sub(self.clock_base_us);
        self.epoch + Duration::from_micros(u64::from(us))
    }
}

fn write_all_patiently(port: &mut TTYPort, mut bytes: &[u8], stop: &AtomicBool) {
    while !bytes.is_empty() && !stop.load(Ordering::SeqCst) {
        match port.write(bytes) {
            Ok(0) => std::thread::sleep(Duration::from_micros(200)),
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::TimedOut => {
                std::thread::sleep(Duration::from_micros(200))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

impl Drop for FakeBoard {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Polls `ok` on the bridge's tactile state until it holds or `limit`
/// passes.
pub async fn wait_until(
    bridge: &mocas_host::bridge::Bridge,
    limit: Duration,
    what: &str,
    mut ok: impl FnMut(&mocas_host::pipeline::tactile::TactileState) -> bool,
) {
    let start = Instant::now();
    while start.elapsed() < limit {
        if ok(&bridge.tactile.borrow()) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    panic!("{what} within {limit:?}; health {:?}", bridge.tactile.borrow().health);
}

/// Every controller output, as published (a watcher task).
pub fn collect_outputs(
    bridge: &mocas_host::bridge::Bridge,
) -> (
    Arc<Mutex<Vec<mocas_host::control::ControlOutput>>>,
    tokio::task::JoinHandle<()>,
) {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let mut rx = bridge.control.clone();
    let store = seen.clone();
    let task = tokio::spawn(async move {
        while rx.changed().await.is_ok() {
            let out = rx.borrow_and_update().clone();
            store.lock().unwrap().push(out);
        }
    });
    (seen, task)
}

pub mod loaded;
