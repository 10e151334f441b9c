//! The messages: device → host ([`DeviceMessage`]) and host → device
//! ([`Command`]).
//!
//! Field order is wire order. The schema text (`schema.rs`) is derived from
//! these types, so any change here other than a new status bit (a field, an
//! enum variant even at the end, a reordering, a renaming) changes
//! [`crate::SCHEMA_HASH`] by itself; one that old peers would misread also
//! needs a new [`crate::PROTOCOL_VERSION`] (docs/protocol.md, section 10).

use postcard::experimental::max_size::MaxSize;
use postcard_derive::Schema;
use serde::{Deserialize, Serialize};

/// The MPR121 has twelve electrodes; every sample carries all twelve slots so
/// the layout does not depend on how many are enabled.
pub const MAX_ELECTRODES: usize = 12;

/// Everything the Touch Board sends.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub enum DeviceMessage {
    /// Sent once after reset and in answer to [`Command::RequestInfo`].
    Hello(DeviceInfo),
    /// One sensor sample, at the configured sample period.
    Sample(Sample),
    /// Something happened that a sample's status flags cannot say.
    Event(Event),
}

/// Firmware version, semantic-versioning style.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub struct FirmwareVersion {
    /// Incompatible changes.
    pub major: u8,
    /// Added features.
    pub minor: u8,
    /// Fixes.
    pub patch: u8,
}

/// Who the device is and how it is configured right now.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub struct DeviceInfo {
    /// [`crate::PROTOCOL_VERSION`] of the firmware's protocol crate.
    pub protocol_version: u16,
    /// [`crate::SCHEMA_HASH`] of the firmware's protocol crate. A host refuses
    /// a peer whose hash differs from its own.
    pub schema_hash: u32,
    /// Version of the firmware itself.
    pub firmware_version: FirmwareVersion,
    /// Electrodes enabled, 1..=12, counted from ELE0. Slots above this count
    /// in [`Sample::deltas`] are always zero.
    pub electrode_count: u8,
    /// Time between samples in microseconds.
    pub sample_period_us: u32,
    /// Shift of the first-order low-pass on the deltas (`0` = off); see
    /// [`Command::SetFilter`].
    pub filter_shift: u8,
    /// The MPR121 registers actually in force, read back from the chip.
    pub sensor: SensorConfig,
}

/// MPR121 configuration read back from the chip, as raw register values.
///
/// Raw values are sent instead of decoded ones so that nothing is lost; the
/// register meanings are in the MPR121 datasheet (register map, section 5).
/// `Default` is all zeros: what a hello reports when the chip cannot be read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub struct SensorConfig {
    /// AFE configuration 1 (0x5C): FFI and global CDC.
    pub afe1: u8,
    /// AFE configuration 2 (0x5D): CDT, SFI and ESI.
    pub afe2: u8,
    /// Electrode configuration (0x5E): CL, ELEPROX and ELE bits.
    pub ecr: u8,
    /// Auto-configuration control 0 (0x7B).
    pub auto_config: u8,
    /// Auto-configuration upper-side limit (0x7D).
    pub usl: u8,
    /// Auto-configuration lower-side limit (0x7E).
    pub lsl: u8,
    /// Auto-configuration target level (0x7F).
    pub target_level: u8,
    /// Per-electrode charge current CDCx (0x5F..), µA, 0 = use global.
    pub cdc: [u8; MAX_ELECTRODES],
    /// Per-electrode charge time CDTx (0x6C..), two electrodes a byte.
    pub cdt: [u8; MAX_ELECTRODES / 2],
    /// What auto-configuration found: the out-of-range status (0x02, 0x03)
    /// as [`Event::OutOfRange`] reports it — bits 0–11 the electrodes out
    /// of range, bit 12 proximity, bit 14 auto-reconfiguration failed,
    /// bit 15 auto-configuration failed (or did not finish in time).
    pub out_of_range: u16,
}

