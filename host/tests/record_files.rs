//! Recording files without a bridge: chunks closed on a clock, caps with
//! rotation, salvage of a file cut at any byte, option ranges.
use mocas_host::control::ControlOutput;
use mocas_host::output::record::{self, part_path, Compression, RecordOptions, Recorder};
use std::path::Path;
use std::time::{Duration, Instant};

fn options(chunk_ms: u64) -> RecordOptions {
    RecordOptions {
        compression: Compression::Zstd,
        chunk_interval: Duration::from_millis(chunk_ms),
        sync: false,
        max_bytes: None,
        max_duration: None,
    }
}

/// Frame-like bytes that do not compress to nothing (xorshift).
fn frame(i: u64) -> Vec<u8> {
    let mut x = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..40)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x & 0x3f) as u8
        })
        .collect()
}

/// Writes `n` raw messages and one control output every tenth, with log
/// times 1 ms apart, pausing 1 ms every `pause_every` messages so that the
/// chunk clock runs.
fn write(rec: &mut Recorder, n: u64, pause_every: u64) -> u64 {
    let mut written = 0;
    for i in 0..n {
        rec.raw(1_000_000_000 + i * 1_000_000, &frame(i)).unwrap();
        written += 1;
        if i % 10 == 0 {
            rec.control(1_000_000_000 + i * 1_000_000, &ControlOutput::default())
                .unwrap();
            written += 1;
        }
        if i % pause_every == 0 {
            std::thread::sleep(Duration::from_millis(1));
            rec.tick().unwrap();
        }
    }
    written
}

fn read_summary(path: &Path) -> (Vec<u8>, mcap::Summary) {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    (bytes, summary)
}

#[test]
fn chunks_close_on_the_clock_and_are_zstd() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clock.mcap");
    let mut rec = Recorder::create_with(&path, options(20)).unwrap();
    let started = Instant::now();
    let written = write(&mut rec, 3000, 10);
    let elapsed = started.elapsed();
    assert_eq!(rec.finish().unwrap(), vec![path.clone()]);
    let (bytes, summary) = read_summary(&path);
    let chunks = &summary.chunk_indexes;
    // A chunk every 20 ms of the run on an idle machine; a loaded one
    // delays the writer thread, so ask for a quarter of that (one big
    // chunk, as the first format wrote, would fail).
    let expected = (elapsed.as_millis() / 20) as usize;
    assert!(
        chunks.len() * 4 >= expected && chunks.len() >= 10,
        "{} chunks in {elapsed:?}",
        chunks.len()
    );
    assert!(chunks.iter().all(|c| c.compression == "zstd"), "{chunks:?}");
    // Read back in full through the streaming reader.
    let mut messages = 0;
    let n = record::for_each_message(&path, |_, _, _| {
        messages += 1;
        Ok(())
    })
    .unwrap();
    assert_eq!(n, written);
    assert_eq!(messages, written);
    assert_eq!(summary.stats.unwrap().message_count, written);
    drop(bytes);
}

#[test]
fn an_idle_recorder_still_puts_its_chunk_on_disk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("idle.mcap");
    let mut rec = Recorder::create_with(&path, options(50)).unwrap();
    // What a salvage finds in the file as it is at this moment (as if the
    // process died now).
    let salvaged = |i: u32| {
        let cut = dir.path().join(format!("cut-{i}.mcap"));
        std::fs::copy(&path, &cut).unwrap();
        let report = record::recover(&cut, &dir.path().join(format!("out-{i}.mcap"))).unwrap();
        assert!(!report.complete);
        report.topics.get("/mocas/raw").copied().unwrap_or(0)
    };
    rec.raw(1, &frame(1)).unwrap();
    let started = Instant::now();
    assert_eq!(salvaged(0), 0, "the chunk is still open");
    // Nothing more comes; only the ticks run.
    let mut i = 1;
    while salvaged(i) == 0 {
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "the message never reached the file"
        );
        rec.tick().unwrap();
        std::thread::sleep(Duration::from_millis(5));
        i += 1;
    }
    assert!(
        started.elapsed() >= Duration::from_millis(45),
        "closed before its interval"
    );
    rec.finish().unwrap();
}

