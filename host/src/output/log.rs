//! Rate-limited logging of device events. A board in trouble can report a
//! fault a thousand times a second; the log keeps the first few of each
//! kind per window and then one line saying how many were left out, so a
//! flood neither fills the disk nor hides the other kinds.

use std::collections::HashMap;
use std::time::{Duration, Instant};

/// What to do with one event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Log it; `suppressed` events of its kind were left out before it.
    Log {
        /// Events of this kind not logged since the last line of it.
        suppressed: u64,
    },
    /// Leave it out (it is counted).
    Suppress,
}

/// Per kind: at most `burst` lines every `window`.
#[derive(Debug)]
pub struct RateLimit {
    burst: u32,
    window: Duration,
    kinds: HashMap<String, Window>,
}

#[derive(Debug)]
struct Window {
    started: Instant,
    logged: u32,
    suppressed: u64,
}

impl RateLimit {
    /// At most `burst` lines per kind every `window`.
    pub fn new(burst: u32, window: Duration) -> Self {
        RateLimit {
            burst,
            window,
            kinds: HashMap::new(),
        }
    }

    /// Decides for one event of `kind` at `now`.
    pub fn admit(&mut self, kind: &str, now: Instant) -> Verdict {
        let window = self.window;
        let w = self.kinds.entry(kind.to_string()).or_insert(Window {
            started: now,
            logged: 0,
            suppressed: 0,
        });
        if now.saturating_duration_since(w.started) >= window {
            w.started = now;
            w.logged = 0;
        }
        if w.logged < self.burst {
            w.logged += 1;
            let suppressed = std::mem::take(&mut w.suppressed);
            Verdict::Log { suppressed }
        } else {
            w.suppressed += 1;
            Verdict::Suppress
        }
    }

    /// Events left out and not yet reported, per kind.
    pub fn pending(&self) -> impl Iterator<Item = (&str, u64)> {
        self.kinds
            .iter()
            .filter(|(_, w)| w.suppressed > 0)
            .map(|(k, w)| (k.as_str(), w.suppressed))
    }
}

impl Default for RateLimit {
    /// Five lines per kind every ten seconds.
    fn default() -> Self {
        RateLimit::new(5, Duration::from_secs(10))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_is_cut_to_the_burst_and_the_rest_counted() {
        let mut limit = RateLimit::new(3, Duration::from_secs(10));
        let t0 = Instant::now();
        let mut logged = 0;
        for i in 0..2000u64 {
            if let Verdict::Log { .. } = limit.admit("BusFault", t0 + Duration::from_micros(500 * i)) {
                logged += 1;
            }
        }
        assert_eq!(logged, 3);
        assert_eq!(limit.pending().collect::<Vec<_>>(), vec![("BusFault", 1997)]);
        // The next window logs again and says how many were left out.
        assert_eq!(
            limit.admit("BusFault", t0 + Duration::from_secs(11)),
            Verdict::Log { suppressed: 1997 }
        );
        assert_eq!(limit.pending().count(), 0);
    }

    #[test]
    fn kinds_are_limited_apart() {
        let mut limit = RateLimit::new(1, Duration::from_secs(10));
        let t = Instant::now();
        assert_eq!(limit.admit("a", t), Verdict::Log { suppressed: 0 });
        assert_eq!(limit.admit("a", t), Verdict::Suppress);
        assert_eq!(limit.admit("b", t), Verdict::Log { suppressed: 0 });
    }
}
