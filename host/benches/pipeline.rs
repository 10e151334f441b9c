//! Host decode cost per frame: de-frame + decode + calibrate + wrench.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mocas_host::calibration::Calibration;
use mocas_host::config::Config;
use mocas_host::frames::FrameDecoder;
use mocas_host::geometry::WrenchMap;
use mocas_protocol::{encode_sample_frame, Sample, StatusFlags, MAX_DEVICE_FRAME_LEN};
use std::hint::black_box;
use std::time::Instant;

fn stream(frames: u32) -> Vec<u8> {
    let mut out = Vec::new();
    for i in 0..frames {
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
    let bytes = stream(frames);
    let mut group = c.benchmark_group("host_pipeline");
    group.throughput(Throughput::Elements(u64::from(frames)));
    group.bench_function("deframe_decode_calibrate_wrench_x1000", |b| {
        let mut decoder = FrameDecoder::new(config.calibration.clone(), WrenchMap::new(&config.geometry));
        let now = Instant::now();
        b.iter(|| {
            let mut fx = 0.0;
            decoder.feed(black_box(&bytes), now, |s| fx += s.wrench.fx, |_| {});
            fx
        })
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
        b.iter(|| FrameDecoder::calibrate(&calibration, &map, black_box(&sample), now).wrench)
    });
}

criterion_group!(benches, pipeline);
criterion_main!(benches);
