//! The latest tactile input for the robot loop: what the bridge decoded,
//! in a lock-free cell the 1 kHz loop reads.

use super::seqlock::{self, get_f64, put_f64, SeqReader, SeqWriter, Words};
use super::{instant_to_ns, ns_to_instant};
use crate::control::UNSEEN_LINK_LATENCY;
use crate::pipeline::tactile::{TactileState, TAXELS};
use std::time::{Duration, Instant};

/// The newest sample and whether the link may be used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TactileInput {
    /// Link up, device checked (a compatible hello), not awaiting one.
    pub usable: bool,
    /// The sample is flagged invalid (or there is none).
    pub invalid: bool,
    /// When the device took it, on the host's clock (`None`: unknown age).
    pub taken: Option<Instant>,
    /// Device sequence number.
    pub sequence: u32,
    /// Device time, µs (wrapping).
    pub device_time_us: u32,
    /// Base wrench Fx, Fy (N), Mz (N·m), base frame.
    pub wrench: [f64; 3],
    /// Per-taxel forces, N.
    pub forces_n: [f64; TAXELS],
    /// Taxels not healthy (bit i: taxel i): their sides are blind.
    pub blind: u16,
}

impl TactileInput {
    /// From the bridge's state (no sample: invalid).
    pub fn from_state(state: &TactileState) -> Self {
        let h = &state.health;
        let usable = h.link_up && !h.incompatible && !h.awaiting_hello;
        match &state.sample {
            Some(s) => TactileInput {
                usable,
                invalid: s.invalid,
                taken: s.taken,
                sequence: s.sequence,
                device_time_us: s.device_time_us,
                wrench: s.wrench.to_array(),
                forces_n: s.forces_n,
                blind: h.cover.blind,
            },
            None => TactileInput {
                usable,
                invalid: true,
                taken: None,
                sequence: 0,
                device_time_us: 0,
                wrench: [0.0; 3],
                forces_n: [0.0; TAXELS],
                blind: h.cover.blind,
            },
        }
    }

    /// Its age at `now` (the link's unseen latency counted, as the feed
    /// does) when it is usable, valid and no older than `staleness`.
    pub fn fresh_age(&self, now: Instant, staleness: Duration) -> Option<Duration> {
        if !self.usable || self.invalid {
            return None;
        }
        let age = now.saturating_duration_since(self.taken?) + UNSEEN_LINK_LATENCY;
        (age <= staleness).then_some(age)
    }
}

const FLAGS: usize = 0;
const TAKEN: usize = 1;
const IDS: usize = 2;
const WRENCH: usize = 3;
const FORCES: usize = 6;

impl Words for TactileInput {
    const WORDS: usize = FORCES + TAXELS;

    fn store(&self, w: &mut [u64]) {
        w[FLAGS] = self.usable as u64 | (self.invalid as u64) << 1 | u64::from(self.blind) << 16;
        w[TAKEN] = instant_to_ns(self.taken);
        w[IDS] = self.sequence as u64 | (self.device_time_us as u64) << 32;
        put_f64(w, WRENCH, &self.wrench);
        put_f64(w, FORCES, &self.forces_n);
    }

    fn load(w: &[u64]) -> Self {
        TactileInput {
            usable: w[FLAGS] & 1 == 1,
            invalid: w[FLAGS] & 2 == 2,
            blind: (w[FLAGS] >> 16) as u16,
            taken: ns_to_instant(w[TAKEN]),
            sequence: w[IDS] as u32,
            device_time_us: (w[IDS] >> 32) as u32,
            wrench: get_f64(w, WRENCH),
            forces_n: get_f64(w, FORCES),
        }
    }
}

/// The bridge's end.
pub type TactileWriter = SeqWriter<TactileInput>;
/// The robot loop's end.
pub type TactileReader = SeqReader<TactileInput>;

/// A new tactile cell.
pub fn channel() -> (TactileWriter, TactileReader) {
    // Fix the epoch before any instant is stored.
    let _ = super::epoch();
    seqlock::channel()
}

/// Copies every change of the bridge's tactile state into `writer` until
/// the state closes.
pub async fn forward(mut tactile: tokio::sync::watch::Receiver<TactileState>, mut writer: TactileWriter) {
    loop {
        let input = TactileInput::from_state(&tactile.borrow_and_update());
        writer.write(&input);
        if tactile.changed().await.is_err() {
            // Closed: what is left goes stale by its age.
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_the_cell() {
        let (mut w, mut r) = channel();
        let now = Instant::now();
        let v = TactileInput {
            usable: true,
            invalid: false,
            taken: Some(now),
            sequence: 0xdead_beef,
            device_time_us: 0x1234_5678,
            wrench: [-1.5, 2.0, 0.25],
            forces_n: [3.0; TAXELS],
            blind: 0x0402,
        };
        w.write(&v);
        let got = r.read().unwrap();
        assert_eq!(got.sequence, v.sequence);
        assert_eq!(got.device_time_us, v.device_time_us);
        assert_eq!(got.wrench, v.wrench);
        assert_eq!(got.forces_n, v.forces_n);
        assert!(got.usable && !got.invalid);
        // Instants survive to the nanosecond.
        let d = got.taken.unwrap().max(now) - got.taken.unwrap().min(now);
        assert!(d < Duration::from_micros(1), "{d:?}");
        let staleness = Duration::from_millis(20);
        assert!(got.fresh_age(now + Duration::from_millis(10), staleness).is_some());
        assert!(got.fresh_age(now + Duration::from_millis(20), staleness).is_none());
        let none = TactileInput::from_state(&TactileState::default());
        assert!(none.fresh_age(now, staleness).is_none());
    }
}
