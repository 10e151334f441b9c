//! Draws the scene a recording carries at one moment to PNG: the newest
//! `/tf` and `/mocas/cover` at or before SECONDS after the recording's first
//! message, from above and from the side (`mocas_host::output::render`: a
//! plain drawing of the messages, not Foxglove's renderer).
//!
//! cargo run -p mocas-host --example scene_png -- FILE.mcap SECONDS OUT.png

use foxglove::messages::{FrameTransforms, SceneUpdate};
use foxglove::Decode;
use mocas_host::output::record::{self, COVER_TOPIC, TF_TOPIC};
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [file, seconds, out] = args.as_slice() else {
        eprintln!("usage: scene_png FILE.mcap SECONDS OUT.png");
        return ExitCode::from(2);
    };
    let Ok(at) = seconds.parse::<f64>() else {
        eprintln!("{seconds}: not a number of seconds");
        return ExitCode::from(2);
    };
    let file = PathBuf::from(file);
    let mut first = None;
    let mut tf = None;
    let mut scene = None;
    let read = record::for_each_message(&file, |topic, time, data| {
        let start = *first.get_or_insert(time);
        if (time.saturating_sub(start)) as f64 / 1e9 > at {
            return Ok(());
        }
        match topic {
            TF_TOPIC => tf = FrameTransforms::decode(data).ok().or(tf.take()),
            COVER_TOPIC => scene = SceneUpdate::decode(data).ok().or(scene.take()),
            _ => {}
        }
        Ok(())
    });
    if let Err(e) = read {
        eprintln!("{e}");
        return ExitCode::FAILURE;
    }
    let (Some(tf), Some(scene)) = (tf, scene) else {
        eprintln!("{}: no /tf and /mocas/cover before {at} s", file.display());
        return ExitCode::FAILURE;
    };
    let title = format!(
        "{} at {at:.2} s: /mocas/cover and /tf as recorded (drawn by mocas, not by Foxglove)",
        file.file_name().map(|n| n.to_string_lossy()).unwrap_or_default()
    );
    match mocas_host::output::render::render_png(&PathBuf::from(out), &tf, &scene, &title, (1400, 640)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}
