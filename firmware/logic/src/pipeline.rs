//! The hardware-independent sampling pipeline.

pub mod baseline;
pub mod filter;
pub mod phase;
pub mod sampler;

pub use baseline::{BaselineCapture, CaptureStep};
pub use filter::LowPass;
pub use phase::{PhaseLock, PhaseStep};
pub use sampler::{Sampler, SamplerConfig};
