//! Offline tools beside the bridge: the force-rig fit behind
//! `mocas calibrate` ([`rig_fit`]).

pub mod rig_fit;
