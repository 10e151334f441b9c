//! `mocas monitor`: the cover, the wrench and the health in the terminal.

use super::common::{make_controller, open_target, setup};
use super::stop::Stop;
use super::{ControllerKind, Session};
use anyhow::{anyhow, Result};
use mocas_host::bridge::Bridge;
use mocas_host::output::monitor;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyModifiers};
use std::time::{Duration, Instant};

/// Draws until q, Esc, Ctrl-C (keys: the terminal is in raw mode),
/// `--duration` or a stop by signal.
pub async fn monitor(session: Session, stop: Stop) -> Result<()> {
    let (config, port, duration) = setup(session)?;
    let (spec, _board) = open_target(port)?;
    let law = make_controller(ControllerKind::Impedance, &config);
    let bridge = Bridge::start_recording(&config, spec, law, None);
    let tactile = bridge.tactile.clone();
    let control = bridge.control.clone();
    let layout = config.geometry.clone();
    // Set when a task of the bridge fails: the view closes and the command
    // fails with the cause.
    let quit = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let quit_ui = quit.clone();
    let ui = tokio::task::spawn_blocking(move || -> Result<()> {
        let mut terminal = ratatui::try_init().map_err(|e| anyhow!("cannot open the terminal: {e}"))?;
        let started = Instant::now();
        let result = loop {
            let state = tactile.borrow().clone();
            let out = control.borrow().clone();
            if let Err(e) = terminal.draw(|f| monitor::draw(f, &layout, &state, &out)) {
                break Err(anyhow!("cannot draw: {e}"));
            }
            if stop.is_requested()
                || quit_ui.load(std::sync::atomic::Ordering::Relaxed)
                || duration.is_some_and(|d| started.elapsed().as_secs_f64() >= d)
            {
                break Ok(());
            }
            match event::poll(Duration::from_millis(50)) {
                Ok(true) => match event::read() {
                    Ok(Event::Key(k))
                        if k.code == KeyCode::Char('q')
                            || k.code == KeyCode::Esc
                            || (k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL)) =>
                    {
                        break Ok(())
                    }
                    Ok(_) => {}
                    Err(e) => break Err(anyhow!("terminal input: {e}")),
                },
                Ok(false) => {}
                Err(e) => break Err(anyhow!("terminal input: {e}")),
            }
        };
        ratatui::restore();
        result
    });
    let failed = bridge.failed();
    tokio::pin!(ui);
    let result = tokio::select! {
        r = &mut ui => r.map_err(|e| anyhow!("the terminal view failed: {e}"))?,
        failure = failed => {
            quit.store(true, std::sync::atomic::Ordering::Relaxed);
            let _ = ui.await;
            Err(anyhow::Error::new(failure))
        }
    };
    bridge.shutdown().await;
    result
}
