//! The device's clock on the host's: when a sample was *taken*, from the
//! board's wrapping `timestamp_us`, so that its age is judged by the device
//! and not by when the host happened to read it.
//!
//! A sample stamped `d` on the device (µs) and received at `h` on the host
//! (ns, monotonic) satisfies `h = offset + (1 + drift)·d + latency` with
//! `latency ≥ L_min ≥ 0`: USB jitter, a kernel buffer and a host that fell
//! behind only ever add delay. So the *lowest* `h − d` seen tracks
//! `offset + L_min`, and mapping `d` through that lower envelope gives the
//! host time the sample was taken, late by only the minimum transport
//! latency (which no receiver can see; on USB a few hundred µs).
//!
//! The estimator keeps, over a sliding window of device time, the minimum of
//! `h − d` per bucket, fits the drift between the minima of the window's two
//! halves (clamped to the crystal's bound), and takes as the offset the
//! lowest bucket minimum projected to the present with that drift. The
//! estimate may fall at once (a less delayed sample is proof) but may rise
//! no faster than the largest drift the device's crystal can have, so a host
//! that stays behind for longer than the window (a long backlog) cannot
//! teach the estimator that old data is new.
//!
//! The device time is unwrapped (`u32` µs wraps every 71.6 min). A sample
//! stamped before the newest one seen is *behind*: it is mapped (it is old)
//! but does not move the estimate. A run of behind samples that advances in
//! step with the host clock for a while is a device that restarted without
//! our seeing its `Boot` event: the estimator starts again. Whoever sees a
//! `Boot` event or a reconnect calls [`ClockMap::reset`]. After a reset the
//! map says nothing ([`Mapping::taken_ns`] is `None`) until it has watched
//! the stream for [`ClockSettings::settle_ns`] of host time, so a backlog
//! drained right after connecting does not become the reference.
//!
//! This module uses nothing else of the crate.

use std::collections::VecDeque;

/// A bucket minimum this far above the estimate was raised by a backlog or
/// a stall and is left out of the drift fit, ns. (Within one bucket a drift
/// of 200 ppm moves the offset by 50 µs; USB minimum latency varies by tens
/// of µs.)
const CLEAN_NS: i64 = 1_000_000;

/// Most buckets the drift fit looks at.
const MAX_FIT: usize = 64;

/// Estimator settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockSettings {
    /// Device time one bucket of the window covers, µs.
    pub bucket_us: u64,
    /// Buckets in the window.
    pub buckets: usize,
    /// The largest drift of the device's clock against the host's, parts per
    /// million: the fitted drift is clamped to it and the offset rises no
    /// faster. Crystals such as the Touch Board's 16 MHz one are specified at
    /// tens of ppm (±100 ppm is a generous bound for any crystal); 200 ppm
    /// leaves room for the host's clock too.
    pub max_drift_ppm: f64,
    /// Host time after a reset before the map is trusted, ns.
    pub settle_ns: u64,
    /// Host time a run of samples stamped behind the newest must span, in
    /// step with the host clock, to count as a device restart, ns.
    pub restart_ns: u64,
}

impl Default for ClockSettings {
    fn default() -> Self {
        ClockSettings {
            bucket_us: 250_000,
            buckets: 16,
            max_drift_ppm: 200.0,
            settle_ns: 100_000_000,
            restart_ns: 300_000_000,
        }
    }
}

/// What the map says about one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mapping {
    /// Host time (ns, the caller's epoch) at which the sample was taken;
    /// `None` until the map has settled after a reset.
    pub taken_ns: Option<i64>,
    /// How the sample relates to the stream.
    pub kind: Arrival,
}

/// How a sample's device time relates to the newest seen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arrival {
    /// At or after the newest device time: the normal case.
    InOrder,
    /// Stamped before the newest device time seen: old data, or the first
    /// of a restart not yet confirmed.
    Behind,
    /// The first sample of a new timeline (first ever, or a device restart
    /// detected from the stamps).
    Restart,
}

#[derive(Clone, Copy, Debug)]
struct Bucket {
    index: i64,
    /// Extended device time of the minimum, µs.
    device_us: i64,
    /// Its `host − device`, ns.
    offset_ns: i64,
    /// Closed near the estimate of its time, so not raised by a backlog:
    /// fit for the drift.
    clean: bool,
}

