//! Where the bridge's data goes besides the controller: recordings.

pub mod record;