#[test]
fn a_cut_file_recovers_every_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    let mut rec = Recorder::create_with(&path, options(15)).unwrap();
    write(&mut rec, 2000, 10);
    rec.finish().unwrap();
    let (bytes, summary) = read_summary(&path);
    let chunks = &summary.chunk_indexes;
    assert!(chunks.len() >= 8, "{} chunks", chunks.len());
    let per_chunk: Vec<(u64, u64, u64)> = chunks
        .iter()
        .map(|c| {
            let n = summary.stream_chunk(&bytes, c).unwrap().count() as u64;
            (c.chunk_start_offset, c.chunk_start_offset + c.chunk_length, n)
        })
        .collect();
    let total: u64 = per_chunk.iter().map(|c| c.2).sum();
    let mid = &per_chunk[per_chunk.len() / 2];
    // Cut points: inside a chunk, just after one, a few bytes into the
    // next, inside the summary, and the whole file.
    let cuts = [
        (mid.0 + mid.1) / 2,
        mid.1,
        mid.1 + 5,
        per_chunk.last().unwrap().1 + 30,
        bytes.len() as u64,
    ];
    for cut in cuts {
        let input = dir.path().join(format!("cut-{cut}.mcap"));
        std::fs::write(&input, &bytes[..cut as usize]).unwrap();
        let output = dir.path().join(format!("recovered-{cut}.mcap"));
        let report = record::recover(&input, &output).unwrap();
        // Every message of every chunk that ends before the cut, no more.
        let expected: u64 = per_chunk.iter().filter(|c| c.1 <= cut).map(|c| c.2).sum();
        assert_eq!(report.recovered, expected, "cut at {cut}: {report}");
        assert_eq!(report.complete, cut == bytes.len() as u64, "cut at {cut}: {report}");
        if cut == (mid.0 + mid.1) / 2 {
            let u = report.unfinished.as_ref().expect("an unfinished chunk");
            assert_eq!(u.offset, mid.0, "{report}");
            assert!(u.messages <= mid.2, "{report}");
            assert_eq!(report.chunk_interval_ms, Some(15));
            assert!(report.to_string().contains("at most 15 ms"), "{report}");
        }
        assert!(expected < total || cut >= per_chunk.last().unwrap().1);
        // The output is a complete file with just those messages.
        let (_, out) = read_summary(&output);
        assert_eq!(out.stats.unwrap().message_count, expected, "cut at {cut}");
        let n = record::for_each_message(&output, |_, _, _| Ok(())).unwrap();
        assert_eq!(n, expected);
        // And the cut input itself reads as damaged, not as a short file.
        if cut < bytes.len() as u64 {
            let e = record::for_each_message(&input, |_, _, _| Ok(())).unwrap_err();
            assert!(e.to_string().contains("--recover"), "{e}");
        }
    }
}

#[test]
fn salvage_refuses_what_is_not_a_recording() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"\x89MCA").unwrap();
    let e = record::recover(&junk, &dir.path().join("out.mcap")).unwrap_err();
    assert!(e.to_string().contains("not an MCAP file"), "{e}");
    let e = record::recover(&junk, &junk).unwrap_err();
    assert!(e.to_string().contains("must differ"), "{e}");
    let e = record::recover(&dir.path().join("missing.mcap"), &dir.path().join("o.mcap")).unwrap_err();
    assert!(e.to_string().contains("missing.mcap"), "{e}");
    // The magic, then garbage with a huge length: no panic, no allocation
    // of that length.
    let mut bytes = mcap::MAGIC.to_vec();
    bytes.push(0x06);
    bytes.extend_from_slice(&u64::MAX.to_le_bytes());
    bytes.extend_from_slice(&[7u8; 100]);
    std::fs::write(&junk, &bytes).unwrap();
    let report = record::recover(&junk, &dir.path().join("out2.mcap")).unwrap();
    assert_eq!(report.recovered, 0);
    assert_eq!(report.unread_bytes, 109);
}