#[derive(Clone, Copy, Debug)]
struct BehindRun {
    first_raw: u32,
    first_host_ns: i64,
    last_raw: u32,
}

/// The device-to-host clock map.
#[derive(Clone, Debug)]
pub struct ClockMap {
    settings: ClockSettings,
    /// Newest device time: raw and unwrapped (µs).
    newest: Option<(u32, i64)>,
    started_ns: i64,
    buckets: VecDeque<Bucket>,
    /// Of the closed buckets, the one lowest along the drift.
    closed: Option<Bucket>,
    /// Drift, ns of host per µs of device, minus 1000 (so ppm / 1000).
    drift: f64,
    /// The current estimate: offset (ns) at the newest device time.
    estimate: Option<i64>,
    behind: Option<BehindRun>,
    restarts: u64,
}

impl ClockMap {
    /// An empty map.
    pub fn new(settings: ClockSettings) -> Self {
        ClockMap {
            settings,
            newest: None,
            started_ns: 0,
            buckets: VecDeque::with_capacity(settings.buckets + 1),
            closed: None,
            drift: 0.0,
            estimate: None,
            behind: None,
            restarts: 0,
        }
    }

    /// Forgets everything (device reboot, reconnect).
    pub fn reset(&mut self) {
        *self = ClockMap {
            restarts: self.restarts,
            ..ClockMap::new(self.settings)
        };
    }

    /// The fitted drift of the device clock against the host's, ppm
    /// (positive: the device runs slow).
    pub fn drift_ppm(&self) -> f64 {
        self.drift * 1000.0
    }

    /// Restarts detected from the stamps alone.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// The map has settled: [`Mapping::taken_ns`] is `Some` for new samples.
    pub fn synced(&self, host_ns: i64) -> bool {
        self.estimate.is_some() && host_ns.saturating_sub(self.started_ns) >= self.settings.settle_ns as i64
    }

    /// Takes in one sample stamped `device_us`, received at `host_ns`, and
    /// maps it.
    pub fn observe(&mut self, device_us: u32, host_ns: i64) -> Mapping {
        let Some((newest_raw, newest_ext)) = self.newest else {
            self.begin(device_us, host_ns);
            return self.mapping(i64::from(device_us), host_ns, Arrival::Restart);
        };
        let delta = i64::from(device_us.wrapping_sub(newest_raw) as i32);
        let ext = newest_ext + delta;
        if delta >= 0 {
            self.behind = None;
            self.newest = Some((device_us, ext));
            self.insert(ext, host_ns);
            // The sample itself bounds the offset: it cannot have been taken
            // after it arrived.
            let window = self
                .window_offset(ext)
                .min(host_ns.saturating_sub(ext.saturating_mul(1000)));
            let max_rise = (delta as f64 * self.settings.max_drift_ppm / 1000.0).ceil() as i64;
            let estimate = match self.estimate {
                Some(old) => window.min(old.saturating_add(max_rise)),
                None => window,
            };
            self.estimate = Some(estimate);
            return self.mapping(ext, host_ns, Arrival::InOrder);
        }
        // Behind the newest stamp: old data, or a restart in the making.
        let run = match self.behind {
            Some(run) if (device_us.wrapping_sub(run.last_raw) as i32) >= 0 => BehindRun {
                last_raw: device_us,
                ..run
            },
            _ => BehindRun {
                first_raw: device_us,
                first_host_ns: host_ns,
                last_raw: device_us,
            },
        };
        self.behind = Some(run);
        let host_span = host_ns.saturating_sub(run.first_host_ns);
        let device_span_ns = i64::from(device_us.wrapping_sub(run.first_raw)) * 1000;
        // A live stream advances with the host clock (within a tenth, and
        // a scheduling delay); a replayed or drained backlog does not.
        let in_step = device_span_ns.saturating_sub(host_span).saturating_abs() <= host_span / 10 + 20_000_000;
        if host_span >= self.settings.restart_ns as i64 && in_step {
            self.restarts += 1;
            self.begin(device_us, host_ns);
            return self.mapping(i64::from(device_us), host_ns, Arrival::Restart);
        }
        self.mapping(ext, host_ns, Arrival::Behind)
    }

    fn begin(&mut self, device_us: u32, host_ns: i64) {
        self.reset();
        let ext = i64::from(device_us);
        self.newest = Some((device_us, ext));
        self.started_ns = host_ns;
        self.insert(ext, host_ns);
        self.estimate = Some(host_ns.saturating_sub(ext * 1000));
    }

