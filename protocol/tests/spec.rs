//! The behaviours `docs/protocol.md` specifies, pinned against the crate: the
//! decoding edge cases (its `decode-cases` table is read from the document
//! and run through the real decoders), framing errors, a receiver joining
//! mid-stream, the framing rebuilt from the document's words alone, and the
//! schema text with its FNV-1a hash.
mod support;

use mocas_protocol::frame::{frame_payload, MAX_COMMAND_BODY_LEN, MAX_DEVICE_BODY_LEN};
use mocas_protocol::schema::SCHEMA;
use mocas_protocol::*;
use proptest::prelude::*;
use std::collections::HashMap;
use support::spec_doc::{self, frame_as_specified, hex, hex_bytes, split_top};
use support::*;

type CommandDeframer = Deframer<Command, MAX_COMMAND_BODY_LEN>;

/// Every result the host's de-framer gives for `stream`.
fn host_results(stream: &[u8]) -> Vec<Result<DeviceMessage, DecodeError>> {
    let mut deframer = HostDeframer::new();
    deframer.feed(stream).collect()
}

/// postcard's verdict on a whole command payload, in the crate's terms.
fn postcard_command(payload: &[u8]) -> Result<Command, DecodeError> {
    match postcard::take_from_bytes::<Command>(payload) {
        Ok((command, [])) => Ok(command),
        Ok(_) => Err(DecodeError::TrailingBytes),
        Err(_) => Err(DecodeError::Decode),
    }
}

// ---------------------------------------------------------------------------
// The decode-cases table

/// One line of the table: type, bytes, expected value (`None` = error).
struct Case {
    kind: String,
    bytes: Vec<u8>,
    value: Option<i64>,
    line: String,
}

fn decode_cases() -> Vec<Case> {
    let lines = spec_doc::block("text decode-cases");
    assert!(lines.len() >= 20, "the decode-cases table is there");
    lines
        .iter()
        .map(|line| {
            let (left, right) = line.split_once("->").unwrap_or_else(|| panic!("no '->' in {line:?}"));
            let (kind, bytes) = left.trim().split_once(' ').unwrap();
            let right = right.trim();
            Case {
                kind: kind.to_string(),
                bytes: hex_bytes(bytes),
                value: if right == "error" {
                    None
                } else {
                    Some(right.parse().unwrap_or_else(|_| panic!("bad value in {line:?}")))
                },
                line: line.clone(),
            }
        })
        .collect()
}

/// A sample payload with `field` bytes in the slot of field `index`
/// (0 sequence, 2 status, 4 = first delta) and every other field zero.
fn sample_payload_with(index: usize, field: &[u8]) -> Vec<u8> {
    let mut payload = vec![1u8]; // DeviceMessage::Sample
    for slot in 0..16 {
        if slot == index {
            payload.extend_from_slice(field);
        } else {
            payload.push(0);
        }
    }
    payload
}

fn decode_sample_field(index: usize, field: &[u8]) -> Result<Sample, DecodeError> {
    let results = host_results(&frame_as_specified(&sample_payload_with(index, field)));
    assert_eq!(results.len(), 1);
    match results.into_iter().next().unwrap() {
        Ok(DeviceMessage::Sample(sample)) => Ok(sample),
        Ok(other) => panic!("decoded as {other:?}"),
        Err(e) => Err(e),
    }
}

