//! What the training console and the run console both draw and need: strip charts, the
//! arm-state badge, the beam sketch, the terminal's restore guard, its keys each frame (with
//! the hang-up check) and what every key means first (a release, Ctrl-C).

use ratatui::crossterm::event::{
    self, Event as TermEvent, KeyCode, KeyEvent, KeyEventKind, KeyModifiers,
};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as CLine};
use ratatui::widgets::{Axis, Block, Borders, Chart, Dataset, GraphType, Paragraph};
use ratatui::Frame;

/// The consoles' layout: a two-line header, the scopes (62 %) beside the side panels, and the
/// key line; `[header, scopes, side, footer]`.
pub fn layout(area: Rect) -> [Rect; 4] {
    let rows = Layout::vertical([
        Constraint::Length(3),
        Constraint::Min(10),
        Constraint::Length(1),
    ])
    .split(area);
    let cols =
        Layout::horizontal([Constraint::Percentage(62), Constraint::Percentage(38)]).split(rows[1]);
    [rows[0], cols[0], cols[1], rows[2]]
}

/// The header's lines above a rule.
pub fn header(f: &mut Frame<'_>, area: Rect, lines: Vec<Line<'_>>) {
    f.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::BOTTOM)),
        area,
    );
}

/// The three scopes — tip acceleration, PZT sensor, actuator voltage — over the last
/// `window_s` up to `t_end` (at least `window_s`).
pub fn scopes(
    f: &mut Frame<'_>,
    area: Rect,
    t_s: &[f64],
    channels: [&[f64]; 3],
    t_end: f64,
    window_s: f64,
) {
    let rows = Layout::vertical([Constraint::Ratio(1, 3); 3]).split(area);
    let t1 = t_end.max(window_s);
    let w = (area.width as usize * 2).max(50);
    let names = [
        ("Tip acceleration (V)", Color::Cyan),
        ("PZT sensor (V)", Color::Magenta),
        ("Actuator voltage (V)", Color::Red),
    ];
    for (((name, colour), y), r) in names.into_iter().zip(channels).zip(rows.iter()) {
        let pts = trace(t_s, y, window_s, w);
        f.render_widget(chart(name, &pts, t1 - window_s, t1, colour), *r);
    }
}

/// The parameter a key steps and its new value, from `current` (a parameter's value by name:
/// `gain`, `dt_ms`, `sigma`): `+`/`-` the APF gain ×/÷ 1.25, `]`/`[` the delay ±1 ms (`}`/`{`
/// ±5 ms), `s`/`S` the VSC boundary layer σ ×/÷ 1.5 (from 0: 0.05 V). Both consoles' keys.
pub fn step_parameter(
    key: KeyCode,
    current: impl Fn(&str) -> Option<f64>,
) -> Option<(&'static str, f64)> {
    match key {
        KeyCode::Char('+' | '=') => current("gain").map(|g| ("gain", g * 1.25)),
        KeyCode::Char('-') => current("gain").map(|g| ("gain", g / 1.25)),
        KeyCode::Char(c @ ('[' | ']' | '{' | '}')) => {
            let step = match c {
                '[' => -1.0,
                ']' => 1.0,
                '{' => -5.0,
                _ => 5.0,
            };
            current("dt_ms").map(|d| ("dt_ms", (d + step).max(0.0)))
        }
        KeyCode::Char(c @ ('s' | 'S')) => {
            let now = current("sigma").unwrap_or(0.0);
            Some((
                "sigma",
                match (c, now > 0.0) {
                    ('s', true) => now * 1.5,
                    ('s', false) => 0.05,
                    _ => now / 1.5,
                },
            ))
        }
        _ => None,
    }
}

/// The help lines of [`step_parameter`]'s keys.
pub const STEP_KEYS: [&str; 3] = [
    "+ / -    APF gain ×1.25 / ÷1.25",
    "] / [    phase-shift delay Δt +1 / −1 ms   (} / { : ±5 ms)",
    "s / S    VSC boundary layer σ ×1.5 / ÷1.5 (from 0: 0.05 V)",
];

/// Terminal events handled per frame at most.
const MAX_EVENTS_PER_FRAME: usize = 64;

/// The keys pressed since the last frame, a resize applied on the way; an error when the
/// terminal went away (hang-up) or failed. At most a frame's worth of events: a terminal that
/// went away can report input ready for ever, and a console must still reach its stop flag and
/// its next draw.
pub fn frame_keys(terminal: &mut ratatui::DefaultTerminal) -> std::io::Result<Vec<KeyEvent>> {
    if terminal_hung_up() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::BrokenPipe,
            "hang-up on the terminal",
        ));
    }
    let mut keys = Vec::new();
    let mut events = 0;
    while events < MAX_EVENTS_PER_FRAME && event::poll(std::time::Duration::ZERO)? {
        events += 1;
        match event::read()? {
            TermEvent::Key(k) => keys.push(k),
            TermEvent::Resize(_, _) => terminal.autoresize()?,
            _ => {}
        }
    }
    Ok(keys)
}