#[test]
fn a_size_cap_rotates_into_numbered_complete_files() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("capped.mcap");
    let mut opts = options(10);
    opts.max_bytes = Some(record::MIN_SIZE_CAP);
    let mut rec = Recorder::create_with(&base, opts).unwrap();
    assert_eq!(rec.first_path(), dir.path().join("capped_0.mcap").as_path());
    let written = write(&mut rec, 12_000, 5);
    let files = rec.finish().unwrap();
    assert!(files.len() >= 3, "{files:?}");
    assert!(!base.exists(), "with a cap every file is numbered");
    let mut total = 0;
    let mut last_sequence = 0;
    for (i, f) in files.iter().enumerate() {
        assert_eq!(f, &part_path(&base, i as u32, true));
        assert_eq!(f.file_name().unwrap().to_string_lossy(), format!("capped_{i}.mcap"));
        let (bytes, summary) = read_summary(f);
        // Every file stands alone: all channels, its own summary.
        assert_eq!(summary.channels.len(), 7, "{f:?}");
        // At most one chunk over the cap (a chunk here is ~10 ms of data).
        if i + 1 < files.len() {
            assert!(bytes.len() as u64 >= record::MIN_SIZE_CAP, "{f:?}: {}", bytes.len());
        }
        assert!(
            (bytes.len() as u64) < record::MIN_SIZE_CAP + 32 * 1024,
            "{f:?}: {}",
            bytes.len()
        );
        // Messages continue across files without a gap.
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.sequence, last_sequence + 1, "{f:?}");
            last_sequence = m.sequence;
            total += 1;
        }
    }
    assert_eq!(total, written);
}

#[test]
fn a_duration_cap_rotates_on_the_clock() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("hourly.mcap");
    let mut opts = options(100);
    opts.max_duration = Some(Duration::from_secs(1));
    let mut rec = Recorder::create_with(&base, opts).unwrap();
    let started = Instant::now();
    let mut i = 0;
    while started.elapsed() < Duration::from_millis(2500) {
        rec.raw(i, &frame(i)).unwrap();
        rec.tick().unwrap();
        i += 1;
        std::thread::sleep(Duration::from_millis(2));
    }
    let files = rec.finish().unwrap();
    // 0–1 s, 1–2 s, 2–2.5 s (a loaded machine may shift a boundary).
    assert!((2..=4).contains(&files.len()), "{files:?}");
    let counts: Vec<u64> = files
        .iter()
        .map(|f| record::for_each_message(f, |_, _, _| Ok(())).unwrap())
        .collect();
    assert_eq!(counts.iter().sum::<u64>(), i, "{counts:?}");
    // The first holds about a second of the 2.5 s.
    assert!(counts[0] as f64 > 0.25 * i as f64, "{counts:?}");
    assert!((counts[0] as f64) < 0.7 * i as f64, "{counts:?}");
}

#[test]
fn uncompressed_is_still_an_option_and_larger() {
    let dir = tempfile::tempdir().unwrap();
    let mut sizes = Vec::new();
    for compression in [Compression::Zstd, Compression::None] {
        let path = dir.path().join(format!("{compression:?}.mcap"));
        let mut opts = options(200);
        opts.compression = compression;
        let mut rec = Recorder::create_with(&path, opts).unwrap();
        write(&mut rec, 3000, 100);
        rec.finish().unwrap();
        let (bytes, summary) = read_summary(&path);
        let names: Vec<&str> = summary.chunk_indexes.iter().map(|c| c.compression.as_str()).collect();
        let expected = if compression == Compression::Zstd { "zstd" } else { "" };
        assert!(names.iter().all(|n| *n == expected), "{names:?}");
        sizes.push(bytes.len());
    }
    // These frames are random bits; real ones shrink far more (see
    // docs/integration.md).
    assert!(sizes[0] * 5 < sizes[1] * 4, "zstd {} vs none {}", sizes[0], sizes[1]);
}

