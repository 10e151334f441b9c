//! The tables of `docs/protocol.md` against the crate: variant indices and
//! names, field names and order, status bits and the size limits, read out
//! of the document and compared with the schema text (which
//! `tests/spec.rs` checks against the decoders) and the crate's constants.
mod support;

use mocas_protocol::frame::{MAX_COMMAND_BODY_LEN, MAX_DEVICE_BODY_LEN};
use mocas_protocol::schema::SCHEMA;
use mocas_protocol::*;
use postcard::experimental::max_size::MaxSize;
use support::spec_doc::{paragraph, split_top, table_after, ticked};

/// The definition of `name` in the schema text (`Name{…}`, `Name(…)` or
/// `Name=…`), without the name.
fn schema_def(name: &str) -> &'static str {
    let prefix = format!("mocas/{PROTOCOL_VERSION};");
    let body = SCHEMA.strip_prefix(prefix.as_str()).expect("the version prefix");
    split_top(body, ';')
        .into_iter()
        .find_map(|def| def.strip_prefix(name).filter(|rest| rest.starts_with(['{', '(', '='])))
        .unwrap_or_else(|| panic!("{name} is not defined in SCHEMA"))
}

/// Field names of a `{a:T,b:U}` body (empty for anything else).
fn field_names(body: &str) -> Vec<String> {
    match body.strip_prefix('{').and_then(|b| b.strip_suffix('}')) {
        Some(inner) => split_top(inner, ',')
            .into_iter()
            .map(|f| f.split_once(':').unwrap().0.to_string())
            .collect(),
        None => Vec::new(),
    }
}

/// An enum's variants in the schema text: (name, field names).
fn schema_variants(name: &str) -> Vec<(String, Vec<String>)> {
    let def = schema_def(name).strip_prefix('=').expect("an enum");
    split_top(def, '|')
        .into_iter()
        .map(|v| {
            let at = v.find(['{', '(']).unwrap_or(v.len());
            (v[..at].to_string(), field_names(&v[at..]))
        })
        .collect()
}

/// A struct's field names in the schema text.
fn schema_fields(name: &str) -> Vec<String> {
    field_names(schema_def(name))
}

/// (index, variant name, field names) from a table whose first column is
/// the index and second the `Variant`, with the fields (`name`: type, …)
/// in column `fields_column` if any.
fn variant_table(anchor: &str, fields_column: Option<usize>) -> Vec<(usize, String, Vec<String>)> {
    table_after(anchor)
        .into_iter()
        .map(|row| {
            let index = row[0].parse().unwrap_or_else(|_| panic!("index cell {:?}", row[0]));
            let name = ticked(&row[1]).first().cloned().unwrap_or_else(|| panic!("{row:?}"));
            // A field is a backticked name directly followed by ':'.
            let fields = fields_column
                .map(|c| {
                    let parts: Vec<&str> = row[c].split('`').collect();
                    (1..parts.len())
                        .step_by(2)
                        .filter(|&i| parts.get(i + 1).is_some_and(|next| next.starts_with(':')))
                        .map(|i| parts[i].to_string())
                        .collect()
                })
                .unwrap_or_default();
            (index, name, fields)
        })
        .collect()
}

/// "0 `PowerOn`, 1 `External`, …" in a paragraph: (index, name) for each
/// backticked name preceded by a number.
fn prose_variants(anchor: &str) -> Vec<(usize, String)> {
    let text = paragraph(anchor);
    let parts: Vec<&str> = text.split('`').collect();
    let mut out = Vec::new();
    for i in (1..parts.len()).step_by(2) {
        if let Some(Ok(n)) = parts[i - 1].split_whitespace().last().map(str::parse::<usize>) {
            out.push((n, parts[i].to_string()));
        }
    }
    out
}

fn check_enum_table(doc: Vec<(usize, String, Vec<String>)>, schema: &str, with_fields: bool) {
    let expected = schema_variants(schema);
    assert_eq!(
        doc.len(),
        expected.len(),
        "{schema}: rows in the spec vs variants in SCHEMA"
    );
    for (i, ((index, name, fields), (want_name, want_fields))) in doc.iter().zip(&expected).enumerate() {
        assert_eq!(*index, i, "{schema}: row {i}");
        assert_eq!(name, want_name, "{schema} variant {i}");
        if with_fields {
            assert_eq!(fields, want_fields, "{schema}::{name} fields");
        }
    }
}

