//! `mocas monitor`: a terminal view of the cover that works over SSH. The
//! base outline with the eleven taxels in place, each coloured and labelled
//! by its force; the wrench as an arrow from the centre and the yaw torque as
//! an arc; frame rate, link state and error counts beside it.

use crate::control::ControlOutput;
use crate::pipeline::geometry::{Layout, HALF_LENGTH_M, HALF_WIDTH_M};
use crate::pipeline::tactile::TactileState;
use ratatui::layout::{Constraint, Direction, Layout as Split, Rect};
use ratatui::style::{Color, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as Segment, Points, Rectangle};
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

/// Force at which a taxel is drawn fully red, N.
const FULL_SCALE_N: f64 = 60.0;
/// Metres of arrow per newton of base force.
const ARROW_M_PER_N: f64 = 0.006;

/// Green (no force) → yellow → red (full scale).
pub fn force_colour(force_n: f64) -> Color {
    let x = (force_n / FULL_SCALE_N).clamp(0.0, 1.0);
    if force_n < 1.0 {
        return Color::DarkGray;
    }
    let (r, g) = if x < 0.5 {
        ((510.0 * x) as u8, 255)
    } else {
        (255, (510.0 * (1.0 - x)) as u8)
    };
    Color::Rgb(r, g, 0)
}

/// Draws one frame of the view.
pub fn draw(frame: &mut Frame<'_>, layout: &Layout, state: &TactileState, control: &ControlOutput) {
    draw_in(frame, frame.area(), layout, state, control);
}

/// The same view in `area`.
pub fn draw_in(frame: &mut Frame<'_>, area: Rect, layout: &Layout, state: &TactileState, control: &ControlOutput) {
    let cols = Split::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Min(40), Constraint::Length(38)])
        .split(area);
    draw_cover(frame, cols[0], layout, state);
    draw_status(frame, cols[1], state, control);
}

fn draw_cover(frame: &mut Frame<'_>, area: Rect, layout: &Layout, state: &TactileState) {
    let forces = state.sample.as_ref().map(|s| s.forces_n).unwrap_or_default();
    let wrench = state.sample.as_ref().map(|s| s.wrench).unwrap_or_default();
    let margin = 0.22;
    // The canvas is drawn with x to the right; the base's forward (x) axis
    // points up, its left (y) to the left, as seen from above.
    let canvas = Canvas::default()
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(" MOCA-S cover (top view, front up) "),
        )
        .x_bounds([-(HALF_WIDTH_M + margin), HALF_WIDTH_M + margin])
        .y_bounds([-(HALF_LENGTH_M + margin), HALF_LENGTH_M + margin])
        .paint(move |ctx| {
            ctx.draw(&Rectangle {
                x: -HALF_WIDTH_M,
                y: -HALF_LENGTH_M,
                width: 2.0 * HALF_WIDTH_M,
                height: 2.0 * HALF_LENGTH_M,
                color: Color::Gray,
            });
            // Wrench: force arrow from the centre (base frame → screen).
            let (sx, sy) = (-wrench.fy * ARROW_M_PER_N, wrench.fx * ARROW_M_PER_N);
            if sx.abs() + sy.abs() > 1e-3 {
                ctx.draw(&Segment {
                    x1: 0.0,
                    y1: 0.0,
                    x2: sx,
                    y2: sy,
                    color: Color::Cyan,
                });
                let tip: Vec<(f64, f64)> = vec![(sx, sy)];
                ctx.draw(&Points {
                    coords: &tip,
                    color: Color::White,
                });
            }
            // Yaw torque: an arc around the centre, its length ∝ |Mz|,
            // counter-clockwise for positive Mz.
            let sweep = (wrench.mz / 20.0).clamp(-1.0, 1.0) * std::f64::consts::PI;
            if sweep.abs() > 0.05 {
                let arc: Vec<(f64, f64)> = (0..=40)
                    .map(|k| {
                        let a = std::f64::consts::FRAC_PI_2 + sweep * f64::from(k) / 40.0;
                        (0.12 * a.cos(), 0.12 * a.sin())
                    })
                    .collect();
                ctx.draw(&Points {
                    coords: &arc,
                    color: Color::Magenta,
                });
            }
            ctx.layer();
            for (i, (t, f)) in layout.taxel.iter().zip(forces.iter()).enumerate() {
                let (x, y) = (-t.y_m, t.x_m);
                // Labels sit just outside the outline.
                let (lx, ly) = (x * 1.18 - 0.05, y * 1.12);
                let condition = state
                    .health
                    .cover
                    .taxels
                    .get(i)
                    .map(|h| h.condition)
                    .unwrap_or_default();
                let colour = if condition.healthy() {
                    force_colour(*f)
                } else {
                    Color::LightMagenta
                };
                let label = if condition.healthy() {
                    format!("{} {:4.1}N", t.name, f)
                } else {
                    format!("{} {}", t.name, condition.label().to_uppercase())
                };
                ctx.draw(&Rectangle {
                    x: x - 0.03,
                    y: y - 0.03,
                    width: 0.06,
                    height: 0.06,
                    color: colour,
                });
                ctx.print(lx, ly, Line::from(Span::styled(label, Style::default().fg(colour))));
            }
        });
    frame.render_widget(canvas, area);
}