#[test]
fn decode_cases_table_matches_the_decoders() {
    let mut kinds = HashMap::new();
    for case in decode_cases() {
        *kinds.entry(case.kind.clone()).or_insert(0) += 1;
        let what = &case.line;
        match case.kind.as_str() {
            "u32" => {
                // The host's decoder (postcard), as a sample's sequence.
                let host = decode_sample_field(0, &case.bytes);
                match case.value {
                    Some(v) => assert_eq!(host.map(|s| i64::from(s.sequence)), Ok(v), "{what}"),
                    None => assert_eq!(host.map(|_| ()), Err(DecodeError::Decode), "{what}"),
                }
                // The firmware's command decoder and postcard, as a period.
                let mut payload = vec![2u8];
                payload.extend_from_slice(&case.bytes);
                let expected = case.value.map(|v| Command::SetSamplePeriod { period_us: v as u32 });
                assert_eq!(decode_command(&payload).ok(), expected, "{what} (firmware decoder)");
                assert_eq!(postcard_command(&payload).ok(), expected, "{what} (postcard)");
                if case.value.is_none() {
                    assert_eq!(decode_command(&payload), Err(DecodeError::Decode), "{what}");
                }
                // Through the firmware's de-framer: the value, or some error
                // (an over-long varint may already be an over-long frame).
                let mut deframer = CommandDeframer::new();
                let got: Vec<_> = deframer.feed(&frame_as_specified(&payload)).collect();
                assert_eq!(got.len(), 1, "{what}");
                assert_eq!(got[0].clone().ok(), expected, "{what} (framed command)");
            }
            "u16" => {
                let host = decode_sample_field(2, &case.bytes);
                match case.value {
                    Some(v) => assert_eq!(host.map(|s| i64::from(s.status.0)), Ok(v), "{what}"),
                    None => assert_eq!(host.map(|_| ()), Err(DecodeError::Decode), "{what}"),
                }
            }
            "i16" => {
                let host = decode_sample_field(4, &case.bytes);
                match case.value {
                    Some(v) => assert_eq!(host.map(|s| i64::from(s.deltas[0])), Ok(v), "{what}"),
                    None => assert_eq!(host.map(|_| ()), Err(DecodeError::Decode), "{what}"),
                }
            }
            "variant" => {
                let firmware = decode_command(&case.bytes);
                let postcard = postcard_command(&case.bytes);
                match case.value {
                    Some(v) => {
                        // Only the field-less commands can be a bare index.
                        assert!([0, 1, 4].contains(&v), "{what}: use a command without fields");
                        assert_eq!(firmware.map(|c| i64::from(c.kind() as u8)), Ok(v), "{what}");
                        assert_eq!(postcard.map(|c| i64::from(c.kind() as u8)), Ok(v), "{what}");
                    }
                    None => {
                        assert_eq!(firmware, Err(DecodeError::Decode), "{what}");
                        assert_eq!(postcard, Err(DecodeError::Decode), "{what}");
                    }
                }
            }
            other => panic!("unknown kind {other:?} in {what}"),
        }
    }
    for kind in ["u32", "u16", "i16", "variant"] {
        assert!(kinds.get(kind).copied().unwrap_or(0) >= 3, "the table covers {kind}");
    }
}

#[test]
fn every_u16_decodes_as_the_zigzag_inverse() {
    // Section 3: every u16 is an i16, n = (z >> 1) ^ -(z & 1).
    for z in (0..=u16::MAX).step_by(7).chain([u16::MAX - 1, u16::MAX]) {
        let mut varint = Vec::new();
        let mut v = u32::from(z);
        loop {
            let byte = (v & 0x7F) as u8;
            v >>= 7;
            if v == 0 {
                varint.push(byte);
                break;
            }
            varint.push(byte | 0x80);
        }
        let expected = ((z >> 1) as i16) ^ -((z & 1) as i16);
        assert_eq!(
            decode_sample_field(4, &varint).map(|s| s.deltas[0]),
            Ok(expected),
            "z = {z}"
        );
    }
}