    fn mapping(&self, ext: i64, host_ns: i64, kind: Arrival) -> Mapping {
        let taken_ns = match (self.synced(host_ns), self.estimate, self.newest) {
            (true, Some(offset), Some((_, newest))) => {
                // Offset at `ext`: the estimate at the newest stamp, moved
                // back along the drift for an older one.
                let back = (ext - newest) as f64 * self.drift;
                Some(
                    ext.saturating_mul(1000)
                        .saturating_add(offset)
                        .saturating_add(back as i64),
                )
            }
            _ => None,
        };
        Mapping { taken_ns, kind }
    }

    fn insert(&mut self, ext: i64, host_ns: i64) {
        let offset_ns = host_ns.saturating_sub(ext.saturating_mul(1000));
        let index = ext.div_euclid(self.settings.bucket_us.max(1) as i64);
        match self.buckets.back_mut() {
            Some(b) if b.index == index => {
                if offset_ns < b.offset_ns {
                    b.device_us = ext;
                    b.offset_ns = offset_ns;
                }
            }
            _ => {
                if let (Some(b), Some(estimate), Some((_, newest))) =
                    (self.buckets.back_mut(), self.estimate, self.newest)
                {
                    let expected = estimate.saturating_add(((b.device_us - newest) as f64 * self.drift) as i64);
                    b.clean = b.offset_ns <= expected.saturating_add(CLEAN_NS);
                }
                self.buckets.push_back(Bucket {
                    index,
                    device_us: ext,
                    offset_ns,
                    clean: false,
                });
                while self.buckets.len() > self.settings.buckets.max(2) {
                    self.buckets.pop_front();
                }
                self.fit_drift();
                self.close();
            }
        }
    }

    /// Drift from the minima of the older and the newer half of the clean
    /// complete buckets (the last one is still filling).
    fn fit_drift(&mut self) {
        let mut clean = [Bucket {
            index: 0,
            device_us: 0,
            offset_ns: 0,
            clean: true,
        }; MAX_FIT];
        let mut n = 0;
        for b in self.buckets.iter().filter(|b| b.clean) {
            if n < MAX_FIT {
                clean[n] = *b;
                n += 1;
            }
        }
        if n < 4 {
            return;
        }
        let lowest = |half: &[Bucket]| *half.iter().min_by_key(|b| b.offset_ns).expect("a non-empty half");
        let old = lowest(&clean[..n / 2]);
        let new = lowest(&clean[n / 2..n]);
        let span = (new.device_us - old.device_us) as f64;
        if span > 0.0 {
            let bound = self.settings.max_drift_ppm / 1000.0;
            self.drift = ((new.offset_ns as f64 - old.offset_ns as f64) / span).clamp(-bound, bound);
        }
    }

    /// The lowest bucket minimum, projected to `ext` along the drift: the
    /// closed buckets' part is kept from the last push (it changes only
    /// then), the filling bucket's is computed here.
    fn window_offset(&self, ext: i64) -> i64 {
        let project = |b: &Bucket| {
            b.offset_ns
                .saturating_add(((ext - b.device_us) as f64 * self.drift) as i64)
        };
        let filling = self.buckets.back().map_or(i64::MAX, project);
        filling.min(self.closed.map_or(i64::MAX, |b| project(&b)))
    }

