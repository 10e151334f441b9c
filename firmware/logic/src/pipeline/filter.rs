//! A first-order low-pass on the deltas in fixed point (no floating point on
//! the AVR): `y += (x − y) / 2^shift`, state kept with 8 fraction bits.

use mocas_protocol::MAX_ELECTRODES;

/// Largest shift accepted: 2⁶ samples ≈ 64 ms time constant at 1 kHz.
pub const MAX_SHIFT: u8 = 6;

/// The filter state for every electrode.
#[derive(Clone, Debug, Default)]
pub struct LowPass {
    shift: u8,
    /// y × 256 per electrode.
    state: [i32; MAX_ELECTRODES],
    primed: bool,
}

impl LowPass {
    /// A filter with `shift` (0 = pass-through), clamped to [`MAX_SHIFT`].
    pub fn new(shift: u8) -> Self {
        LowPass {
            shift: shift.min(MAX_SHIFT),
            state: [0; MAX_ELECTRODES],
            primed: false,
        }
    }

    /// The shift in force.
    pub fn shift(&self) -> u8 {
        self.shift
    }

    /// Changes the shift; the state restarts from the next input.
    pub fn set_shift(&mut self, shift: u8) {
        *self = LowPass::new(shift);
    }

    /// Forgets the state (after a new baseline).
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// Filters `deltas` in place.
    pub fn apply(&mut self, deltas: &mut [i16; MAX_ELECTRODES]) {
        if self.shift == 0 {
            return;
        }
        if !self.primed {
            // Start at the first input so a filter switched on mid-push does
            // not ramp up from zero.
            for (s, &d) in self.state.iter_mut().zip(deltas.iter()) {
                *s = i32::from(d) << 8;
            }
            self.primed = true;
            return;
        }
        for (s, d) in self.state.iter_mut().zip(deltas.iter_mut()) {
            let x = i32::from(*d) << 8;
            *s += (x - *s) >> self.shift;
            // Round to nearest: add half an LSB before the arithmetic shift.
            *d = ((*s + 128) >> 8) as i16;
        }
    }
}
