//! The run console (#15): the training console's scopes, beam sketch, law and parameters, keys
//! and e-stop on any run — `simulate --console`, `run --backend … --console` — without a
//! scenario. State apart from drawing: [`DeskState`] is fed each tick's messages (from the
//! loop's hook, or a rig run's log writer thread, never its real-time loop); [`draw`] renders a
//! snapshot of it (testable on ratatui's `TestBackend`); [`handle_key`] turns a key into a
//! change through the operator's [`Control`] (the live view's parameters go through the same
//! one, so console and viewer see the same changes); [`Console::open`] runs it on its own thread
//! and ends the run like Ctrl-C on `q` or when the terminal goes away.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Wrap};
use ratatui::Frame;

use hw::log::{TickMessages, TwinShape};
use twin::train::OperatorAction;

use super::widgets::{
    centred, console_key, draw_beam, frame_keys, header, layout, scopes, state_badge,
    step_parameter, Restore, STEP_KEYS,
};
use crate::control::{Control, Source, Value};

/// Seconds of signal the scopes keep.
const WINDOW_S: f64 = 5.0;

/// The one-line key reminder at the bottom.
pub const KEYS: &str =
    "a arm/disarm · e E-STOP · r reset · +/- gain · [ ] Δt · s/S σ · h help · q end the run";

/// The keys in full, for the help overlay (with [`STEP_KEYS`]).
pub const HELP: [&str; 6] = [
    "a / d    arm / disarm the law (disarmed: 0 V; armed again, it starts from rest)",
    "e        E-STOP: 0 V from the next tick, latched until r",
    "r        clear the e-stop (control stays off until a)",
    "h        this help",
    "q / Esc  end the run: 0 V, the log finalised (as Ctrl-C)",
    "Every change is validated, applied at a tick boundary and logged on /operator/action.",
];

/// What the console shows of a run, fed tick by tick.
#[derive(Debug, Clone, Default)]
pub struct DeskState {
    /// What runs where (`simulate on the twin`, `run on udp://…`).
    pub title: String,
    /// The run's planned length (s).
    pub duration_s: f64,
    /// The law's name.
    pub law: String,
    /// Amplifier gain, for the actuator voltage of a backend that does not report it.
    pub amp_gain: f64,
    /// (t, accelerometer, PZT sensor, actuator voltage) over the last few seconds.
    pub recent: VecDeque<[f64; 4]>,
    /// The latest beam shape (twin backends only).
    pub shape: Option<TwinShape>,
    /// Ticks the loop reported missed (`/loop/timing`).
    pub missed_ticks: u64,
    /// The operator's changes, newest last, as shown.
    pub events: Vec<String>,
    /// The live server's address, when one runs beside the console.
    pub live: Option<String>,
}

impl DeskState {
    /// Take one tick's messages and the operator's actions since the last.
    pub fn push(&mut self, m: &TickMessages, actions: &[OperatorAction]) {
        let amp = m.command.amp_v.unwrap_or(m.command.dac_v * self.amp_gain);
        self.recent
            .push_back([m.sample.t_s, m.sample.accel_v, m.sample.pzt_sensor_v, amp]);
        while self
            .recent
            .front()
            .is_some_and(|f| f[0] < m.sample.t_s - WINDOW_S - 0.5)
        {
            self.recent.pop_front();
        }
        self.law.clone_from(&m.state.law);
        if let Some(s) = &m.shape {
            self.shape = Some(s.clone());
        }
        if let Some(t) = &m.timing {
            self.missed_ticks += u64::from(t.missed);
        }
        for e in m
            .extra
            .iter()
            .filter(|e| e.topic() == twin::shadow::messages::topic::ALARM)
        {
            if let Ok(a) = serde_json::from_slice::<twin::shadow::ShadowAlarm>(e.data()) {
                self.events.push(format!(
                    "{:.2} s SHADOW ALARM {}{}: {}",
                    a.t_s,
                    a.kind,
                    a.channel.map(|c| format!(" {c}")).unwrap_or_default(),
                    a.detail
                ));
            }
        }
        for a in actions {
            self.events.push(format!(
                "{:.2} s {} > {}: {}{}",
                a.t_s,
                a.source,
                a.action,
                if a.accepted { "" } else { "REFUSED: " },
                a.detail
            ));
        }
    }

