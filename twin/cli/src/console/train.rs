//! The live terminal console of `beamtwin train` (ratatui): strip charts of the accelerometer,
//! the PZT sensor and the actuator voltage over the last 5 s, a deflection sketch of the beam,
//! the active law and its parameters, the objective, the time left, the running score and the
//! event log. [`draw`] renders one frame of a [`Session`] (testable on ratatui's `TestBackend`);
//! [`handle_key`] turns a key into an operator action; [`run`] paces the session in real time
//! (or slow motion) in the terminal and restores it on every exit path, panics included
//! (ratatui's `init` installs the restoring panic hook; a guard restores on errors and returns).

use std::io::Write;
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};
use ratatui::Frame;

use twin::error::TwinError;
use twin::train::{ScoreCard, Session, Source};

use super::widgets::{
    centred, console_key, draw_beam, frame_keys, header, layout, scopes, state_badge,
    step_parameter, Restore, STEP_KEYS,
};

/// Console state beside the session.
#[derive(Debug, Clone, Default)]
pub struct Ui {
    /// The help overlay is shown.
    pub help: bool,
    /// Typing a report: (quantity, text so far).
    pub input: Option<(String, String)>,
    /// Simulation paused.
    pub paused: bool,
    /// Quit asked for.
    pub quit: bool,
    /// Slow-motion factor shown in the title.
    pub speed: f64,
}

/// The controllers `c` cycles through: none, then every shipped one.
pub fn cycle() -> Vec<&'static str> {
    std::iter::once("none")
        .chain(twin::config::CONTROLLERS.iter().map(|(n, _)| *n))
        .collect()
}

/// The one-line key reminder at the bottom.
pub const KEYS: &str =
    "t tap · a arm · e E-STOP · r reset · c law · +/- gain · [ ] Δt · s/S σ · f report · ? hint · h help · q quit";

/// The keys in full, for the help overlay (with [`STEP_KEYS`]).
pub const HELP: [&str; 10] = [
    "t        tap the tip (0.01 N·s)",
    "a / d    arm / disarm the controller (disarmed: 0 V)",
    "e        E-STOP: 0 V, latched until r",
    "r        reset the e-stop (control stays off until a)",
    "c        next controller: none, then each shipped one (apf, apf_no_delay, …)",
    "f / F    report f1 / f2: type the number, Enter",
    "?        the next hint now (costs points)",
    "space    pause / resume",
    "h        this help",
    "q / Esc  end the session (score card and debrief follow)",
];

/// Turn a key into an action on the session. Returns the action carried out (or tried).
pub fn handle_key(s: &mut Session, ui: &mut Ui, key: KeyEvent) -> Option<String> {
    let key = console_key(key, &mut ui.quit)?;
    if let Some((q, text)) = ui.input.as_mut() {
        match key.code {
            KeyCode::Enter => {
                let a = format!("report {q} {text}");
                ui.input = None;
                let _ = s.act(&a, Source::Operator);
                return Some(a);
            }
            KeyCode::Esc => ui.input = None,
            KeyCode::Backspace => {
                text.pop();
            }
            KeyCode::Char(c) if c.is_ascii_digit() || c == '.' => text.push(c),
            _ => {}
        }
        return None;
    }
    let current = |name: &str| -> Option<f64> {
        s.params()
            .iter()
            .find(|(n, _)| *n == name)
            .and_then(|(_, v)| v.split_whitespace().next()?.parse().ok())
    };
    let action =
        match key.code {
            KeyCode::Char('t') => Some("tap 0.01".to_string()),
            KeyCode::Char('a') => Some(if s.armed() { "disarm" } else { "arm" }.to_string()),
            KeyCode::Char('d') => Some("disarm".into()),
            KeyCode::Char('e') => Some("estop".into()),
            KeyCode::Char('r') => Some("reset".into()),
            KeyCode::Char('?') => Some("hint".into()),
            KeyCode::Char('c') => {
                let laws = cycle();
                let i = laws.iter().position(|n| *n == s.law_name()).unwrap_or(0);
                Some(format!("controller {}", laws[(i + 1) % laws.len()]))
            }
            KeyCode::Char('f') => {
                ui.input = Some(("f1_hz".into(), String::new()));
                None
            }
            KeyCode::Char('F') => {
                ui.input = Some(("f2_hz".into(), String::new()));
                None
            }
            KeyCode::Char(' ') => {
                ui.paused = !ui.paused;
                None
            }
            KeyCode::Char('h') => {
                ui.help = !ui.help;
                None
            }
            KeyCode::Char('q') | KeyCode::Esc => {
                ui.quit = true;
                None
            }
            code => step_parameter(code, |n| current(if n == "dt_ms" { "dt" } else { n })).map(
                |(n, v)| match n {
                    "dt_ms" => format!("set dt_ms {v:.1}"),
                    _ => format!("set {n} {v:.4}"),
                },
            ),
        };
    if let Some(a) = &action {
        // A rejected action is shown in the event log; nothing else to do here.
        let _ = s.act(a, Source::Operator);
    }
    action
}