/// Per-sample status bits. Unknown bits are kept, not rejected, so that a
/// newer firmware can add flags without breaking an older host.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub struct StatusFlags(pub u16);

impl StatusFlags {
    /// The MPR121 reports over-current on its REXT pin (register 0x01 bit 7).
    pub const OVER_CURRENT: u16 = 1 << 0;
    /// The last bus transaction failed; the deltas are the previous ones.
    pub const I2C_ERROR: u16 = 1 << 1;
    /// At least one electrode is at the end of its range (filtered data at 0
    /// or at the 10-bit maximum): its force is a lower bound.
    pub const SATURATED: u16 = 1 << 2;
    /// A baseline capture is in progress: the deltas are zero until it ends.
    pub const BASELINE_CAPTURING: u16 = 1 << 3;
    /// The last capture attempt saw the cover move (spread above limit) and
    /// was retried instead of locking a wrong baseline.
    pub const NOT_AT_REST: u16 = 1 << 4;
    /// The low-pass filter is on.
    pub const FILTERED: u16 = 1 << 5;
    /// Auto-configuration failed or an electrode is out of range (the
    /// MPR121's out-of-range status was not zero at its last read; see
    /// [`Event::OutOfRange`]): the counts may sit outside the chip's limits.
    pub const OUT_OF_RANGE: u16 = 1 << 6;

    /// No flag set.
    pub const fn empty() -> Self {
        StatusFlags(0)
    }
    /// Whether every bit of `flag` is set.
    pub const fn contains(self, flag: u16) -> bool {
        self.0 & flag == flag
    }
    /// Sets `flag`.
    pub fn insert(&mut self, flag: u16) {
        self.0 |= flag;
    }
    /// Clears `flag`.
    pub fn remove(&mut self, flag: u16) {
        self.0 &= !flag;
    }
    /// Sets or clears `flag`.
    pub fn set(&mut self, flag: u16, on: bool) {
        if on {
            self.insert(flag)
        } else {
            self.remove(flag)
        }
    }
}

/// One sample of all electrodes (`Default`: all zeros).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub struct Sample {
    /// Increments by one for every sample taken, sent or dropped; wraps at
    /// 2³². A gap the host sees that `dropped_frames` does not explain was
    /// lost on the link.
    pub sequence: u32,
    /// Device clock in microseconds when the sample was read; wraps every
    /// 2³² µs (71.6 minutes).
    pub timestamp_us: u32,
    /// See [`StatusFlags`].
    pub status: StatusFlags,
    /// Samples the device has discarded since reset because the transport
    /// could not take them (cumulative, wrapping).
    pub dropped_frames: u32,
    /// Baseline minus filtered data per electrode, in counts (10-bit data, so
    /// -1023..=1023). Positive means more capacitance: a push.
    pub deltas: [i16; MAX_ELECTRODES],
}

/// Why the chip was last reset, from MCUSR.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub enum ResetCause {
    /// Power-on reset.
    PowerOn,
    /// Reset pin.
    External,
    /// Brown-out detector.
    BrownOut,
    /// Watchdog timeout: the firmware hung and was restarted.
    Watchdog,
    /// JTAG or none of the above.
    Other,
}

/// Kinds of I2C failure the firmware distinguishes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub enum BusFault {
    /// No device acknowledged its address.
    AddressNack,
    /// The device refused a data byte.
    DataNack,
    /// Another master, or noise, took the bus.
    ArbitrationLost,
    /// A bus operation did not complete in time.
    Timeout,
    /// SDA was held low and had to be freed by clocking SCL.
    BusStuck,
    /// The sensor answered but its registers were not what was written.
    Verify,
}

/// Reasons a command is refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub enum CommandError {
    /// A parameter is outside the range the device supports.
    OutOfRange,
    /// The device cannot do this now (for example while re-initialising).
    Busy,
}