/// What a key means before a console's own keys: `None` for a key release (nothing) and for
/// Ctrl-C (which, in raw mode, arrives as a key rather than as SIGINT: it sets `quit`); else the
/// key, for the console.
pub fn console_key(key: KeyEvent, quit: &mut bool) -> Option<KeyEvent> {
    if key.kind == KeyEventKind::Release {
        return None;
    }
    if key.modifiers.contains(KeyModifiers::CONTROL) && key.code == KeyCode::Char('c') {
        *quit = true;
        return None;
    }
    Some(key)
}

/// The last `window_s` of one history channel as chart points, at most `max_points`.
pub fn trace(t: &[f64], y: &[f64], window_s: f64, max_points: usize) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    if n == 0 {
        return Vec::new();
    }
    let t_end = t[n - 1];
    let start = t.partition_point(|x| *x < t_end - window_s);
    let step = ((n - start) / max_points.max(1)).max(1);
    (start..n).step_by(step).map(|k| (t[k], y[k])).collect()
}

/// A strip chart of `pts` over [t0, t1], symmetric about 0.
pub fn chart<'a>(
    title: &'a str,
    pts: &'a [(f64, f64)],
    t0: f64,
    t1: f64,
    colour: Color,
) -> Chart<'a> {
    let m = pts.iter().fold(0.0f64, |m, p| m.max(p.1.abs())).max(1e-3) * 1.1;
    let ds = Dataset::default()
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(Style::default().fg(colour))
        .data(pts);
    Chart::new(vec![ds])
        .block(Block::default().borders(Borders::ALL).title(title))
        .x_axis(
            Axis::default()
                .bounds([t0, t1])
                .labels([format!("{t0:.1} s"), format!("{t1:.1} s")]),
        )
        .y_axis(Axis::default().bounds([-m, m]).labels([
            format!("{:.3}", -m),
            "0".to_string(),
            format!("{m:.3}"),
        ]))
}

/// ARMED, DISARMED or E-STOP, in its colours.
pub fn state_badge(armed: bool, estopped: bool) -> Span<'static> {
    if estopped {
        Span::styled(
            " E-STOP ",
            Style::default()
                .fg(Color::White)
                .bg(Color::Red)
                .add_modifier(Modifier::BOLD),
        )
    } else if armed {
        Span::styled(
            " ARMED ",
            Style::default().fg(Color::Black).bg(Color::Green),
        )
    } else {
        Span::styled(
            " DISARMED ",
            Style::default().fg(Color::Black).bg(Color::Yellow),
        )
    }
}

/// A rectangle of `pct_x` × `pct_y` % of `area`, centred.
pub fn centred(area: Rect, pct_x: u16, pct_y: u16) -> Rect {
    let w = area.width * pct_x / 100;
    let h = area.height * pct_y / 100;
    Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    )
}

/// The beam seen from above the bending plane, deflection magnified to fill the box.
pub fn draw_beam(f: &mut Frame<'_>, poses: &[hw::log::Pose], segment_length_m: f64, area: Rect) {
    let max = poses.iter().fold(1e-4f64, |m, p| m.max(p.z_m.abs()));
    let mag = (0.04 / max).clamp(1.0, 2000.0);
    let seg: Vec<(f64, f64, f64, f64)> = poses
        .iter()
        .map(|p| {
            let half = 0.5 * segment_length_m;
            let (dx, dz) = (half * p.angle_rad.cos(), half * p.angle_rad.sin());
            (
                p.x_m - dx,
                (p.z_m - dz) * mag,
                p.x_m + dx,
                (p.z_m + dz) * mag,
            )
        })
        .collect();
    let canvas = Canvas::default()
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(format!("Beam (deflection ×{mag:.0})")),
        )
        .marker(Marker::Braille)
        .x_bounds([-0.02, 0.64])
        .y_bounds([-0.05, 0.05])
        .paint(move |ctx| {
            ctx.draw(&CLine {
                x1: 0.0,
                y1: -0.05,
                x2: 0.0,
                y2: 0.05,
                color: Color::Gray,
            });
            for &(x1, y1, x2, y2) in &seg {
                ctx.draw(&CLine {
                    x1,
                    y1,
                    x2,
                    y2,
                    color: Color::Yellow,
                });
            }
        });
    f.render_widget(canvas, area);
}

/// Restores the terminal when dropped (errors and early returns; panics go through the hook).
pub struct Restore;

impl Drop for Restore {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

/// Whether the terminal on stdin has hung up (its pty's other end closed: an ssh drop, a killed
/// pane). crossterm's poll reads the resulting EOF for ever without reporting it.
fn terminal_hung_up() -> bool {
    use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
    use std::os::fd::AsFd;
    let stdin = std::io::stdin();
    let mut fds = [PollFd::new(stdin.as_fd(), PollFlags::POLLIN)];
    match poll(&mut fds, PollTimeout::ZERO) {
        Ok(_) => fds[0].revents().is_some_and(|r| {
            r.intersects(PollFlags::POLLHUP | PollFlags::POLLERR | PollFlags::POLLNVAL)
        }),
        Err(_) => false,
    }
}
