//! MPR121 register addresses and bit fields (NXP MPR121 datasheet rev. 4,
//! section 5 "Register map", and application note AN3944 for the
//! auto-configuration registers).

/// Touch status ELE0..ELE7 (read only).
pub const TOUCH_STATUS_L: u8 = 0x00;
/// Touch status ELE8..ELEPROX, over-current flag in bit 7 (read only).
pub const TOUCH_STATUS_H: u8 = 0x01;
/// Over-current flag in [`TOUCH_STATUS_H`].
pub const OVCF: u8 = 1 << 7;
/// Out-of-range status, low byte.
pub const OOR_STATUS_L: u8 = 0x02;
/// Out-of-range status bit 15 (register 0x03 bit 7): auto-configuration
/// failed (ACFF).
pub const OOR_ACFF: u16 = 1 << 15;
/// Out-of-range status bit 14: auto-reconfiguration failed (ARFF).
pub const OOR_ARFF: u16 = 1 << 14;
/// Electrode filtered data, 10 bits little-endian per electrode, ELE0 first.
pub const FILTERED_DATA: u8 = 0x04;
/// Baseline values, upper 8 of 10 bits, one byte per electrode.
pub const BASELINE: u8 = 0x1E;

/// Baseline filter: max half delta, rising (MHDR). The filter registers run
/// 0x2B..=0x40 in this order.
pub const MHDR: u8 = 0x2B;
/// Touch threshold of ELE0; touch/release pairs follow for each electrode.
pub const TOUCH_THRESHOLD_0: u8 = 0x41;
/// Debounce register.
pub const DEBOUNCE: u8 = 0x5B;
/// AFE configuration 1: FFI (bits 7:6) and global CDC (bits 5:0, µA).
pub const AFE1: u8 = 0x5C;
/// AFE configuration 2: CDT (bits 7:5), SFI (bits 4:3), ESI (bits 2:0).
pub const AFE2: u8 = 0x5D;
/// Electrode configuration: CL (7:6), ELEPROX_EN (5:4), ELE_EN (3:0).
pub const ECR: u8 = 0x5E;
/// Per-electrode charge current, ELE0..ELE11 (0x5F..=0x6A).
pub const CDC0: u8 = 0x5F;
/// Per-electrode charge time, two electrodes a byte (0x6C..=0x71).
pub const CDT0: u8 = 0x6C;
/// Auto-configuration control 0.
pub const ACCR0: u8 = 0x7B;
/// Auto-configuration control 1.
pub const ACCR1: u8 = 0x7C;
/// Auto-configuration upper-side limit.
pub const USL: u8 = 0x7D;
/// Auto-configuration lower-side limit.
pub const LSL: u8 = 0x7E;
/// Auto-configuration target level.
pub const TL: u8 = 0x7F;
/// Soft reset: writing [`SOFT_RESET_VALUE`] resets every register.
pub const SOFT_RESET: u8 = 0x80;
/// The value that triggers a soft reset.
pub const SOFT_RESET_VALUE: u8 = 0x63;

/// Number of registers the model and the driver know about (0x00..=0x80).
pub const REGISTER_COUNT: usize = 0x81;

/// AFE1 after power-on or soft reset (FFI = 6 samples, CDC = 16 µA).
pub const AFE1_RESET: u8 = 0x10;
/// AFE2 after power-on or soft reset (CDT = 0.5 µs, SFI = 4, ESI = 16 ms).
pub const AFE2_RESET: u8 = 0x24;

/// ECR: calibration-lock field, bits 7:6.
pub mod ecr {
    /// Shift of the CL field.
    pub const CL_SHIFT: u8 = 6;
    /// CL = 00: baseline tracking on, initial baseline from the first sample.
    pub const CL_TRACKING: u8 = 0b00 << CL_SHIFT;
    /// CL = 01: baseline tracking off. What force sensing needs: otherwise the
    /// chip's baseline slowly follows a sustained push and the delta decays.
    pub const CL_TRACKING_OFF: u8 = 0b01 << CL_SHIFT;
    /// CL = 10: tracking on, baseline loaded with the 5 high bits of data.
    pub const CL_TRACKING_LOAD5: u8 = 0b10 << CL_SHIFT;
    /// CL = 11: tracking on, baseline loaded with all 10 bits of data.
    pub const CL_TRACKING_LOAD10: u8 = 0b11 << CL_SHIFT;
    /// Mask of the CL field.
    pub const CL_MASK: u8 = 0b11 << CL_SHIFT;
    /// Mask of the proximity-enable field (bits 5:4).
    pub const ELEPROX_MASK: u8 = 0b11 << 4;
    /// Mask of the electrode-enable field (bits 3:0): electrodes ELE0..ELE(n-1)
    /// run when it holds n (1..=12); 0 is stop mode.
    pub const ELE_MASK: u8 = 0x0F;
}

/// ACCR0 bit fields.
pub mod accr0 {
    /// Auto-configuration enable.
    pub const ACE: u8 = 1 << 0;
    /// Auto-reconfiguration enable (on out-of-range).
    pub const ARE: u8 = 1 << 1;
    /// Baseline value adjust: BVA = 10 loads the baseline after configuring
    /// (must equal ECR's CL bits per AN3944; 01 here since tracking is off).
    pub const BVA_SHIFT: u8 = 2;
    /// Retry count shift (bits 5:4).
    pub const RETRY_SHIFT: u8 = 4;
    /// FFI field shift (bits 7:6), must match AFE1.
    pub const FFI_SHIFT: u8 = 6;
}

/// AFE1/AFE2 field helpers.
pub mod afe {
    /// FFI field shift in AFE1.
    pub const FFI_SHIFT: u8 = 6;
    /// Global CDC mask in AFE1 (0..=63 µA).
    pub const CDC_MASK: u8 = 0x3F;
    /// CDT field shift in AFE2.
    pub const CDT_SHIFT: u8 = 5;
    /// SFI field shift in AFE2.
    pub const SFI_SHIFT: u8 = 3;
    /// ESI field mask in AFE2.
    pub const ESI_MASK: u8 = 0x07;
}
