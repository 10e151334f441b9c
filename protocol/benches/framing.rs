//! Encode and de-frame + decode of sample frames, and the same sample data in
//! the ASCII format that Bare Conductive's DataStream example prints, for the
//! byte ratio. Sizes are printed once before the timings.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use mocas_protocol::frame::MAX_DEVICE_BODY_LEN;
use mocas_protocol::*;
use std::fmt::Write as _;
use std::hint::black_box;

/// A realistic frame: one taxel pressed hard, two lightly, noise elsewhere.
fn typical_sample(sequence: u32) -> DeviceMessage {
    DeviceMessage::Sample(Sample {
        sequence,
        timestamp_us: sequence.wrapping_mul(1000),
        status: StatusFlags(StatusFlags::FILTERED),
        dropped_frames: 0,
        deltas: [2, -1, 0, 1, 42, 84, 17, 0, -2, 1, 0, 0],
    })
}

/// DataStream's frame: six lines of a tag and 13 decimals (12 electrodes and
/// the proximity channel), CRLF-terminated. Field meanings follow the
/// example's source: touch bits, touch and release thresholds, filtered data,
/// baseline (shifted to 10 bits) and their difference.
fn datastream_ascii(out: &mut String, filtered: &[u16; 13], baseline: &[u16; 13]) {
    out.clear();
    let mut line = |tag: &str, value: &dyn Fn(usize) -> i32| {
        out.push_str(tag);
        for i in 0..13 {
            let _ = write!(out, " {}", value(i));
        }
        out.push_str("\r\n");
    };
    line("TOUCH:", &|i| i32::from(baseline[i] as i32 - filtered[i] as i32 > 40));
    line("TTHS:", &|_| 40);
    line("RTHS:", &|_| 20);
    line("FDAT:", &|i| i32::from(filtered[i]));
    line("BVAL:", &|i| i32::from(baseline[i]));
    line("DIFF:", &|i| baseline[i] as i32 - filtered[i] as i32);
}

fn framing(c: &mut Criterion) {
    let message = typical_sample(123_456);
    let mut out = [0u8; MAX_DEVICE_FRAME_LEN];
    let frame_len = encode_frame(&message, &mut out).unwrap();
    let frame = out[..frame_len].to_vec();

    let baseline = [700u16; 13];
    let DeviceMessage::Sample(sample) = &message else {
        unreachable!()
    };
    let mut filtered = baseline;
    for (f, d) in filtered.iter_mut().zip(sample.deltas) {
        *f = (*f as i32 - d as i32) as u16;
    }
    let mut ascii = String::with_capacity(512);
    datastream_ascii(&mut ascii, &filtered, &baseline);
    println!(
        "sizes: mocas sample frame {} bytes (max {}), DataStream ASCII frame {} bytes, ratio {:.1}x",
        frame_len,
        MAX_DEVICE_FRAME_LEN,
        ascii.len(),
        ascii.len() as f64 / frame_len as f64
    );

    let mut group = c.benchmark_group("sample_frame");
    group.throughput(Throughput::Elements(1));
    group.bench_function("encode", |b| {
        let mut buf = [0u8; MAX_DEVICE_FRAME_LEN];
        b.iter(|| encode_frame(black_box(&message), &mut buf).unwrap())
    });
    group.bench_function("deframe_decode", |b| {
        let mut deframer = Deframer::<DeviceMessage, MAX_DEVICE_BODY_LEN>::new();
        b.iter(|| {
            let mut n = 0;
            for m in deframer.feed(black_box(&frame)) {
                black_box(m.unwrap());
                n += 1;
            }
            n
        })
    });
    group.bench_function("datastream_ascii_encode", |b| {
        b.iter_batched_ref(
            || String::with_capacity(512),
            |s| datastream_ascii(s, black_box(&filtered), black_box(&baseline)),
            BatchSize::SmallInput,
        )
    });
    group.finish();

    // A 1000-frame stream, as one second at 1 kHz arrives.
    let stream: Vec<u8> = (0..1000u32)
        .flat_map(|i| {
            let mut buf = [0u8; MAX_DEVICE_FRAME_LEN];
            let n = encode_frame(&typical_sample(i), &mut buf).unwrap();
            buf[..n].to_vec()
        })
        .collect();
    let mut group = c.benchmark_group("one_second_stream");
    group.throughput(Throughput::Bytes(stream.len() as u64));
    group.bench_function("deframe_decode_1000_frames", |b| {
        let mut deframer = Deframer::<DeviceMessage, MAX_DEVICE_BODY_LEN>::new();
        b.iter(|| deframer.feed(black_box(&stream)).filter(Result::is_ok).count())
    });
    group.finish();
}

criterion_group!(benches, framing);
criterion_main!(benches);
