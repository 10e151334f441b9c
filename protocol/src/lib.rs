//! The mocas wire protocol: what the Touch Board firmware and the host bridge
//! say to each other over USB CDC or USART1.
//!
//! A message is serialised with [postcard], followed by a CRC-16 of those
//! bytes, COBS-encoded and wrapped in `0x00` delimiters (see [`frame`]).
//! [`Deframer`] turns an arbitrary byte stream back into messages and resyncs
//! after any damage. The crate is `no_std` and never allocates, so the AVR
//! firmware uses the same code as the host. The byte-level specification is
//! `docs/protocol.md`.
#![no_std]
#![deny(unsafe_code, missing_docs)]

// The Arbitrary derive (fuzzing only) names `std` paths.
#[cfg(any(test, feature = "arbitrary"))]
extern crate std;

pub mod codec;
pub mod crc;
pub mod deframer;
pub mod error;
pub mod frame;
pub mod link;
pub mod message;
pub mod schema;
mod stuff;

pub use codec::{decode_command, encode_device_frame, encode_sample_frame};
pub use deframer::{Deframer, DeframerStats, Feed};
pub use error::{DecodeError, EncodeError};
pub use frame::{
    decode_frame, encode_command_frame, encode_frame, frame_payload, FromPayload, MAX_COMMAND_FRAME_LEN,
    MAX_DEVICE_FRAME_LEN,
};
pub use message::*;
pub use schema::{schema_hash_accepted, Schema, PROTOCOL_VERSION, SCHEMA_HASH, WIRE_COMPATIBLE_SCHEMA_HASHES};