#[test]
fn device_message_table() {
    check_enum_table(variant_table("## 4. Device → host", None), "DeviceMessage", false);
}

#[test]
fn event_table() {
    check_enum_table(variant_table("## 5. `Event`", Some(2)), "Event", true);
}

#[test]
fn command_table() {
    check_enum_table(variant_table("## 6. Host → device", Some(2)), "Command", true);
    // CommandAccepted/Rejected name a command by a CommandKind: the same
    // variants in the same order, so the same index on the wire.
    let names = |schema| -> Vec<String> { schema_variants(schema).into_iter().map(|(n, _)| n).collect() };
    assert_eq!(names("CommandKind"), names("Command"));
    let commands = [
        Command::RequestInfo,
        Command::RecaptureBaseline,
        Command::SetSamplePeriod { period_us: 1000 },
        Command::SetFilter { shift: 0 },
        Command::EnterBootloader,
    ];
    for (i, command) in commands.iter().enumerate() {
        assert_eq!(usize::from(command.kind() as u8), i);
        let mut buf = [0u8; 8];
        assert_eq!(usize::from(postcard::to_slice(command, &mut buf).unwrap()[0]), i);
        let mut kind = [0u8; 8];
        assert_eq!(postcard::to_slice(&command.kind(), &mut kind).unwrap(), [i as u8]);
        assert_eq!(format!("{:?}", command.kind()), names("Command")[i]);
    }
}

#[test]
fn small_enums_in_prose() {
    for (anchor, schema) in [
        ("`ResetCause` (from", "ResetCause"),
        ("`BusFault`: 0", "BusFault"),
        ("`CommandError`: 0", "CommandError"),
        ("`CommandKind`: the", "CommandKind"),
    ] {
        let doc = prose_variants(anchor);
        let expected: Vec<(usize, String)> = schema_variants(schema)
            .into_iter()
            .enumerate()
            .map(|(i, (name, _))| (i, name))
            .collect();
        assert_eq!(doc, expected, "{schema}");
    }
}

#[test]
fn struct_tables() {
    for (anchor, schema) in [
        ("### 4.1 `Sample`", "Sample"),
        ("### 4.2 `DeviceInfo`", "DeviceInfo"),
        ("`SensorConfig`, raw register values", "SensorConfig"),
    ] {
        let doc: Vec<String> = table_after(anchor).iter().flat_map(|row| ticked(&row[0])).collect();
        assert_eq!(
            doc,
            schema_fields(schema),
            "{schema}: fields in the spec's table vs SCHEMA"
        );
    }
}

#[test]
fn status_bits_table() {
    let known = [
        ("OVER_CURRENT", StatusFlags::OVER_CURRENT),
        ("I2C_ERROR", StatusFlags::I2C_ERROR),
        ("SATURATED", StatusFlags::SATURATED),
        ("BASELINE_CAPTURING", StatusFlags::BASELINE_CAPTURING),
        ("NOT_AT_REST", StatusFlags::NOT_AT_REST),
        ("FILTERED", StatusFlags::FILTERED),
        ("OUT_OF_RANGE", StatusFlags::OUT_OF_RANGE),
    ];
    let rows = table_after("**`status`**");
    assert_eq!(rows.len(), known.len() + 1, "one row a bit, and the reserved row");
    for (row, (name, flag)) in rows.iter().zip(known) {
        assert_eq!(1u16 << row[0].parse::<u32>().unwrap(), flag, "{name}");
        assert_eq!(ticked(&row[1]), [name]);
    }
    let reserved = rows.last().unwrap();
    assert_eq!(reserved[1], "reserved");
    assert_eq!(reserved[0], format!("{}–15", known.len()));
}

#[test]
fn limits_table() {
    let rows = table_after("### 2.2 Limits");
    let numbers = |row: &Vec<String>| -> Vec<usize> {
        row[1..]
            .iter()
            .map(|c| c.trim_end_matches(" bytes").parse().unwrap())
            .collect()
    };
    assert_eq!(rows[0][0], "device → host");
    assert_eq!(
        numbers(&rows[0]),
        [
            DeviceMessage::POSTCARD_MAX_SIZE,
            MAX_DEVICE_BODY_LEN,
            MAX_DEVICE_FRAME_LEN
        ]
    );
    assert_eq!(rows[1][0], "host → device");
    assert_eq!(
        numbers(&rows[1]),
        [Command::POSTCARD_MAX_SIZE, MAX_COMMAND_BODY_LEN, MAX_COMMAND_FRAME_LEN]
    );
}
