//! Versioning: the protocol version and a hash of the message layout.
//!
//! The layout is derived from the message types themselves: every type in
//! `message.rs` derives [`Schema`] (postcard's `Schema` derive, pointed at
//! this module's data model), and a `const fn` walks the types from
//! [`DeviceMessage`] and [`Command`] and writes the schema text
//! ([`SCHEMA`]) that docs/protocol.md (section 10.1) specifies. Its FNV-1a
//! hash is [`SCHEMA_HASH`]. All of it is evaluated by the compiler: the
//! firmware holds the four bytes of the hash and nothing else of this module.
//! A change to a message changes the text and the hash with no second edit.

use crate::message::{Command, DeviceMessage};

/// Bumped whenever a change makes old and new peers misread each other.
pub const PROTOCOL_VERSION: u16 = 2;

/// A type the schema text can describe. Derived for the messages by
/// `#[derive(Schema)]` with `#[postcard(crate = crate)]`; implemented here
/// for the integer types and arrays the messages use.
pub trait Schema {
    /// The type's shape.
    const SCHEMA: &'static NamedType;
}

/// A type with its name (the Rust name for the messages' types).
#[derive(Debug)]
pub struct NamedType {
    /// The type's name.
    pub name: &'static str,
    /// Its shape.
    pub ty: &'static DataModelType,
}

/// The shapes the derive produces, plus the integers and arrays.
#[derive(Debug)]
pub enum DataModelType {
    /// `u8`: one byte.
    U8,
    /// `u16`: a varint.
    U16,
    /// `u32`: a varint.
    U32,
    /// `i16`: a zigzagged varint.
    I16,
    /// `[item; len]`: the elements, no length prefix.
    Array {
        /// The element type.
        item: &'static NamedType,
        /// The number of elements.
        len: usize,
    },
    /// A struct with named fields.
    Struct(&'static [&'static NamedValue]),
    /// A struct with one unnamed field.
    NewtypeStruct(&'static NamedType),
    /// A struct with several unnamed fields (not used by the messages).
    TupleStruct(&'static [&'static NamedType]),
    /// A struct without fields (not used by the messages).
    UnitStruct,
    /// An enum: its variants in declaration (wire) order.
    Enum(&'static [&'static NamedVariant]),
}

/// A named field.
#[derive(Debug)]
pub struct NamedValue {
    /// The field's name.
    pub name: &'static str,
    /// Its type.
    pub ty: &'static NamedType,
}

/// An enum variant.
#[derive(Debug)]
pub struct NamedVariant {
    /// The variant's name.
    pub name: &'static str,
    /// Its fields.
    pub ty: &'static DataModelVariant,
}

/// The fields of an enum variant.
#[derive(Debug)]
pub enum DataModelVariant {
    /// No fields.
    UnitVariant,
    /// One unnamed field.
    NewtypeVariant(&'static NamedType),
    /// Several unnamed fields (not used by the messages).
    TupleVariant(&'static [&'static NamedType]),
    /// Named fields.
    StructVariant(&'static [&'static NamedValue]),
}

macro_rules! primitive {
    ($($t:ty => $v:ident),*) => {$(
        impl Schema for $t {
            const SCHEMA: &'static NamedType = &NamedType { name: stringify!($t), ty: &DataModelType::$v };
        }
    )*};
}
primitive!(u8 => U8, u16 => U16, u32 => U32, i16 => I16);

impl<T: Schema, const N: usize> Schema for [T; N] {
    const SCHEMA: &'static NamedType = &NamedType {
        name: "array",
        ty: &DataModelType::Array {
            item: T::SCHEMA,
            len: N,
        },
    };
}

/// The schema text's last definition: the framing of docs/protocol.md
/// section 2, which no type describes.
const FRAME: &str = "frame=0x00,COBS(postcard||crc16_ibm3740_le),0x00";

/// Room for the schema text (1,232 bytes today).
const CAPACITY: usize = 2048;
/// Room for the names of the defined types (13 today).
const MAX_TYPES: usize = 32;

/// The schema text being written, and the types already defined in it.
struct Text {
    bytes: [u8; CAPACITY],
    len: usize,
    defined: [&'static str; MAX_TYPES],
    defined_len: usize,
}

impl Text {
    const fn new() -> Text {
        Text {
            bytes: [0; CAPACITY],
            len: 0,
            defined: [""; MAX_TYPES],
            defined_len: 0,
        }
    }

