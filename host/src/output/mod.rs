//! Where the bridge's data goes besides the controller: recordings.

pub mod monitor;
pub mod record;