/// Draw one frame of the console.
pub fn draw(f: &mut Frame<'_>, s: &Session, ui: &Ui) {
    let area = f.area();
    let [top, left, side, bottom] = layout(area);
    let card = s.judge();
    let state = state_badge(s.armed(), s.estopped());
    let title = Line::from(vec![
        Span::styled(
            format!(" {} ", s.scenario().name),
            Style::default().add_modifier(Modifier::BOLD),
        ),
        Span::raw(format!(
            "  t = {:.2} s / {:.1} s   left {:.2} s   score {:.0}{}{}  ",
            s.time_s(),
            s.scenario().duration_s,
            s.time_left_s(),
            card.score,
            if ui.paused { "   PAUSED" } else { "" },
            if ui.speed > 0.0 && (ui.speed - 1.0).abs() > 1e-9 {
                format!("   speed ×{}", ui.speed)
            } else {
                String::new()
            }
        )),
        state,
    ]);
    let objective = Line::from(format!(
        " objective: {}  [{}]",
        s.scenario().objective.text,
        if card.objective_met {
            "holds"
        } else {
            "not yet"
        }
    ));
    header(f, top, vec![title, objective]);

    let h = s.history();
    let (acc, pzt, amp) = (&h.accel_v, &h.pzt_sensor_v, &h.amp_v);
    scopes(f, left, &h.t_s, [acc, pzt, amp], s.time_s(), 5.0);

    let right = Layout::vertical([
        Constraint::Length(9),
        Constraint::Length(8),
        Constraint::Length(6),
        Constraint::Min(3),
    ])
    .split(side);
    draw_beam(f, &s.poses(), s.segment_length_m(), right[0]);
    let mut ctl = vec![Line::from(format!(
        "law: {}   actuator {:+.1} V",
        s.law_name(),
        s.actuator_v()
    ))];
    for (n, v) in s.params() {
        ctl.push(Line::from(format!("  {n:<6} {v}")));
    }
    f.render_widget(
        Paragraph::new(ctl).block(Block::default().borders(Borders::ALL).title("Controller")),
        right[1],
    );
    let findings: Vec<Line> = card
        .findings
        .iter()
        .map(|x| Line::from(x.clone()))
        .collect();
    f.render_widget(
        Paragraph::new(findings).wrap(Wrap { trim: true }).block(
            Block::default()
                .borders(Borders::ALL)
                .title("Objective status"),
        ),
        right[2],
    );
    let room = right[3].height.saturating_sub(2) as usize;
    let lines: Vec<&String> = s.log_lines().collect();
    let shown: Vec<Line> = lines[lines.len().saturating_sub(room)..]
        .iter()
        .map(|l| Line::from((*l).clone()))
        .collect();
    f.render_widget(
        Paragraph::new(shown).block(Block::default().borders(Borders::ALL).title("Events")),
        right[3],
    );
    let footer = match &ui.input {
        Some((q, text)) => format!(" report {q}: {text}_   (Enter to send, Esc to cancel)"),
        None => format!(" {KEYS}"),
    };
    f.render_widget(Paragraph::new(footer), bottom);

    if ui.help {
        let r = centred(area, 80, 80);
        f.render_widget(Clear, r);
        let mut text = vec![Line::from(Span::styled(
            "Briefing",
            Style::default().add_modifier(Modifier::BOLD),
        ))];
        text.extend(
            s.scenario()
                .briefing
                .lines()
                .map(|l| Line::from(l.to_string())),
        );
        text.push(Line::from(""));
        text.push(Line::from(Span::styled(
            "Keys",
            Style::default().add_modifier(Modifier::BOLD),
        )));
        for k in HELP.iter().chain(&STEP_KEYS) {
            text.push(Line::from(format!("  {k}")));
        }
        f.render_widget(
            Paragraph::new(text).wrap(Wrap { trim: false }).block(
                Block::default()
                    .borders(Borders::ALL)
                    .title("Help (h to close)"),
            ),
            r,
        );
    }
}

