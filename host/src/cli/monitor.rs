//! `mocas monitor`: the cover, the wrench and the health in the terminal.

use super::common::{make_controller, open_target, ResolvedSession};
use super::stop::Stop;
use super::{ControllerKind, Session};
use anyhow::{anyhow, Result};
use mocas_host::bridge::Bridge;
use mocas_host::output::monitor;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyModifiers};
use ratatui::layout::{Constraint, Direction, Layout as Split};
use ratatui::widgets::{Block, Borders, Paragraph};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Draws until q, Esc, Ctrl-C (keys: the terminal is in raw mode),
/// `--duration` or a stop by signal. With `robot`, drives it as `mocas
/// drive` does and shows the robot's state and the safety state below the
/// cover.
pub async fn monitor(session: Session, robot: Option<PathBuf>, enable: bool, stop: Stop) -> Result<()> {
    let ResolvedSession { config, port, duration } = session.resolve()?;
    let mut _board = None;
    let (drive, own) = match &robot {
        Some(path) => {
            let robot = super::drive::load_robot(path)?;
            (
                Some(super::drive::Drive::start(&config, &robot, port, enable, false)?),
                None,
            )
        }
        None => {
            let (spec, board) = open_target(port)?;
            _board = board;
            let made = make_controller(ControllerKind::Impedance, &config);
            (
                None,
                Some(Bridge::builder(&config, spec).controller(made.controller).start()),
            )
        }
    };
    let bridge = match (&drive, &own) {
        (Some(d), _) => d.bridge(),
        (None, Some(b)) => b,
        (None, None) => unreachable!("one of the two is started"),
    };
    let tactile = bridge.tactile.clone();
    let control = bridge.control.clone();
    let failed = bridge.failed();
    let mut reports = drive.as_ref().map(|d| d.reports.clone());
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
            let report = reports.as_mut().and_then(|r| r.read());
            let drawn = terminal.draw(|f| match &report {
                None => monitor::draw(f, &layout, &state, &out),
                Some(r) => {
                    let rows = Split::default()
                        .direction(Direction::Vertical)
                        .constraints([Constraint::Min(12), Constraint::Length(8)])
                        .split(f.area());
                    monitor::draw_in(f, rows[0], &layout, &state, &out);
                    let text = super::drive::text_view(r);
                    f.render_widget(
                        Paragraph::new(text).block(Block::default().borders(Borders::ALL).title(" robot ")),
                        rows[1],
                    );
                }
            });
            if let Err(e) = drawn {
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
    tokio::pin!(ui);
    let result = tokio::select! {
        r = &mut ui => r.map_err(|e| anyhow!("the terminal view failed: {e}"))?,
        failure = failed => {
            quit.store(true, std::sync::atomic::Ordering::Relaxed);
            let _ = ui.await;
            Err(anyhow::Error::new(failure))
        }
    };
    if let Some(d) = drive {
        d.stop().await?;
    }
    if let Some(b) = own {
        b.shutdown().await;
    }
    result
}