    const fn str(&mut self, s: &str) {
        let s = s.as_bytes();
        assert!(self.len + s.len() <= CAPACITY, "schema text: CAPACITY too small");
        let mut i = 0;
        while i < s.len() {
            self.bytes[self.len + i] = s[i];
            i += 1;
        }
        self.len += s.len();
    }

    const fn number(&mut self, n: usize) {
        if n >= 10 {
            self.number(n / 10);
        }
        let digit = [b'0' + (n % 10) as u8];
        // One ASCII digit is always valid UTF-8.
        match core::str::from_utf8(&digit) {
            Ok(s) => self.str(s),
            Err(_) => unreachable!(),
        }
    }

    const fn is_defined(&self, name: &str) -> bool {
        let mut i = 0;
        while i < self.defined_len {
            if str_eq(self.defined[i], name) {
                return true;
            }
            i += 1;
        }
        false
    }

    /// How a field names `t`: `u8`, `[i16;12]`, or the type's name.
    const fn reference(&mut self, t: &'static NamedType) {
        match t.ty {
            DataModelType::Array { item, len } => {
                self.str("[");
                self.reference(item);
                self.str(";");
                self.number(*len);
                self.str("]");
            }
            _ => self.str(t.name),
        }
    }

    /// `name:type,…` of named fields.
    const fn fields(&mut self, fields: &'static [&'static NamedValue]) {
        let mut i = 0;
        while i < fields.len() {
            if i > 0 {
                self.str(",");
            }
            self.str(fields[i].name);
            self.str(":");
            self.reference(fields[i].ty);
            i += 1;
        }
    }

    /// Writes the definition of `t` unless it is an integer, an array or
    /// already written, then (depth first, in field and variant order) the
    /// definitions of the types it uses.
    const fn define(&mut self, t: &'static NamedType) {
        match t.ty {
            DataModelType::U8 | DataModelType::U16 | DataModelType::U32 | DataModelType::I16 => return,
            DataModelType::Array { item, .. } => return self.define(item),
            _ => {}
        }
        if self.is_defined(t.name) {
            return;
        }
        assert!(self.defined_len < MAX_TYPES, "schema text: MAX_TYPES too small");
        self.defined[self.defined_len] = t.name;
        self.defined_len += 1;
        self.str(t.name);
        match t.ty {
            DataModelType::Struct(fields) => {
                self.str("{");
                self.fields(fields);
                self.str("};");
                let mut i = 0;
                while i < fields.len() {
                    self.define(fields[i].ty);
                    i += 1;
                }
            }
            DataModelType::NewtypeStruct(inner) => {
                self.str("(");
                self.reference(inner);
                self.str(");");
                self.define(inner);
            }
            DataModelType::Enum(variants) => {
                self.str("=");
                let mut i = 0;
                while i < variants.len() {
                    if i > 0 {
                        self.str("|");
                    }
                    self.str(variants[i].name);
                    match variants[i].ty {
                        DataModelVariant::UnitVariant => {}
                        DataModelVariant::NewtypeVariant(inner) => {
                            self.str("(");
                            self.reference(inner);
                            self.str(")");
                        }
                        DataModelVariant::StructVariant(fields) => {
                            self.str("{");
                            self.fields(fields);
                            self.str("}");
                        }
                        DataModelVariant::TupleVariant(_) => panic!("schema text: tuple variants have no notation"),
                    }
                    i += 1;
                }
                self.str(";");
                let mut i = 0;
                while i < variants.len() {
                    match variants[i].ty {
                        DataModelVariant::NewtypeVariant(inner) => self.define(inner),
                        DataModelVariant::StructVariant(fields) => {
                            let mut j = 0;
                            while j < fields.len() {
                                self.define(fields[j].ty);
                                j += 1;
                            }
                        }
                        _ => {}
                    }
                    i += 1;
                }
            }
            _ => panic!("schema text: tuple and unit structs have no notation"),
        }
    }
}

const fn str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// `mocas/<version>;`, the definitions from [`DeviceMessage`] then
/// [`Command`], and the framing.
const RENDERED: Text = {
    let mut text = Text::new();
    text.str("mocas/");
    text.number(PROTOCOL_VERSION as usize);
    text.str(";");
    text.define(<DeviceMessage as Schema>::SCHEMA);
    text.define(<Command as Schema>::SCHEMA);
    text.str(FRAME);
    text
};

const SCHEMA_BYTES: [u8; RENDERED.len] = {
    let mut bytes = [0; RENDERED.len];
    let mut i = 0;
    while i < bytes.len() {
        bytes[i] = RENDERED.bytes[i];
        i += 1;
    }
    bytes
};