/// Run the session in the terminal, paced at `speed` × real time (0.25 = slow motion), until it
/// ends, the trainee quits, `stop` is raised (SIGTERM/SIGINT/SIGHUP from outside), or the
/// terminal goes away (EOF/EIO: an ssh drop, a killed pane) — each ends the session like `q`:
/// the actuator at 0 V and the log finalised. Ticks more than one frame behind the wall clock
/// count as late.
pub fn run(
    mut s: Session,
    speed: f64,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<ScoreCard, TwinError> {
    let io = |e: std::io::Error| TwinError::Io {
        path: "terminal".into(),
        source: e,
    };
    let mut terminal = ratatui::try_init().map_err(io)?;
    let restore = Restore;
    let mut ui = Ui {
        speed,
        help: true,
        ..Ui::default()
    };
    let mut pace = Pace {
        sim_target: s.time_s(),
        last: Instant::now(),
    };
    let ended = loop {
        match frame(&mut terminal, &mut s, &mut ui, &mut pace, stop) {
            Ok(true) => break Ok(()),
            Ok(false) => {}
            Err(e) => break Err(e),
        }
    };
    // Whatever ended the loop, the session ends as with `q` first: 0 V, log finalised — before
    // anything touches the terminal again.
    let card = s.finish();
    match ended {
        Ok(()) => {
            drop(restore);
            card
        }
        Err(FrameError::Terminal(e)) => {
            // Nothing to restore on a terminal that is gone (and writing to it could fail).
            std::mem::forget(restore);
            let _ = writeln!(
                std::io::stderr(),
                "train: the terminal went away ({e}): session ended, log finalised"
            );
            card
        }
        Err(FrameError::Session(e)) => {
            drop(restore);
            card?;
            Err(e)
        }
    }
}

/// The wall-clock pacing state of the console loop.
struct Pace {
    sim_target: f64,
    last: Instant,
}

/// Why a frame could not run: the terminal (it went away), or the session itself.
enum FrameError {
    Terminal(std::io::Error),
    Session(TwinError),
}

/// One console frame: keys, pacing, simulation, drawing. `Ok(true)` when the session is over.
fn frame(
    terminal: &mut ratatui::DefaultTerminal,
    s: &mut Session,
    ui: &mut Ui,
    pace: &mut Pace,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<bool, FrameError> {
    let frame = Duration::from_millis(33);
    for k in frame_keys(terminal).map_err(FrameError::Terminal)? {
        // Any key closes the opening help, then keys act.
        if ui.help && !matches!(k.code, KeyCode::Char('h')) && s.time_s() == 0.0 {
            ui.help = false;
            continue;
        }
        handle_key(s, ui, k);
    }
    if ui.quit || s.done() || stop.load(std::sync::atomic::Ordering::Relaxed) {
        return Ok(true);
    }
    let now = Instant::now();
    let wall = now - pace.last;
    pace.last = now;
    // The clock starts when the opening help is closed.
    let waiting = ui.help && s.time_s() == 0.0;
    if !(ui.paused || waiting) {
        pace.sim_target += wall.as_secs_f64() * ui.speed;
        while s.time_s() + 0.5 * s.tick_s() < pace.sim_target && !s.done() {
            s.step().map_err(FrameError::Session)?;
            if Instant::now() - now > frame {
                break;
            }
        }
        let behind = pace.sim_target - s.time_s();
        if behind > frame.as_secs_f64() * ui.speed {
            s.late_ticks += (behind / s.tick_s()) as u64;
            pace.sim_target = s.time_s();
        }
    } else {
        pace.sim_target = s.time_s();
    }
    terminal
        .draw(|f| draw(f, s, ui))
        .map_err(FrameError::Terminal)?;
    let spent = Instant::now() - now;
    if spent < frame {
        std::thread::sleep(frame - spent);
    }
    Ok(false)
}
