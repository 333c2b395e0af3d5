//! The training console renders what a trainee needs — asserted on ratatui's test backend:
//! labels, the scenario, the live values, and the effect of keys.
#![allow(clippy::unwrap_used)]

// The twin's test helpers: the paper rig, tuned once, and a training session on it.
#[path = "../../tests/common/mod.rs"]
mod common;

use beamtwin::console::{draw, handle_key, Ui};
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::Terminal;
use twin::train::Scenario;

fn screen(t: &Terminal<TestBackend>) -> String {
    let b = t.backend().buffer();
    let mut s = String::new();
    for y in 0..b.area.height {
        for x in 0..b.area.width {
            s.push_str(b[(x, y)].symbol());
        }
        s.push('\n');
    }
    s
}

fn key(c: char) -> KeyEvent {
    KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE)
}

#[test]
fn the_console_shows_charts_state_parameters_and_reacts_to_keys() {
    let sc = Scenario::load("stabilise_mode2").unwrap();
    let mut s = common::training_session(sc, None);
    for _ in 0..1500 {
        s.step().unwrap(); // 3 s
    }
    let mut ui = Ui {
        speed: 1.0,
        ..Ui::default()
    };
    let mut term = Terminal::new(TestBackend::new(140, 44)).unwrap();
    term.draw(|f| draw(f, &s, &ui)).unwrap();
    let text = screen(&term);
    for want in [
        "Stabilise mode 2: find the phase-shift delay",
        "t = 3.00 s / 20.0 s",
        "left 17.00 s",
        "ARMED",
        "Tip acceleration (V)",
        "PZT sensor (V)",
        "Actuator voltage (V)",
        "Beam (deflection",
        "law: apf_no_delay",
        "gain   6.000 V/V",
        "dt     0.0 ms",
        "Objective status",
        "Events",
        "start: Stabilise mode 2",
        "t tap",
        "q quit",
    ] {
        assert!(text.contains(want), "missing `{want}` in:\n{text}");
    }
    // ] five times and } twice: Δt = 5 + 10 = 15 ms; + raises the gain by 25 %.
    for c in [']', ']', ']', ']', ']', '}', '}', '+'] {
        handle_key(&mut s, &mut ui, key(c));
    }
    s.step().unwrap();
    term.draw(|f| draw(f, &s, &ui)).unwrap();
    let text = screen(&term);
    assert!(text.contains("dt     15.0 ms"), "{text}");
    assert!(text.contains("gain   7.500 V/V"), "{text}");
    assert!(text.contains("> set dt_ms 15.0"), "{text}");
    // E-stop shows and holds 0 V; the help overlay opens with the keys.
    handle_key(&mut s, &mut ui, key('e'));
    s.step().unwrap();
    term.draw(|f| draw(f, &s, &ui)).unwrap();
    let text = screen(&term);
    assert!(text.contains("E-STOP"), "{text}");
    assert!(text.contains("actuator +0.0 V"), "{text}");
    handle_key(&mut s, &mut ui, key('h'));
    term.draw(|f| draw(f, &s, &ui)).unwrap();
    let text = screen(&term);
    assert!(
        text.contains("Help (h to close)") && text.contains("Briefing"),
        "{text}"
    );
    // A report typed in: f, digits, Enter.
    handle_key(&mut s, &mut ui, key('h'));
    handle_key(&mut s, &mut ui, key('f'));
    for c in ['2', '.', '5'] {
        handle_key(&mut s, &mut ui, key(c));
    }
    term.draw(|f| draw(f, &s, &ui)).unwrap();
    assert!(screen(&term).contains("report f1_hz: 2.5_"));
    handle_key(
        &mut s,
        &mut ui,
        KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE),
    );
    assert!(s.log_lines().any(|l| l.contains("reported f1_hz = 2.5")));
    // A small terminal still draws (resizing must not panic).
    let mut small = Terminal::new(TestBackend::new(60, 20)).unwrap();
    small.draw(|f| draw(f, &s, &ui)).unwrap();
    assert!(screen(&small).contains("Stabilise"));
}