    fn time_s(&self) -> f64 {
        self.recent.back().map_or(0.0, |r| r[0])
    }
}

/// Console state beside the run: the help overlay, and whether the operator asked to end.
#[derive(Debug, Clone, Default)]
pub struct Ui {
    /// The help overlay is shown.
    pub help: bool,
    /// End of the run asked for.
    pub quit: bool,
}

/// Turn a key into a change through `control` (source `console`); the change tried, if any.
pub fn handle_key(control: &Control, ui: &mut Ui, key: KeyEvent) -> Option<String> {
    let key = console_key(key, &mut ui.quit)?;
    let armed = control.slot().armed();
    let change: Option<(&str, Value)> = match key.code {
        KeyCode::Char('a') => Some(("armed", Value::Bool(!armed))),
        KeyCode::Char('d') => Some(("armed", Value::Bool(false))),
        KeyCode::Char('e') => Some(("estop", Value::Bool(true))),
        KeyCode::Char('r') => Some(("estop", Value::Bool(false))),
        KeyCode::Char('h') => {
            ui.help = !ui.help;
            None
        }
        KeyCode::Char('q') | KeyCode::Esc => {
            ui.quit = true;
            None
        }
        code => {
            step_parameter(code, |n| control.number(n)).map(|(n, v)| (n, Value::Number(round4(v))))
        }
    };
    let (name, value) = change?;
    let shown = format!("set {name} {value}");
    // A refused change shows in the event list; nothing else to do here.
    let _ = control.set(name, value, Source::Console);
    Some(shown)
}

/// Keys step by ratios; four decimals keep the numbers readable.
fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// Draw one frame of the run console from a snapshot of its state.
pub fn draw(f: &mut Frame<'_>, s: &DeskState, control: &Control, ui: &Ui) {
    let area = f.area();
    let [top, left, side, bottom] = layout(area);
    let slot = control.slot();
    let t = s.time_s();
    let title = Line::from(vec![
        Span::styled(
            format!(" {} ", s.title),
            Style::default().add_modifier(Modifier::BOLD),
        ),
        Span::raw(format!(
            "  t = {t:.2} s / {:.1} s   missed ticks {}  ",
            s.duration_s, s.missed_ticks
        )),
        state_badge(slot.armed(), slot.estopped()),
    ]);
    let second = Line::from(match &s.live {
        Some(addr) => format!(" live view: {addr} (the same changes as these keys)"),
        None => " no live view (add --live to stream this run to Foxglove)".to_string(),
    });
    header(f, top, vec![title, second]);

    let column = |k: usize| -> Vec<f64> { s.recent.iter().map(|r| r[k]).collect() };
    let (ts, acc, pzt, amp) = (column(0), column(1), column(2), column(3));
    scopes(f, left, &ts, [&acc, &pzt, &amp], t, WINDOW_S);

    let right = Layout::vertical([
        Constraint::Length(9),
        Constraint::Length(10),
        Constraint::Min(3),
    ])
    .split(side);
    match &s.shape {
        Some(shape) => draw_beam(f, &shape.poses, shape.segment_length_m, right[0]),
        None => f.render_widget(
            Paragraph::new(
                "no beam shape from this backend: a DAQ sends only its channels (the twin's \
                 shape stays in the emulator)",
            )
            .wrap(Wrap { trim: true })
            .block(Block::default().borders(Borders::ALL).title("Beam")),
            right[0],
        ),
    }
    let actuator = s.recent.back().map_or(0.0, |r| r[3]);
    let mut ctl = vec![Line::from(format!(
        "law: {}   actuator {actuator:+.1} V",
        s.law
    ))];
    for (n, v) in control.values() {
        let shown = match v {
            Value::Number(x) => format!("{x:.4}"),
            other => other.to_string(),
        };
        ctl.push(Line::from(format!("  {n:<6} {shown}")));
    }
    f.render_widget(
        Paragraph::new(ctl).block(Block::default().borders(Borders::ALL).title("Controller")),
        right[1],
    );
    let room = right[2].height.saturating_sub(2) as usize;
    let shown: Vec<Line> = s.events[s.events.len().saturating_sub(room)..]
        .iter()
        .map(|l| Line::from(l.clone()))
        .collect();
    f.render_widget(
        Paragraph::new(shown)
            .wrap(Wrap { trim: true })
            .block(Block::default().borders(Borders::ALL).title("Changes")),
        right[2],
    );
    f.render_widget(Paragraph::new(format!(" {KEYS}")), bottom);

    if ui.help {
        let r = centred(area, 80, 60);
        f.render_widget(Clear, r);
        let text: Vec<Line> = HELP
            .iter()
            .chain(&STEP_KEYS)
            .map(|k| Line::from(format!("  {k}")))
            .collect();
        f.render_widget(
            Paragraph::new(text).wrap(Wrap { trim: false }).block(
                Block::default()
                    .borders(Borders::ALL)
                    .title("Keys (h to close)"),
            ),
            r,
        );
    }
}

