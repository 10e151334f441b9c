//! End-to-end latency over a pseudo-terminal: a frame written on the
//! board's end until the bridge's decoder has the calibrated sample, through
//! the same serial code the bridge uses. Prints percentiles (a report, not a
//! timed test).

use mocas_host::config::Config;
use mocas_host::pipeline::frames::FrameDecoder;
use mocas_host::pipeline::geometry::WrenchMap;
use mocas_protocol::{encode_sample_frame, Sample, StatusFlags, MAX_DEVICE_FRAME_LEN};
use serialport::{SerialPort, TTYPort};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

#[path = "support/hello.rs"]
mod hello;

fn main() {
    // `cargo bench` passes --bench; under `cargo test` run a few rounds only,
    // as a smoke test.
    let quick = !std::env::args().any(|a| a == "--bench");
    let rounds = if quick { 50 } else { 5000 };
    let (mut board, slave) = TTYPort::pair().expect("pseudo-terminal");
    let path = slave.name().expect("pty name");
    let mut host = serialport::new(&path, 1_000_000)
        .timeout(Duration::from_millis(5))
        .open_native()
        .expect("open pty");
    let config = Config::default();
    let mut decoder = FrameDecoder::new(config.calibration.clone(), WrenchMap::new(&config.geometry));
    // The device's hello, as at the start of a session: without one the
    // decoder uses no sample.
    decoder.feed(&hello::hello_frame(), Instant::now(), |_| {}, |_| {});
    assert!(!decoder.needs_hello());
    let mut latencies = Vec::with_capacity(rounds);
    let mut buf = [0u8; 256];
    for i in 0..rounds as u32 {
        let sample = Sample {
            sequence: i,
            timestamp_us: i * 1000,
            status: StatusFlags::empty(),
            dropped_frames: 0,
            deltas: [0, 0, 0, 0, 0, 42, 0, 0, 0, 0, 0, 0],
        };
        let mut frame = [0u8; MAX_DEVICE_FRAME_LEN];
        let n = encode_sample_frame(&sample, &mut frame);
        let sent = Instant::now();
        board.write_all(&frame[..n]).expect("write");
        let mut got = None;
        while got.is_none() {
            match host.read(&mut buf) {
                Ok(k) => decoder.feed(&buf[..k], Instant::now(), |s| got = Some(s), |_| {}),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) => panic!("read: {e}"),
            }
            if sent.elapsed() > Duration::from_secs(1) {
                panic!("frame {i} never arrived");
            }
        }
        let s = got.unwrap();
        assert_eq!(s.sequence, i);
        latencies.push(s.received.duration_since(sent).as_secs_f64() * 1e6);
        std::thread::sleep(Duration::from_micros(200));
    }
    latencies.sort_by(|a, b| a.total_cmp(b));
    let p = |q: f64| latencies[((latencies.len() - 1) as f64 * q) as usize];
    println!(
        "pty frame → calibrated sample, {rounds} frames: median {:.1} µs, p90 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        p(0.5),
        p(0.9),
        p(0.99),
        p(1.0)
    );
}
