//! Host decode cost per frame: de-frame + decode + calibrate + wrench.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use mocas_host::config::Config;
use mocas_host::pipeline::calibration::Calibration;
use mocas_host::pipeline::clock::{ClockMap, ClockSettings};
use mocas_host::pipeline::cover::{Cover, CoverSettings};
use mocas_host::pipeline::frames::FrameDecoder;
use mocas_host::pipeline::geometry::WrenchMap;
use mocas_protocol::{encode_sample_frame, Sample, StatusFlags, MAX_DEVICE_FRAME_LEN};
use std::hint::black_box;

#[path = "support/hello.rs"]
mod hello;
use std::time::{Duration, Instant};

/// A compatible hello (as the device sends at the start of every session:
/// without one the decoder uses no sample), then `frames` samples from
/// `first` on, 1 ms apart.
fn stream(first: u32, frames: u32) -> Vec<u8> {
    let mut out = hello::hello_frame();
    for i in first..first + frames {
        let sample = Sample {
            sequence: i,
            timestamp_us: i * 1000,
            status: StatusFlags::empty(),
            dropped_frames: 0,
            deltas: [2, -1, 0, 30, 1, 42, 0, 28, -2, 1, 0, 0],
        };
        let mut buf = [0u8; MAX_DEVICE_FRAME_LEN];
        let n = encode_sample_frame(&sample, &mut buf);
        out.extend_from_slice(&buf[..n]);
    }
    out
}

fn pipeline(c: &mut Criterion) {
    let config = Config::default();
    let frames = 1000u32;

    let mut group = c.benchmark_group("host_pipeline");
    group.throughput(Throughput::Elements(u64::from(frames)));
    group.bench_function("deframe_decode_calibrate_wrench_x1000", |b| {
        let mut decoder = FrameDecoder::new(config.calibration.clone(), WrenchMap::new(&config.geometry));
        let start = Instant::now();
        let mut pass = 0u32;
        // Each pass continues the stream, a second later on both clocks.
        b.iter_batched(
            || {
                pass += 1;
                (
                    stream(pass * frames, frames),
                    start + Duration::from_secs(u64::from(pass)),
                )
            },
            |(bytes, at)| {
                let mut fx = 0.0;
                decoder.feed(black_box(&bytes), at, |s| fx += s.wrench.fx, |_| {});
                fx
            },
            BatchSize::PerIteration,
        );
        let h = decoder.health();
        assert!(h.frames > 0 && h.out_of_order == 0 && h.lost == 0, "{h:?}");
    });
    group.finish();

    let sample = Sample {
        sequence: 1,
        timestamp_us: 1000,
        status: StatusFlags::empty(),
        dropped_frames: 0,
        deltas: [2, -1, 0, 30, 1, 42, 0, 28, -2, 1, 0, 0],
    };
    let calibration = Calibration::default();
    let map = WrenchMap::new(&config.geometry);
    c.bench_function("calibrate_and_wrench_one_sample", |b| {
        let now = Instant::now();
        b.iter(|| FrameDecoder::to_tactile(&calibration, &map, black_box(&sample), now).wrench)
    });
}

fn clock_map(c: &mut Criterion) {
    c.bench_function("clock_map_observe_one_sample", |b| {
        let mut map = ClockMap::new(ClockSettings::default());
        let mut k = 0u32;
        b.iter(|| {
            k = k.wrapping_add(1);
            let device = k.wrapping_mul(1000);
            let host = i64::from(k) * 1_000_000 + 150_000 + i64::from(k % 7) * 10_000;
            map.observe(black_box(device), black_box(host))
        })
    });
}

/// The push on T1 at sample `k`, counts.
type PushOf = fn(u32) -> i16;

/// The cover stage (baseline tracking and health, `mocas_host::pipeline::cover`)
/// alone, one sample at a time, in its three regimes: at rest with noise
/// and a slow drift (tracking every taxel), one taxel pushed (in contact:
/// extrapolating), and just after a release (within the release
/// allowance). A pseudo-random ±1 count of noise keeps the noise and
/// stuck rules working as they do on a live cover.
fn cover_stage(c: &mut Criterion) {
    let mut group = c.benchmark_group("cover_stage");
    let regimes: [(&str, PushOf); 3] = [
        ("at_rest_drifting", |_| 0),
        ("one_taxel_pushed", |k| if k > 2000 { 40 } else { 0 }),
        ("releases_every_second", |k| if k % 1000 < 300 { 40 } else { 0 }),
    ];
    for (name, push) in regimes {
        group.bench_function(name, |b| {
            let mut cover = Cover::new(CoverSettings::default());
            let mut k = 0u32;
            let mut noise = 0x2545_f491_u32;
            b.iter(|| {
                k = k.wrapping_add(1);
                let mut deltas = [0i16; 12];
                for (i, d) in deltas.iter_mut().enumerate() {
                    noise ^= noise << 13;
                    noise ^= noise >> 17;
                    noise ^= noise << 5;
                    // A drift of one count every 4 s, per taxel, plus noise.
                    let drift = ((k / 4000) as i16).wrapping_add(i as i16) % 8;
                    *d = drift + (noise % 3) as i16 - 1;
                }
                deltas[0] += push(k);
                let sample = Sample {
                    sequence: k,
                    timestamp_us: k.wrapping_mul(1000),
                    status: StatusFlags::empty(),
                    dropped_frames: 0,
                    deltas,
                };
                cover.process(black_box(&sample), false)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, pipeline, clock_map, cover_stage);
criterion_main!(benches);