/// The text description of every message in wire order that
/// [`SCHEMA_HASH`] hashes, derived from the types (see the module doc);
/// docs/protocol.md section 10.1 prints it and says how to hash it.
pub const SCHEMA: &str = match core::str::from_utf8(&SCHEMA_BYTES) {
    Ok(text) => text,
    Err(_) => panic!("the schema text is ASCII"),
};

/// 32-bit FNV-1a of [`SCHEMA`], computed at compile time.
pub const SCHEMA_HASH: u32 = fnv1a_32(SCHEMA.as_bytes());

/// Earlier hashes of this protocol version whose messages go on the wire
/// byte for byte as this version's, which a host accepts too (a board not
/// yet reflashed, a recording made with it).
///
/// - `0x78596b73`: the hand-written schema text before it was derived from
///   the types (the same definitions in another order) and before the
///   `command` of `CommandAccepted`/`CommandRejected` was a `CommandKind`
///   (encoded as the same varint index as the `u8` it was).
///   `protocol/tests/spec.rs` checks both.
pub const WIRE_COMPATIBLE_SCHEMA_HASHES: &[u32] = &[0x7859_6b73];

/// Whether a device announcing `schema_hash` speaks this version's bytes:
/// [`SCHEMA_HASH`] or one of [`WIRE_COMPATIBLE_SCHEMA_HASHES`].
pub fn schema_hash_accepted(schema_hash: u32) -> bool {
    schema_hash == SCHEMA_HASH || WIRE_COMPATIBLE_SCHEMA_HASHES.contains(&schema_hash)
}

/// 32-bit FNV-1a (offset basis 0x811C9DC5, prime 0x01000193, as published by
/// Fowler, Noll and Vo).
pub const fn fnv1a_32(bytes: &[u8]) -> u32 {
    let mut hash: u32 = 0x811C_9DC5;
    let mut i = 0;
    while i < bytes.len() {
        hash ^= bytes[i] as u32;
        hash = hash.wrapping_mul(0x0100_0193);
        i += 1;
    }
    hash
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_published_vectors() {
        // Test vectors from the FNV reference implementation's test suite.
        assert_eq!(fnv1a_32(b""), 0x811C_9DC5);
        assert_eq!(fnv1a_32(b"a"), 0xE40C_292C);
        assert_eq!(fnv1a_32(b"foobar"), 0xBF9C_F968);
    }

    #[test]
    fn numbers_are_written_in_decimal() {
        let mut text = Text::new();
        text.number(0);
        text.str(",");
        text.number(12);
        text.str(",");
        text.number(1024);
        assert_eq!(&text.bytes[..text.len], b"0,12,1024");
    }

    #[derive(postcard_derive::Schema)]
    #[postcard(crate = crate)]
    #[allow(dead_code)]
    struct Probe {
        flags: Flags,
        level: u8,
        deltas: [i16; 3],
        mode: Mode,
        again: Flags,
    }

    #[derive(postcard_derive::Schema)]
    #[postcard(crate = crate)]
    #[allow(dead_code)]
    struct Flags(u16);

    #[derive(postcard_derive::Schema)]
    #[postcard(crate = crate)]
    #[allow(dead_code)]
    enum Mode {
        Off,
        Fixed(u32),
        Ramp { from: u16, to: [Flags; 2] },
    }

    fn text_of(t: &'static NamedType) -> std::string::String {
        let mut text = Text::new();
        text.define(t);
        std::string::String::from_utf8(text.bytes[..text.len].to_vec()).unwrap()
    }

    #[test]
    fn the_text_follows_the_types() {
        // Each type once, in the order a depth-first walk meets it; fields
        // and variants in declaration order.
        assert_eq!(
            text_of(<Probe as Schema>::SCHEMA),
            "Probe{flags:Flags,level:u8,deltas:[i16;3],mode:Mode,again:Flags};\
             Flags(u16);\
             Mode=Off|Fixed(u32)|Ramp{from:u16,to:[Flags;2]};"
        );
    }

    #[test]
    fn the_hash_is_the_hash_of_the_text() {
        assert_eq!(SCHEMA_HASH, fnv1a_32(SCHEMA.as_bytes()));
        assert!(SCHEMA.starts_with("mocas/2;DeviceMessage=Hello(DeviceInfo)|"));
        assert!(SCHEMA.ends_with(";Command=RequestInfo|RecaptureBaseline|SetSamplePeriod{period_us:u32}|SetFilter{shift:u8}|EnterBootloader;frame=0x00,COBS(postcard||crc16_ibm3740_le),0x00"));
    }
}