fn draw_status(frame: &mut Frame<'_>, area: Rect, state: &TactileState, control: &ControlOutput) {
    let h = &state.health;
    let link = if h.link_up {
        Span::styled("up", Style::default().fg(Color::Green))
    } else {
        Span::styled("DOWN", Style::default().fg(Color::Red).bold())
    };
    let mut lines = vec![
        Line::from(vec![Span::raw("link        "), link]),
        Line::from(format!("frames/s    {:.0}", h.frame_rate_hz)),
        Line::from(format!("frames      {}", h.frames)),
        Line::from(format!("lost        {}", h.lost)),
        Line::from(format!("dev dropped {}", h.device_dropped)),
        Line::from(format!("bus faults  {}", h.bus_faults)),
        Line::from(format!("errors      {}", h.errors.total())),
        Line::from(format!(
            "  crc {} cobs {} short {} long {} dec {}",
            h.errors.crc, h.errors.cobs, h.errors.too_short, h.errors.overlong, h.errors.decode
        )),
        Line::from(""),
    ];
    match &state.sample {
        Some(s) => {
            lines.push(Line::from(format!(
                "seq {}  t {:.3} s",
                s.sequence,
                f64::from(s.device_time_us) / 1e6
            )));
            lines.push(Line::from(format!("Fx {:7.2} N", s.wrench.fx)));
            lines.push(Line::from(format!("Fy {:7.2} N", s.wrench.fy)));
            lines.push(Line::from(format!("Mz {:7.2} N·m", s.wrench.mz)));
            if s.invalid {
                lines.push(Line::from(Span::styled(
                    "sample invalid",
                    Style::default().fg(Color::Yellow),
                )));
            }
        }
        None => lines.push(Line::from("no sample yet")),
    }
    lines.push(Line::from(""));
    let v = control.base_velocity;
    lines.push(Line::from(format!(
        "base cmd vx {:.3} vy {:.3} wz {:.3}",
        v[0], v[1], v[2]
    )));
    if control.stale {
        lines.push(Line::from(Span::styled(
            "STALE: base stopped",
            Style::default().fg(Color::Red).bold(),
        )));
    }
    let blind: Vec<String> = h
        .cover
        .taxels
        .iter()
        .enumerate()
        .filter(|(_, t)| !t.condition.healthy())
        .map(|(i, t)| format!("T{} {}", i + 1, t.condition.label()))
        .collect();
    let worst_offset = h.cover.taxels.iter().map(|t| t.offset_counts.abs()).fold(0.0, f64::max);
    lines.push(Line::from(format!(
        "baseline    {} ≤{:.1} counts",
        if h.cover.tracking { "tracked" } else { "fixed" },
        worst_offset
    )));
    if !blind.is_empty() {
        lines.push(Line::from(Span::styled(
            format!("BLIND: {}", blind.join(", ")),
            Style::default().fg(Color::LightMagenta).bold(),
        )));
        if control.blind_limited {
            lines.push(Line::from(Span::styled(
                "base slowed towards the blind side",
                Style::default().fg(Color::LightMagenta),
            )));
        }
    }
    if h.incompatible {
        lines.push(Line::from(Span::styled(
            "INCOMPATIBLE DEVICE",
            Style::default().fg(Color::Red).bold(),
        )));
    }
    lines.push(Line::from(""));
    lines.push(Line::from("q: quit"));
    let p = Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" health "));
    frame.render_widget(p, area);
}
