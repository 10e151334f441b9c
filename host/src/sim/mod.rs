//! Simulation: a Touch Board on a pseudo-terminal, driven by the real
//! firmware logic and the virtual MPR121.

pub mod board;
pub mod collision;
pub mod drift;
pub mod experiments;
pub mod plot;
pub mod reaction;
pub mod script;
pub mod world;

pub use board::{SimOptions, SimulatedBoard};
pub use script::TouchScript;

/// Bytes the simulated firmware sends, kept whole for the host's decoder:
/// the transport of the simulations that tick the firmware in-process
/// (`world`, `drift`).
#[derive(Default)]
pub(crate) struct Wire(pub(crate) Vec<u8>);

impl mocas_firmware::Transport for Wire {
    fn send(&mut self, frame: &[u8]) -> bool {
        self.0.extend_from_slice(frame);
        true
    }
}
