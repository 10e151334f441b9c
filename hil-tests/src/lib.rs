//! Firmware-in-the-loop tests for mocas: the firmware ELF that
//! `cargo xtask firmware` builds runs cycle by cycle in simavr's ATmega32U4
//! with the virtual MPR121 on its TWI bus ([`simavr`]). The same scenarios
//! run against a real Touch Board when `MOCAS_HIL_PORT` names its serial
//! port ([`board`]).

pub mod board;
pub mod scenarios;
pub mod simavr;
pub mod stream;
pub mod usb;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("hil-tests is in the workspace")
        .to_path_buf()
}

/// The firmware ELF: `MOCAS_FIRMWARE_ELF` if set, otherwise the release
/// build in the shared target directory, built (or brought up to date) on
/// first use so that `cargo test -p mocas-hil` works on its own.
pub fn firmware_elf() -> PathBuf {
    static ELF: OnceLock<PathBuf> = OnceLock::new();
    ELF.get_or_init(|| {
        if let Some(path) = std::env::var_os("MOCAS_FIRMWARE_ELF") {
            return PathBuf::from(path);
        }
        let root = workspace_root();
        let target = std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| root.join("target"))
            .join("avr");
        let status = Command::new("cargo")
            .args(["+nightly", "build", "--release", "--quiet", "--target-dir"])
            .arg(&target)
            .current_dir(root.join("firmware/touchboard"))
            .env_remove("RUSTUP_TOOLCHAIN")
            .env_remove("CARGO")
            .env_remove("RUSTFLAGS")
            .status()
            .expect("cargo +nightly could not start (the AVR build needs the nightly toolchain)");
        assert!(
            status.success(),
            "the firmware build failed; see `cargo xtask firmware`"
        );
        target.join("avr-none/release/mocas-touchboard.elf")
    })
    .clone()
}

/// The real board's serial port, if the environment names one.
pub fn real_board_port() -> Option<String> {
    std::env::var("MOCAS_HIL_PORT").ok().filter(|p| !p.is_empty())
}

/// Bytes of RAM below the first static: the 32U4's SRAM starts at 0x0100
/// (data space), with `.data` then `.bss` from there and the stack growing
/// down from RAMEND (0x0AFF).
pub const SRAM_START: u16 = 0x0100;
/// The last SRAM address.
pub const RAMEND: u16 = 0x0AFF;

/// Flash (text + data) and static RAM (data + bss) from the ELF's section
/// headers.
pub fn firmware_sizes(elf: &std::path::Path) -> Result<(u64, u64), String> {
    let bytes = std::fs::read(elf).map_err(|e| format!("{}: {e}", elf.display()))?;
    let sections = elf_sections(&bytes).ok_or_else(|| format!("{}: not a 32-bit ELF", elf.display()))?;
    let get = |name: &str| sections.iter().find(|(n, _)| n == name).map(|(_, s)| *s).unwrap_or(0);
    Ok((get(".text") + get(".data"), get(".data") + get(".bss")))
}

/// (name, size) of every section of a 32-bit little-endian ELF.
fn elf_sections(b: &[u8]) -> Option<Vec<(String, u64)>> {
    let u16_at = |o: usize| Some(u16::from_le_bytes(b.get(o..o + 2)?.try_into().ok()?));
    let u32_at = |o: usize| Some(u32::from_le_bytes(b.get(o..o + 4)?.try_into().ok()?));
    if b.get(..5)? != b"\x7fELF\x01" {
        return None;
    }
    let shoff = u32_at(0x20)? as usize;
    let shentsize = u16_at(0x2E)? as usize;
    let shnum = u16_at(0x30)? as usize;
    let shstrndx = u16_at(0x32)? as usize;
    let strtab = shoff + shstrndx * shentsize;
    let str_off = u32_at(strtab + 0x10)? as usize;
    let mut out = Vec::new();
    for i in 0..shnum {
        let h = shoff + i * shentsize;
        let name_off = str_off + u32_at(h)? as usize;
        let end = b.get(name_off..)?.iter().position(|&c| c == 0)?;
        let name = String::from_utf8_lossy(&b[name_off..name_off + end]).into_owned();
        out.push((name, u64::from(u32_at(h + 0x14)?)));
    }
    Some(out)
}