/// Which [`Command`] an [`Event::CommandAccepted`] or
/// [`Event::CommandRejected`] answers: the command's variant without its
/// fields. Its variants are [`Command`]'s, in the same order, so on the wire
/// it is the command's variant index (one byte for all five).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
#[repr(u8)]
pub enum CommandKind {
    /// [`Command::RequestInfo`].
    RequestInfo,
    /// [`Command::RecaptureBaseline`].
    RecaptureBaseline,
    /// [`Command::SetSamplePeriod`].
    SetSamplePeriod,
    /// [`Command::SetFilter`].
    SetFilter,
    /// [`Command::EnterBootloader`].
    EnterBootloader,
}

/// Things that happen outside the sample stream.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub enum Event {
    /// The firmware started; sent before the first hello.
    Boot {
        /// What reset the chip.
        cause: ResetCause,
    },
    /// An I2C transaction with the MPR121 failed.
    BusFault {
        /// What went wrong.
        fault: BusFault,
        /// Failures in a row so far, including this one.
        consecutive: u16,
    },
    /// The MPR121 was reset and configured again after bus faults.
    SensorRecovered {
        /// Failed attempts before this one succeeded.
        failed_attempts: u16,
    },
    /// A baseline was locked.
    BaselineCaptured {
        /// The baseline per electrode in 10-bit counts.
        baseline: [u16; MAX_ELECTRODES],
        /// Largest max−min seen on one electrode during the capture.
        spread: u16,
    },
    /// A capture attempt saw the cover move and was discarded.
    BaselineNotAtRest {
        /// Largest max−min seen on one electrode during the attempt.
        spread: u16,
        /// The electrode with that spread (0-based).
        electrode: u8,
    },
    /// A command was carried out.
    CommandAccepted {
        /// Which command.
        command: CommandKind,
    },
    /// A command could not be carried out.
    CommandRejected {
        /// Which command.
        command: CommandKind,
        /// Why.
        reason: CommandError,
    },
    /// Frames on the command link that could not be decoded, since reset.
    /// Sent whenever the count changes, at most once per second.
    CommandLinkErrors {
        /// Total damaged or unknown command frames since reset.
        total: u16,
    },
    /// The MPR121's out-of-range status changed (sent after each start-up
    /// that finds it non-zero, and whenever a later status read differs).
    OutOfRange {
        /// Registers 0x02 (low byte) and 0x03: bits 0–11 electrodes out of
        /// range, bit 12 proximity, bit 14 auto-reconfiguration failed, bit
        /// 15 auto-configuration failed (also set by the firmware when the
        /// charge search did not finish within the start-up wait).
        status: u16,
    },
}

/// Everything the host sends.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize, Schema)]
#[postcard(crate = crate)]
#[cfg_attr(feature = "arbitrary", derive(arbitrary::Arbitrary))]
pub enum Command {
    /// Answer with a [`DeviceMessage::Hello`].
    RequestInfo,
    /// Capture a new baseline (the cover must be at rest).
    RecaptureBaseline,
    /// Change the sample period; the MPR121's ESI is set to match. Valid:
    /// 1000..=128000 µs, rounded down to a power of two milliseconds.
    SetSamplePeriod {
        /// Microseconds between samples.
        period_us: u32,
    },
    /// Set the low-pass on the deltas: `y += (x − y) / 2^shift`, `0` = off,
    /// at most 6.
    SetFilter {
        /// The shift.
        shift: u8,
    },
    /// Reset into the Caterina bootloader for flashing.
    EnterBootloader,
}

impl Command {
    /// Which command this is, as [`Event::CommandAccepted`] and
    /// [`Event::CommandRejected`] name it.
    pub const fn kind(&self) -> CommandKind {
        match self {
            Command::RequestInfo => CommandKind::RequestInfo,
            Command::RecaptureBaseline => CommandKind::RecaptureBaseline,
            Command::SetSamplePeriod { .. } => CommandKind::SetSamplePeriod,
            Command::SetFilter { .. } => CommandKind::SetFilter,
            Command::EnterBootloader => CommandKind::EnterBootloader,
        }
    }
}