#[test]
fn trailing_and_missing_bytes() {
    let mut payload = vec![2u8, 5, 0]; // Event::CommandAccepted { command: RequestInfo }
    assert_eq!(
        host_results(&frame_as_specified(&payload)),
        vec![Ok(DeviceMessage::Event(Event::CommandAccepted {
            command: CommandKind::RequestInfo
        }))]
    );
    payload.push(0);
    assert_eq!(
        host_results(&frame_as_specified(&payload)),
        vec![Err(DecodeError::TrailingBytes)]
    );
    assert_eq!(
        host_results(&frame_as_specified(&[2, 5])),
        vec![Err(DecodeError::Decode)]
    );
    assert_eq!(decode_command(&[0, 0]), Err(DecodeError::TrailingBytes));
    assert_eq!(decode_command(&[2]), Err(DecodeError::Decode));
    // A command kind is an enum: index 4 is the last one, 5 an error.
    assert_eq!(
        host_results(&frame_as_specified(&[2, 5, 4])),
        vec![Ok(DeviceMessage::Event(Event::CommandAccepted {
            command: CommandKind::EnterBootloader
        }))]
    );
    assert_eq!(
        host_results(&frame_as_specified(&[2, 5, 5])),
        vec![Err(DecodeError::Decode)]
    );
    // u8 fields take any value: an electrode 255 in an event decodes.
    assert_eq!(
        host_results(&frame_as_specified(&[2, 4, 0, 0xFF])),
        vec![Ok(DeviceMessage::Event(Event::BaselineNotAtRest {
            spread: 0,
            electrode: 255
        }))]
    );
    // No range check beyond the type: a SetFilter shift of 255 decodes.
    assert_eq!(decode_command(&[3, 0xFF]), Ok(Command::SetFilter { shift: 255 }));
}

#[test]
fn non_canonical_frames_with_a_good_crc_are_accepted() {
    // The worked example's sample with sequence 300 as five varint bytes.
    let mut payload = vec![
        1, 0xAC, 0x82, 0x80, 0x80, 0x00, 0xC0, 0x84, 0x3D, 0x20, 0x00, 0xA8, 0x01, 0x00, 0x05, 0x02,
    ];
    payload.extend([0u8; 8]);
    let results = host_results(&frame_as_specified(&payload));
    let Ok(DeviceMessage::Sample(sample)) = &results[0] else {
        panic!("{results:?}")
    };
    assert_eq!(
        (sample.sequence, sample.timestamp_us, sample.deltas[0], sample.deltas[2]),
        (300, 1_000_000, 84, -3)
    );
}

// ---------------------------------------------------------------------------
// Framing

#[test]
fn empty_bodies_are_nothing() {
    let mut deframer = HostDeframer::new();
    assert_eq!(deframer.feed(&[0, 0, 0, 0]).count(), 0);
    assert_eq!(deframer.stats(), DeframerStats::default());
}

#[test]
fn body_errors_by_kind() {
    // A code byte pointing past the end.
    assert_eq!(host_results(&[0, 0x03, 0x41, 0]), vec![Err(DecodeError::Cobs)]);
    // 0xFF can never fit a body of at most 58 bytes.
    assert_eq!(host_results(&[0, 0xFF, 0x41, 0]), vec![Err(DecodeError::Cobs)]);
    // Fewer than three decoded bytes: 02 41 is the single byte 41; 01 01 is 00.
    assert_eq!(host_results(&[0, 0x02, 0x41, 0]), vec![Err(DecodeError::TooShort)]);
    assert_eq!(host_results(&[0, 0x01, 0x01, 0]), vec![Err(DecodeError::TooShort)]);
    assert_eq!(
        host_results(&[0, 0x03, 0x41, 0x42, 0]),
        vec![Err(DecodeError::TooShort)]
    );
    // Three bytes but the wrong CRC.
    assert_eq!(
        host_results(&[0, 0x04, 0x41, 0x42, 0x43, 0]),
        vec![Err(DecodeError::Crc)]
    );
    // A CRC computed by the spec's bit-by-bit words over an undecodable
    // payload (variant 3 of DeviceMessage does not exist).
    assert_eq!(host_results(&frame_as_specified(&[3])), vec![Err(DecodeError::Decode)]);
}