/// The run console on its own thread, drawing the shared state until the run is over.
pub struct Console {
    state: Arc<Mutex<DeskState>>,
    done: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<(), std::io::Error>>>,
}

impl Console {
    /// Take the terminal and start drawing `state`; keys change the law through `control`;
    /// `q`, Ctrl-C or a lost terminal set `stop` (the run then ends as on a signal).
    pub fn open(
        state: DeskState,
        control: Arc<Control>,
        stop: Arc<AtomicBool>,
    ) -> Result<Console, std::io::Error> {
        let state = Arc::new(Mutex::new(state));
        let done = Arc::new(AtomicBool::new(false));
        let mut terminal = ratatui::try_init()?;
        let (st, dn) = (state.clone(), done.clone());
        let thread = std::thread::spawn(move || {
            let restore = Restore;
            let r = console_loop(&mut terminal, &st, &control, &stop, &dn);
            match &r {
                // Nothing to restore on a terminal that is gone (and writing to it could fail).
                Err(_) => std::mem::forget(restore),
                Ok(()) => drop(restore),
            }
            r
        });
        Ok(Console {
            state,
            done,
            thread: Some(thread),
        })
    }

    /// Where the run's ticks go.
    pub fn state(&self) -> Arc<Mutex<DeskState>> {
        self.state.clone()
    }

    /// The run is over: close the console and give the terminal back; whether it went away.
    pub fn close(mut self) -> Option<std::io::Error> {
        self.join()
    }

    fn join(&mut self) -> Option<std::io::Error> {
        self.done.store(true, Ordering::SeqCst);
        self.thread.take().and_then(|t| match t.join() {
            Ok(Ok(())) => None,
            Ok(Err(e)) => Some(e),
            Err(_) => Some(std::io::Error::other("the console thread panicked")),
        })
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        self.join();
    }
}

/// Draw at about 30 frames a second until the run is over (`done`) or the operator ends it.
fn console_loop(
    terminal: &mut ratatui::DefaultTerminal,
    state: &Mutex<DeskState>,
    control: &Control,
    stop: &AtomicBool,
    done: &AtomicBool,
) -> Result<(), std::io::Error> {
    let mut ui = Ui::default();
    let frame = Duration::from_millis(33);
    while !done.load(Ordering::SeqCst) {
        let keys = frame_keys(terminal).inspect_err(|_| stop.store(true, Ordering::SeqCst))?;
        for k in keys {
            handle_key(control, &mut ui, k);
        }
        if ui.quit {
            stop.store(true, Ordering::SeqCst);
        }
        // A snapshot, so the loop's hook never waits on a draw.
        let snap = state.lock().map(|s| s.clone()).unwrap_or_default();
        if let Err(e) = terminal.draw(|f| draw(f, &snap, control, &ui)) {
            stop.store(true, Ordering::SeqCst);
            return Err(e);
        }
        std::thread::sleep(frame);
    }
    Ok(())
}