    /// After a push or a new drift: the closed bucket whose projection is
    /// lowest (with one drift for all, the same bucket at any `ext`).
    fn close(&mut self) {
        let n = self.buckets.len().saturating_sub(1);
        self.closed = self
            .buckets
            .iter()
            .take(n)
            .min_by(|a, b| {
                let ka = a.offset_ns as f64 - a.device_us as f64 * self.drift;
                let kb = b.offset_ns as f64 - b.device_us as f64 * self.drift;
                ka.total_cmp(&kb)
            })
            .copied();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (xorshift), for jitter.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    const MS: i64 = 1_000_000;

    /// A device that takes a sample every ms from `start_us` on its clock,
    /// with `ppm` drift; host time of taking = offset + (1+ppm)·t.
    struct Device {
        start_us: u32,
        ppm: f64,
        offset_ns: i64,
    }
    impl Device {
        fn stamp(&self, k: u64) -> u32 {
            self.start_us.wrapping_add((k * 1000) as u32)
        }
        fn taken_ns(&self, k: u64) -> i64 {
            self.offset_ns + ((k * 1_000_000) as f64 * (1.0 + self.ppm * 1e-6)) as i64
        }
    }

    /// Latency: 150 µs minimum, up to 2 ms of USB and scheduling jitter,
    /// and one sample in 50 late by up to 40 ms.
    fn latency(rng: &mut Rng) -> i64 {
        let mut l = 150_000 + (rng.next() * 2_000_000.0) as i64;
        if rng.next() < 0.02 {
            l += (rng.next() * 40_000_000.0) as i64;
        }
        l
    }

    fn run(device: &Device, samples: u64, seed: u64) -> (ClockMap, i64) {
        let mut map = ClockMap::new(ClockSettings::default());
        let mut rng = Rng(seed);
        let mut worst = 0i64;
        for k in 0..samples {
            let taken = device.taken_ns(k);
            let host = taken + latency(&mut rng);
            let m = map.observe(device.stamp(k), host);
            if let Some(est) = m.taken_ns {
                assert!(est <= host, "taken after it was received at sample {k}");
                // The map is late by the minimum latency and a little.
                let err = est - taken;
                if k > 2000 {
                    worst = worst.max((err - 150_000).abs());
                }
            } else {
                assert!(k < 200, "still unsettled after {k} samples");
            }
        }
        (map, worst)
    }

    #[test]
    fn jitter_and_late_samples_do_not_move_the_map() {
        let device = Device {
            start_us: 5_000_000,
            ppm: 0.0,
            offset_ns: 42 * MS,
        };
        let (map, worst) = run(&device, 60_000, 1);
        assert!(worst < 200_000, "worst error {worst} ns");
        assert!(map.drift_ppm().abs() < 5.0, "drift {}", map.drift_ppm());
    }

    #[test]
    fn drift_of_100_ppm_either_way_is_followed() {
        for ppm in [100.0, -100.0] {
            let device = Device {
                start_us: 0,
                ppm,
                offset_ns: 7 * MS,
            };
            // Ten minutes: without the drift fit the error would reach 60 ms.
            let (map, worst) = run(&device, 600_000, 2);
            assert!(worst < 300_000, "{ppm} ppm: worst error {worst} ns");
            assert!(
                (map.drift_ppm() - ppm).abs() < 10.0,
                "{ppm} ppm fitted as {}",
                map.drift_ppm()
            );
        }
    }

    #[test]
    fn the_u32_wrap_is_continuous() {
        let device = Device {
            // 20 s before the wrap.
            start_us: u32::MAX - 20_000_000,
            ppm: 30.0,
            offset_ns: 0,
        };
        let (map, worst) = run(&device, 40_000, 3);
        assert!(worst < 200_000, "worst error {worst} ns across the wrap");
        assert_eq!(map.restarts(), 0);
    }

    #[test]
    fn a_backlog_is_judged_by_when_it_was_taken() {
        let device = Device {
            start_us: 1000,
            ppm: 50.0,
            offset_ns: 0,
        };
        let mut map = ClockMap::new(ClockSettings::default());
        // 5 s normal.
        for k in 0..5000 {
            map.observe(device.stamp(k), device.taken_ns(k) + 200_000);
        }
        // The host stalls 3 s, then drains the backlog at 20 samples a ms.
        let resume = device.taken_ns(8000);
        for k in 5000..8000 {
            let host = resume + ((k - 5000) as i64 * 50_000);
            let m = map.observe(device.stamp(k), host);
            let age = host - m.taken_ns.expect("settled");
            let true_age = host - device.taken_ns(k);
            assert!(
                (age - true_age + 200_000).abs() < 100_000,
                "sample {k}: age {age}, true {true_age}"
            );
        }
    }

    #[test]
    fn a_host_that_stays_behind_cannot_make_old_data_new() {
        let device = Device {
            start_us: 0,
            ppm: 0.0,
            offset_ns: 0,
        };
        let mut map = ClockMap::new(ClockSettings::default());
        for k in 0..5000 {
            map.observe(device.stamp(k), device.taken_ns(k) + 200_000);
        }
        // From now on everything arrives 1 s late, for 30 s (longer than
        // the 4 s window).
        let mut worst = i64::MAX;
        for k in 5000..35_000 {
            let host = device.taken_ns(k) + 1000 * MS;
            let m = map.observe(device.stamp(k), host);
            worst = worst.min(host - m.taken_ns.unwrap());
        }
        // The estimate may rise at 200 ppm at most: 6 ms in 30 s.
        assert!(worst > 990 * MS, "age of 1 s old data estimated at {worst} ns");
    }

    #[test]
    fn old_samples_after_new_ones_are_old() {
        let device = Device {
            start_us: 10_000_000,
            ppm: 0.0,
            offset_ns: 0,
        };
        let mut map = ClockMap::new(ClockSettings::default());
        for k in 2000..5000 {
            map.observe(device.stamp(k), device.taken_ns(k) + 300_000);
        }
        // A burst of samples from 1 s ago, all arriving now.
        let now = device.taken_ns(5000);
        for k in 4000..4200 {
            let m = map.observe(device.stamp(k), now);
            assert_eq!(m.kind, Arrival::Behind);
            let age = now - m.taken_ns.unwrap();
            assert!(age > 790 * MS, "old sample {k} aged {age} ns");
        }
        // The stream goes on as if nothing happened.
        let m = map.observe(device.stamp(5001), device.taken_ns(5001) + 300_000);
        assert_eq!(m.kind, Arrival::InOrder);
        let err = device.taken_ns(5001) + 300_000 - m.taken_ns.unwrap();
        assert!(err.abs() < 100_000, "{err}");
        assert_eq!(map.restarts(), 0);
    }

    #[test]
    fn a_clock_that_steps_back_and_runs_on_is_a_restart() {
        let mut map = ClockMap::new(ClockSettings::default());
        for k in 0..3000i64 {
            map.observe(60_000_000 + (k as u32) * 1000, k * MS + 200_000);
        }
        // The device rebooted (its Boot event lost): stamps from 0 again,
        // live. Behind at first, then a restart, then fresh again.
        let mut restart_at = None;
        for j in 0..1000i64 {
            let host = (3000 + j) * MS + 200_000;
            let m = map.observe((j as u32) * 1000, host);
            if m.kind == Arrival::Restart {
                restart_at = Some(j);
            }
            if restart_at.is_none() {
                assert_eq!(m.kind, Arrival::Behind);
                assert!(host - m.taken_ns.unwrap() > 50 * 1000 * MS);
            }
        }
        let at = restart_at.expect("the restart was detected");
        assert!((300..=350).contains(&at), "restart after {at} ms");
        assert_eq!(map.restarts(), 1);
        let m = map.observe(1_000_000, 4000 * MS + 200_000);
        assert!((4000 * MS + 200_000 - m.taken_ns.unwrap()).abs() < 100_000);
    }

    #[test]
    fn nothing_is_said_until_the_map_has_settled() {
        let mut map = ClockMap::new(ClockSettings::default());
        for k in 0..100i64 {
            assert_eq!(map.observe(k as u32 * 1000, k * MS).taken_ns, None);
        }
        assert!(map.observe(100_000, 100 * MS).taken_ns.is_some());
        map.reset();
        assert_eq!(map.observe(200_000, 200 * MS).taken_ns, None);
    }

    #[test]
    fn a_backlog_drained_at_connect_is_not_the_reference() {
        // At connect the port holds 2 s of old samples, drained in 40 ms;
        // then the live stream. The map settles on the live stream.
        let mut map = ClockMap::new(ClockSettings::default());
        let connect = 10_000 * MS;
        for k in 0..2000i64 {
            let taken = connect - 2000 * MS + k * MS;
            map.observe((taken / 1000) as u32, connect + k * 20_000);
        }
        for k in 0..200i64 {
            let taken = connect + 40 * MS + k * MS;
            let host = taken + 200_000;
            let m = map.observe((taken / 1000) as u32, host);
            if let Some(est) = m.taken_ns {
                assert!((est - taken - 200_000).abs() < 100_000, "{}", est - taken);
            }
        }
    }

    #[test]
    fn any_numbers_map_without_panic() {
        let mut map = ClockMap::new(ClockSettings::default());
        let mut rng = Rng(9);
        for _ in 0..100_000 {
            let d = (rng.next() * u32::MAX as f64) as u32;
            let h = ((rng.next() - 0.5) * i64::MAX as f64) as i64;
            let _ = map.observe(d, h);
        }
        for h in [i64::MIN, -1, 0, i64::MAX] {
            let _ = map.observe(0, h);
            let _ = map.observe(u32::MAX, h);
        }
    }
}