#[test]
fn body_length_limit_is_the_largest_body() {
    // Exactly N non-zero bytes are a body (this one then fails its CRC);
    // N + 1 are overlong.
    let run = |n: usize| host_results(&[&[0u8][..], &vec![0x41; n], &[0]].concat());
    assert_eq!(run(MAX_DEVICE_BODY_LEN), vec![Err(DecodeError::Cobs)]);
    let body = [&[58u8][..], &[0x41; 57]].concat();
    assert_eq!(
        host_results(&[&[0u8][..], &body, &[0]].concat()),
        vec![Err(DecodeError::Crc)]
    );
    assert_eq!(run(MAX_DEVICE_BODY_LEN + 1), vec![Err(DecodeError::Overlong)]);
    assert_eq!(MAX_DEVICE_BODY_LEN, 58);
    assert_eq!(MAX_COMMAND_BODY_LEN, 9);
    // After an overlong run the next frame decodes.
    let sample = spec_doc::frame("sample");
    let stream = [&[7u8; 500][..], &sample].concat();
    let results = host_results(&stream);
    assert_eq!(results.len(), 2);
    assert_eq!(results[0], Err(DecodeError::Overlong));
    assert!(results[1].is_ok());
}

#[test]
fn a_receiver_joining_mid_stream() {
    // For every cut point of every example frame: the bytes from the cut on,
    // then a whole frame. Section 2.3: the tail is one failed body, except
    // when the cut is right after the leading delimiter; the next frame
    // always decodes.
    let frames: Vec<Vec<u8>> = spec_doc::names("hex frame=")
        .iter()
        .filter(|name| !name.starts_with("command-"))
        .map(|name| spec_doc::frame(name))
        .collect();
    assert!(frames.len() >= 3);
    let next = spec_doc::frame("sample");
    let (expected_next, _) = decode_all(&next);
    for frame in &frames {
        let (whole, _) = decode_all(frame);
        for cut in 1..frame.len() {
            let stream = [&frame[cut..], &next[..]].concat();
            let results = host_results(&stream);
            let good: Vec<_> = results.iter().filter_map(|r| r.clone().ok()).collect();
            let bad: Vec<_> = results.iter().filter_map(|r| r.clone().err()).collect();
            if cut == 1 {
                assert_eq!(good, [whole.clone(), expected_next.clone()].concat(), "cut {cut}");
                assert!(bad.is_empty());
            } else if cut == frame.len() - 1 {
                // Only the closing delimiter is left: an empty body.
                assert_eq!(good, expected_next, "cut {cut}");
                assert!(bad.is_empty());
            } else {
                assert_eq!(good, expected_next, "cut {cut} of {}", hex(frame));
                assert_eq!(bad.len(), 1, "one error for the tail, cut {cut}");
                assert!(
                    matches!(
                        bad[0],
                        DecodeError::Cobs
                            | DecodeError::TooShort
                            | DecodeError::Crc
                            | DecodeError::Decode
                            | DecodeError::TrailingBytes
                    ),
                    "{:?}",
                    bad[0]
                );
            }
        }
    }
}