#[test]
fn option_ranges_are_checked_with_the_value_and_range() {
    assert_eq!(record::parse_size("--max-size", "512M").unwrap(), 512_000_000);
    assert_eq!(record::parse_size("--max-size", "2GiB").unwrap(), 2 << 30);
    assert_eq!(record::parse_size("--max-size", "100000").unwrap(), 100_000);
    for bad in ["", "abc", "10", "-5M", "1e400", "5 parsecs", "NaN", "1.2.3M"] {
        let e = record::parse_size("--max-size", bad).unwrap_err().to_string();
        assert!(e.starts_with("--max-size = "), "{bad}: {e}");
    }
    assert_eq!(
        record::parse_duration("--max-duration", "30min").unwrap(),
        Duration::from_secs(1800)
    );
    assert_eq!(
        record::parse_duration("--max-duration", "1h").unwrap(),
        Duration::from_secs(3600)
    );
    assert_eq!(
        record::parse_duration("--max-duration", "90").unwrap(),
        Duration::from_secs(90)
    );
    for bad in ["0", "0.5", "1e20", "-1", "inf", "3 weeks", "400d"] {
        let e = record::parse_duration("--max-duration", bad).unwrap_err().to_string();
        assert!(e.contains("--max-duration"), "{bad}: {e}");
    }
    // The configuration names file, key, value and range.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("c.toml");
    for (text, key) in [
        ("[record]\nchunk_interval_ms = 5000\n", "record.chunk_interval_ms"),
        ("[record]\nmax_size = \"1k\"\n", "record.max_size"),
        ("[record]\nmax_duration = \"1000000000\"\n", "record.max_duration"),
    ] {
        std::fs::write(&file, text).unwrap();
        let e = mocas_host::config::Config::load(&file).unwrap_err();
        assert_eq!(e.key, key, "{text}: {e}");
        assert!(e.to_string().contains("c.toml"), "{e}");
        assert!(e.to_string().contains("between"), "{e}");
    }
    std::fs::write(&file, "[record]\ncompression = \"lz4\"\n").unwrap();
    let e = mocas_host::config::Config::load(&file).unwrap_err();
    assert!(e.to_string().contains("lz4"), "{e}");
    std::fs::write(
        &file,
        "[record]\nmax_size = \"1G\"\nmax_duration = \"1h\"\ncompression = \"none\"\n",
    )
    .unwrap();
    let c = mocas_host::config::Config::load(&file).unwrap();
    assert_eq!(c.record.max_bytes, Some(1_000_000_000));
    assert_eq!(c.record.max_duration, Some(Duration::from_secs(3600)));
    assert_eq!(c.record.compression, Compression::None);
    assert_eq!(c.record.chunk_interval, Duration::from_millis(500));
}

#[test]
fn a_disk_error_on_the_writer_thread_reaches_the_caller() {
    // A full disk at the start: a clear error at once.
    let e = Recorder::create_with(Path::new("/dev/full"), options(20))
        .err()
        .expect("an error");
    assert!(e.to_string().contains("/dev/full"), "{e}");
    assert!(e.to_string().to_lowercase().contains("space"), "{e}");
    // Later, on the writer thread: the next file of a rotation cannot be
    // created (its directory is gone). The next call says why instead of
    // recording nothing in silence.
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("gone");
    std::fs::create_dir(&sub).unwrap();
    let mut opts = options(20);
    opts.max_duration = Some(Duration::from_secs(1));
    let mut rec = Recorder::create_with(&sub.join("rot.mcap"), opts).unwrap();
    std::fs::remove_dir_all(&sub).unwrap();
    let started = Instant::now();
    let error = loop {
        let r = rec.raw(1, &frame(1)).and_then(|()| rec.tick());
        if let Err(e) = r {
            break e;
        }
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "no error from the lost directory"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(started.elapsed() >= Duration::from_millis(900), "{error}");
    assert!(error.to_string().contains("rot_1.mcap"), "{error}");
    // And the recorder stays stopped, with an error, not a panic.
    assert!(rec.raw(2, &frame(2)).is_err());
    let _ = rec.finish();
}
