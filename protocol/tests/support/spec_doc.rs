//! Reading the marked blocks of `docs/protocol.md`, so that tests check the
//! bytes and tables the specification shows rather than copies of them.

/// The specification, as committed.
pub const SPEC: &str = include_str!("../../../docs/protocol.md");

/// Every fenced block as (info string, body lines).
pub fn blocks() -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    let mut lines = SPEC.lines();
    while let Some(line) = lines.next() {
        let Some(info) = line.strip_prefix("```") else {
            continue;
        };
        let mut body = Vec::new();
        for inner in lines.by_ref() {
            if inner.trim_end() == "```" {
                break;
            }
            body.push(inner.to_string());
        }
        out.push((info.trim().to_string(), body));
    }
    out
}

/// The body of the one block whose info string is `info`.
pub fn block(info: &str) -> Vec<String> {
    let mut found: Vec<_> = blocks()
        .into_iter()
        .filter(|(i, _)| i == info)
        .map(|(_, b)| b)
        .collect();
    assert_eq!(found.len(), 1, "docs/protocol.md must have exactly one ```{info} block");
    found.remove(0)
}

/// The names of the blocks whose info string is `prefix` followed by a name.
pub fn names(prefix: &str) -> Vec<String> {
    blocks()
        .into_iter()
        .filter_map(|(info, _)| info.strip_prefix(prefix).map(str::to_string))
        .collect()
}

/// Whitespace-separated two-digit hex bytes.
pub fn hex_bytes(text: &str) -> Vec<u8> {
    text.split_whitespace()
        .map(|t| {
            assert_eq!(t.len(), 2, "not a hex byte: {t:?}");
            u8::from_str_radix(t, 16).unwrap_or_else(|_| panic!("not a hex byte: {t:?}"))
        })
        .collect()
}

/// The bytes of a `hex frame=NAME` block.
pub fn frame(name: &str) -> Vec<u8> {
    hex_bytes(&block(&format!("hex frame={name}")).join(" "))
}

/// The bytes of a `text bytes=NAME` annotation: what precedes `|` on each
/// line, in order.
pub fn annotated(name: &str) -> Vec<u8> {
    let lines = block(&format!("text bytes={name}"));
    let mut out = Vec::new();
    for line in &lines {
        let (bytes, _) = line
            .split_once('|')
            .unwrap_or_else(|| panic!("annotation line without '|': {line:?}"));
        out.extend(hex_bytes(bytes));
    }
    out
}

/// Lower-case hex with spaces, for messages.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ")
}

/// CRC-16/IBM-3740 bit by bit, exactly as the specification words it.
pub fn crc16_as_specified(payload: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in payload {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Plain COBS (Cheshire and Baker) with no zero appended, written from the
/// specification's description, general enough for blocks of 254.
pub fn cobs_as_specified(data: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8];
    let mut code_at = 0;
    let mut code = 1u8;
    for &b in data {
        if b == 0 {
            out[code_at] = code;
            code_at = out.len();
            out.push(0);
            code = 1;
        } else {
            out.push(b);
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = out.len();
                out.push(0);
                code = 1;
            }
        }
    }
    out[code_at] = code;
    out
}

/// A whole frame around any payload, from the specification alone:
/// `00 | COBS(payload | crc_lo crc_hi) | 00`.
pub fn frame_as_specified(payload: &[u8]) -> Vec<u8> {
    let mut data = payload.to_vec();
    data.extend_from_slice(&crc16_as_specified(payload).to_le_bytes());
    let mut frame = vec![0];
    frame.extend(cobs_as_specified(&data));
    frame.push(0);
    frame
}

/// Splits `text` at `separator` where it is outside brackets and braces.
pub fn split_top(text: &str, separator: char) -> Vec<&str> {
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0i32, 0);
    for (i, c) in text.char_indices() {
        match c {
            '[' | '{' | '(' => depth += 1,
            ']' | '}' | ')' => depth -= 1,
            c if c == separator && depth == 0 => {
                parts.push(&text[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&text[start..]);
    parts
}

/// The rows of the first table after the first line that starts with
/// `anchor`, header and separator left out, each as its trimmed cells.
pub fn table_after(anchor: &str) -> Vec<Vec<String>> {
    let mut lines = SPEC.lines().skip_while(|l| !l.trim_start().starts_with(anchor));
    assert!(
        lines.next().is_some(),
        "no line starting with {anchor:?} in docs/protocol.md"
    );
    let rows: Vec<Vec<String>> = lines
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let inner = l.trim().trim_start_matches('|').trim_end_matches('|');
            inner.split('|').map(|c| c.trim().to_string()).collect()
        })
        .collect();
    assert!(rows.len() > 2, "no table after {anchor:?}");
    rows[2..].to_vec()
}

/// The paragraph (up to the next blank line) that starts with `anchor`,
/// joined into one line.
pub fn paragraph(anchor: &str) -> String {
    let lines: Vec<&str> = SPEC
        .lines()
        .skip_while(|l| !l.starts_with(anchor))
        .take_while(|l| !l.trim().is_empty())
        .collect();
    assert!(!lines.is_empty(), "no paragraph starting with {anchor:?}");
    lines.join(" ")
}

/// The `backticked` words of `text`, in order.
pub fn ticked(text: &str) -> Vec<String> {
    text.split('`').skip(1).step_by(2).map(str::to_string).collect()
}