#[test]
fn command_frames_have_the_same_rules() {
    let request_info = spec_doc::frame("command-request-info");
    let mut deframer = CommandDeframer::new();
    // Garbage, a frame tail, an empty body, then the command.
    let stream = [&[0x55u8, 0x66, 0x00, 0x00][..], &request_info[2..], &request_info].concat();
    let got: Vec<_> = deframer.feed(&stream).collect();
    assert_eq!(got.len(), 3);
    assert!(got[0].is_err() && got[1].is_err());
    assert_eq!(got[2], Ok(Command::RequestInfo));
    // Ten body bytes exceed the 9-byte limit.
    let got: Vec<_> = deframer.feed(&[0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0]).collect();
    assert_eq!(got, vec![Err(DecodeError::Overlong)]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Section 2 is enough to build frames: the bit-by-bit CRC and plain COBS
    /// written from its words give the crate's frames for any message.
    #[test]
    fn framing_from_the_spec_alone(message in device_message(), command in command()) {
        let mut buf = [0u8; 64];
        let payload = postcard::to_slice(&message, &mut buf).unwrap().to_vec();
        prop_assert_eq!(frame_as_specified(&payload), frame_of(&message));
        let payload = postcard::to_slice(&command, &mut buf).unwrap().to_vec();
        let mut out = [0u8; MAX_COMMAND_FRAME_LEN];
        let n = encode_frame(&command, &mut out).unwrap();
        prop_assert_eq!(frame_as_specified(&payload), out[..n].to_vec());
    }

    /// And the crate's CRC check agrees with the spec's wording on any bytes.
    #[test]
    fn crc_from_the_spec_alone(data in proptest::collection::vec(any::<u8>(), 1..56)) {
        let mut body = spec_doc::cobs_as_specified(&[&data[..], &spec_doc::crc16_as_specified(&data).to_le_bytes()].concat());
        prop_assert_eq!(frame_payload(&mut body).map(|p| p.to_vec()), Ok(data));
    }
}

// ---------------------------------------------------------------------------
// The schema text and its hash

/// FNV-1a, 32 bits, as the specification states it.
fn fnv1a_as_specified(bytes: &[u8]) -> u32 {
    let mut hash: u32 = 0x811C_9DC5;
    for &b in bytes {
        hash ^= u32::from(b);
        hash = hash.wrapping_mul(0x0100_0193);
    }
    hash
}

/// The schema text as the document gives it: its lines joined with nothing.
fn schema_text_in_spec() -> String {
    spec_doc::block("text schema").concat()
}

#[test]
fn schema_text_in_the_spec_is_the_crates() {
    assert_eq!(schema_text_in_spec(), SCHEMA);
    assert!(SCHEMA.is_ascii());
}

#[test]
fn schema_hash_recomputed_from_the_spec() {
    let text = schema_text_in_spec();
    assert_eq!(fnv1a_as_specified(text.as_bytes()), SCHEMA_HASH);
    // The published FNV-1a test vectors (FNV reference implementation), so
    // the function above is FNV-1a and not a look-alike.
    assert_eq!(fnv1a_as_specified(b""), 0x811C_9DC5);
    assert_eq!(fnv1a_as_specified(b"a"), 0xE40C_292C);
    assert_eq!(fnv1a_as_specified(b"foobar"), 0xBF9C_F968);
}

#[test]
fn fnv1a_worked_example_in_the_spec() {
    let text = schema_text_in_spec();
    let lines = spec_doc::block("text fnv1a-steps");
    let hash_of = |line: &str| -> u32 {
        let last = line.split_whitespace().last().unwrap();
        u32::from_str_radix(last.trim_start_matches("0x"), 16).unwrap()
    };
    assert!(lines[0].starts_with("basis"));
    assert_eq!(hash_of(&lines[0]), 0x811C_9DC5);
    let mut hash = 0x811C_9DC5u32;
    let mut steps = 0;
    for line in &lines[1..lines.len() - 1] {
        let byte = u8::from_str_radix(line.split_whitespace().next().unwrap(), 16).unwrap();
        assert_eq!(byte, text.as_bytes()[steps], "step {steps} is the text's byte");
        hash = (hash ^ u32::from(byte)).wrapping_mul(0x0100_0193);
        assert_eq!(hash_of(line), hash, "{line}");
        steps += 1;
    }
    assert!(steps >= 4);
    let last = lines.last().unwrap();
    assert_eq!(
        last.split_whitespace().nth(1),
        Some(text.len().to_string().as_str()),
        "{last}"
    );
    assert_eq!(hash_of(last), SCHEMA_HASH);
    // The varint the spec says the hash is sent as.
    let mut varint = [0u8; 8];
    let varint = postcard::to_slice(&SCHEMA_HASH, &mut varint).unwrap();
    let sentence = format!("`{SCHEMA_HASH:#010x}`, sent as the varint `{}`", hex(varint));
    assert!(spec_doc::SPEC.contains(&sentence), "{sentence}");
}

/// A type in the schema text.
#[derive(Clone, Debug)]
enum Ty {
    U8,
    /// u16 (16) or u32 (32).
    Varint(u8),
    I16,
    Array(Box<Ty>, usize),
    Named(String),
}

#[derive(Clone, Debug)]
enum Def {
    Struct(Vec<Ty>),
    Newtype(Ty),
    Enum(Vec<Vec<Ty>>),
}

fn parse_ty(text: &str) -> Ty {
    match text {
        "u8" => Ty::U8,
        "u16" => Ty::Varint(16),
        "u32" => Ty::Varint(32),
        "i16" => Ty::I16,
        t if t.starts_with('[') => {
            let (inner, n) = t[1..t.len() - 1].split_once(';').unwrap();
            Ty::Array(Box::new(parse_ty(inner)), n.parse().unwrap())
        }
        name => Ty::Named(name.to_string()),
    }
}

fn parse_fields(text: &str) -> Vec<Ty> {
    split_top(text, ',')
        .into_iter()
        .map(|f| parse_ty(f.split_once(':').unwrap_or_else(|| panic!("field {f:?}")).1))
        .collect()
}

/// The fields of a struct or variant body: `{a:T,…}`, `(T)` or nothing.
fn parse_body(text: &str) -> Vec<Ty> {
    if let Some(inner) = text.strip_prefix('{') {
        parse_fields(inner.strip_suffix('}').unwrap())
    } else if let Some(inner) = text.strip_prefix('(') {
        vec![parse_ty(inner.strip_suffix(')').unwrap())]
    } else {
        assert!(text.is_empty(), "unexpected {text:?}");
        Vec::new()
    }
}

fn parse_schema(text: &str) -> HashMap<String, Def> {
    let prefix = format!("mocas/{PROTOCOL_VERSION};");
    let body = text.strip_prefix(prefix.as_str()).expect("the version prefix");
    let mut defs = HashMap::new();
    for def in split_top(body, ';') {
        if def.starts_with("frame=") {
            continue;
        }
        let name_end = def
            .find(['{', '(', '='])
            .unwrap_or_else(|| panic!("definition {def:?}"));
        let (name, rest) = def.split_at(name_end);
        let parsed = if let Some(variants) = rest.strip_prefix('=') {
            Def::Enum(
                split_top(variants, '|')
                    .into_iter()
                    .map(|v| parse_body(&v[v.find(['{', '(']).unwrap_or(v.len())..]))
                    .collect(),
            )
        } else if rest.starts_with('(') {
            Def::Newtype(parse_body(rest).remove(0))
        } else {
            Def::Struct(parse_body(rest))
        };
        defs.insert(name.to_string(), parsed);
    }
    defs
}

/// Encodings of a value of `ty` to try, and whether each is valid: zeros,
/// a two-byte value (200) in every integer, a value above u16 in every
/// varint, every variant of every enum, and each enum's first index past
/// its last variant. (`i16` and `u16` encode alike, so the text's choice
/// between those two is not checked.)
fn probes(defs: &HashMap<String, Def>, ty: &Ty) -> Vec<(Vec<u8>, bool)> {
    match ty {
        Ty::U8 => vec![(vec![0], true), (vec![200], true)],
        // 70000 needs three bytes, the third (0x04) too large for a u16.
        Ty::Varint(bits) => vec![
            (vec![0], true),
            (vec![0xC8, 0x01], true),
            (vec![0xF0, 0xA2, 0x04], *bits == 32),
        ],
        Ty::I16 => vec![(vec![0], true), (vec![0x90, 0x03], true)], // zigzag(200) = 400
        Ty::Array(inner, n) => {
            let zero = zeros(defs, inner);
            let mut out = Vec::new();
            for (p, ok) in probes(defs, inner) {
                out.push(([p.clone(), zero.repeat(n - 1)].concat(), ok));
                out.push(([zero.repeat(n - 1), p].concat(), ok));
            }
            out
        }
        Ty::Named(name) => match &defs[name] {
            Def::Newtype(inner) => probes(defs, inner),
            Def::Struct(fields) => field_probes(defs, fields),
            Def::Enum(variants) => {
                let mut out = Vec::new();
                for (i, fields) in variants.iter().enumerate() {
                    for (p, ok) in field_probes(defs, fields) {
                        out.push(([vec![i as u8], p].concat(), ok));
                    }
                }
                out.push((vec![variants.len() as u8], false));
                out
            }
        },
    }
}

fn field_probes(defs: &HashMap<String, Def>, fields: &[Ty]) -> Vec<(Vec<u8>, bool)> {
    let zero: Vec<Vec<u8>> = fields.iter().map(|f| zeros(defs, f)).collect();
    if fields.is_empty() {
        return vec![(Vec::new(), true)];
    }
    let mut out = Vec::new();
    for (j, field) in fields.iter().enumerate() {
        for (p, ok) in probes(defs, field) {
            out.push(([zero[..j].concat(), p, zero[j + 1..].concat()].concat(), ok));
        }
    }
    out
}

fn zeros(defs: &HashMap<String, Def>, ty: &Ty) -> Vec<u8> {
    match ty {
        Ty::U8 | Ty::Varint(_) | Ty::I16 => vec![0],
        Ty::Array(inner, n) => zeros(defs, inner).repeat(*n),
        Ty::Named(name) => match &defs[name] {
            Def::Newtype(inner) => zeros(defs, inner),
            Def::Struct(fields) => fields.iter().flat_map(|f| zeros(defs, f)).collect(),
            Def::Enum(variants) => [vec![0], variants[0].iter().flat_map(|f| zeros(defs, f)).collect()].concat(),
        },
    }
}

/// Checks a schema text against the decoders: every encoding built from
/// the text decodes whole and re-encodes to the same bytes, and every index
/// past an enum's last variant is refused. Returns the number of probes.
fn check_schema_against_decoders(text: &str) -> Result<usize, String> {
    let defs = parse_schema(text);
    let mut checked = 0;
    for (bytes, valid) in probes(&defs, &Ty::Named("DeviceMessage".into())) {
        let mut buf = [0u8; 64];
        match postcard::take_from_bytes::<DeviceMessage>(&bytes) {
            Ok((message, rest)) => {
                if !valid {
                    return Err(format!("{} decoded as {message:?}, the text says invalid", hex(&bytes)));
                }
                if !rest.is_empty() {
                    return Err(format!("{}: {} bytes left over", hex(&bytes), rest.len()));
                }
                let again = postcard::to_slice(&message, &mut buf).unwrap();
                if again != &bytes[..] {
                    return Err(format!("{} re-encodes as {}", hex(&bytes), hex(again)));
                }
            }
            Err(e) if valid => return Err(format!("{}: valid per the text, postcard says {e}", hex(&bytes))),
            Err(_) => {}
        }
        checked += 1;
    }
    for (bytes, valid) in probes(&defs, &Ty::Named("Command".into())) {
        let firmware = decode_command(&bytes);
        assert_eq!(firmware, postcard_command(&bytes), "the two command decoders agree");
        match firmware {
            Ok(command) => {
                let mut buf = [0u8; 16];
                let again = postcard::to_slice(&command, &mut buf).unwrap();
                if !valid || again != &bytes[..] {
                    return Err(format!("{} decoded as {command:?}", hex(&bytes)));
                }
            }
            Err(e) if valid => return Err(format!("{}: valid per the text, the decoder says {e}", hex(&bytes))),
            Err(_) => {}
        }
        checked += 1;
    }
    Ok(checked)
}

/// The hand-kept schema text describes the types the decoders really have.
#[test]
fn schema_text_describes_the_decoders() {
    let probes = check_schema_against_decoders(SCHEMA).unwrap();
    assert!(probes >= 90, "{probes} probes");
    // And the check notices the drifts a hand-kept text can suffer.
    for (from, to) in [
        ("electrode:u8}", "electrode:u16}"),
        ("|Watchdog|Other;", "|Watchdog;"),
        ("cdt:[u8;6]", "cdt:[u8;5]"),
        ("sequence:u32", "sequence:u16"),
        ("total:u16}", "total:u32}"),
        ("|EnterBootloader;", "|EnterBootloader|Reboot;"),
        ("consecutive:u16}", "consecutive:u16,extra:u8}"),
        ("baseline:[u16;12],spread:u16}", "baseline:[u16;12]}"),
    ] {
        assert!(SCHEMA.contains(from), "{from}");
        let drifted = SCHEMA.replacen(from, to, 1);
        assert!(
            check_schema_against_decoders(&drifted).is_err(),
            "{from} -> {to} went unnoticed"
        );
    }
}

#[test]
fn device_info_table_names_this_hash() {
    let row = format!("`SCHEMA_HASH`, `{SCHEMA_HASH:#010x}` for this version");
    assert!(spec_doc::SPEC.contains(&row), "{row}");
}

/// The schema text as it was written by hand before it was derived, and
/// before `CommandAccepted`/`CommandRejected` carried a `CommandKind`
/// (protocol/src/schema.rs at that time, verbatim).
const SCHEMA_BEFORE_COMMAND_KIND: &str = "mocas/2;\
DeviceMessage=Hello(DeviceInfo)|Sample(Sample)|Event(Event);\
DeviceInfo{protocol_version:u16,schema_hash:u32,firmware_version:FirmwareVersion,electrode_count:u8,sample_period_us:u32,filter_shift:u8,sensor:SensorConfig};\
FirmwareVersion{major:u8,minor:u8,patch:u8};\
SensorConfig{afe1:u8,afe2:u8,ecr:u8,auto_config:u8,usl:u8,lsl:u8,target_level:u8,cdc:[u8;12],cdt:[u8;6],out_of_range:u16};\
StatusFlags(u16);\
Sample{sequence:u32,timestamp_us:u32,status:StatusFlags,dropped_frames:u32,deltas:[i16;12]};\
ResetCause=PowerOn|External|BrownOut|Watchdog|Other;\
BusFault=AddressNack|DataNack|ArbitrationLost|Timeout|BusStuck|Verify;\
CommandError=OutOfRange|Busy;\
Event=Boot{cause:ResetCause}|BusFault{fault:BusFault,consecutive:u16}|SensorRecovered{failed_attempts:u16}\
|BaselineCaptured{baseline:[u16;12],spread:u16}|BaselineNotAtRest{spread:u16,electrode:u8}\
|CommandAccepted{command:u8}|CommandRejected{command:u8,reason:CommandError}|CommandLinkErrors{total:u16}|OutOfRange{status:u16};\
Command=RequestInfo|RecaptureBaseline|SetSamplePeriod{period_us:u32}|SetFilter{shift:u8}|EnterBootloader;\
frame=0x00,COBS(postcard||crc16_ibm3740_le),0x00";

#[test]
fn the_earlier_schema_hash_names_the_same_definitions_and_is_accepted() {
    assert_eq!(WIRE_COMPATIBLE_SCHEMA_HASHES, &[0x7859_6b73]);
    assert_eq!(schema::fnv1a_32(SCHEMA_BEFORE_COMMAND_KIND.as_bytes()), 0x7859_6b73);
    // The same definitions, in another order, once `command:u8` reads
    // `command:CommandKind` and `CommandKind` is defined; that kind is
    // written as the index byte the `u8` was (`command_kind_is_sent_as_the_commands_index_byte` in golden.rs).
    let defs = |text: &str| -> std::collections::BTreeSet<String> { text.split(';').map(str::to_string).collect() };
    let before = defs(&SCHEMA_BEFORE_COMMAND_KIND.replace("command:u8", "command:CommandKind"));
    let mut now = defs(SCHEMA);
    assert!(now.remove("CommandKind=RequestInfo|RecaptureBaseline|SetSamplePeriod|SetFilter|EnterBootloader"));
    assert_eq!(before, now);
    assert!(schema_hash_accepted(SCHEMA_HASH));
    assert!(schema_hash_accepted(0x7859_6b73));
    assert!(!schema_hash_accepted(0x7859_6b74));
    assert!(!schema_hash_accepted(0));
}
