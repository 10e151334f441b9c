//! Runs the rate scenario (10 s of simulated time at ESI 1 ms) on the
//! firmware in simavr and prints the figures, the last line as one JSON
//! object. `MOCAS_HIL_PORT` set: the rate figures of the real board too.

use mocas_hil::board::{BoardTarget, SimTarget};
use mocas_hil::scenarios;
use std::process::ExitCode;

fn main() -> ExitCode {
    let seconds = 10.0;
    let elf = mocas_hil::firmware_elf();
    let mut target = SimTarget::boot(42);
    scenarios::settle(&mut target, 2000);
    let (rate, cpu) = scenarios::measure_sim(&mut target, seconds);
    let (flash, ram) = match sizes(&elf) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("hil-report: {e}");
            return ExitCode::FAILURE;
        }
    };
    eprintln!("firmware {}: flash {flash} B, static RAM {ram} B", elf.display());
    eprintln!(
        "simavr, {seconds} s at ESI 1 ms: {} frames, {:.1} frames/s, {} dropped, max gap {:.3} ms, \
         timestamp error {:+.2e}",
        rate.frames, rate.frames_per_s, rate.dropped, rate.max_gap_ms, rate.timestamp_error
    );
    eprintln!(
        "CPU: {:.0} busy cycles a frame of 16000, headroom {:.3}",
        cpu.cycles_per_frame, cpu.cpu_headroom
    );
    eprintln!(
        "latency conversion → last UART byte: mean {:.0} µs, p99 {:.0} µs, max {:.0} µs \
         (+{:.0} µs of bus time simavr does not charge: {:.0} µs); burst start → last byte {:.0} µs",
        cpu.latency_us,
        cpu.latency_p99_us,
        cpu.latency_max_us,
        mocas_hil::simavr::UNCHARGED_BUS_US_PER_READ,
        cpu.latency_real_bus_us,
        cpu.read_to_wire_us
    );
    let mut board = String::new();
    if let Some(port) = mocas_hil::real_board_port() {
        match BoardTarget::open(&port) {
            Ok(mut real) => {
                let (r, _) = scenarios::measure_rate(&mut real, seconds);
                eprintln!(
                    "board {port}: {:.1} frames/s, {} dropped, max gap {:.3} ms",
                    r.frames_per_s, r.dropped, r.max_gap_ms
                );
                board = format!(
                    ",\"board_frames_per_s\":{:.2},\"board_dropped\":{},\"board_max_gap_ms\":{:.3}",
                    r.frames_per_s, r.dropped, r.max_gap_ms
                );
            }
            Err(e) => {
                eprintln!("hil-report: {port}: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    println!(
        "{{\"frames_per_s\":{:.2},\"dropped\":{},\"max_gap_ms\":{:.3},\"timestamp_error\":{:.2e},\
         \"cycles_per_frame\":{:.0},\"cpu_headroom\":{:.3},\"flash_bytes\":{flash},\"ram_bytes\":{ram},\
         \"latency_us\":{:.0},\"latency_p99_us\":{:.0},\"latency_max_us\":{:.0},\"latency_real_bus_us\":{:.0}{board}}}",
        rate.frames_per_s,
        rate.dropped,
        rate.max_gap_ms,
        rate.timestamp_error,
        cpu.cycles_per_frame,
        cpu.cpu_headroom,
        cpu.latency_us,
        cpu.latency_p99_us,
        cpu.latency_max_us,
        cpu.latency_real_bus_us,
    );
    ExitCode::SUCCESS
}

/// Flash (text + data) and static RAM (data + bss) from the ELF's section
/// headers.
fn sizes(elf: &std::path::Path) -> Result<(u64, u64), String> {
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
