//! The consoles render what an operator needs — asserted on ratatui's test backend. The
//! training console: labels, the scenario, the live values, and the effect of keys. The run
//! console (#15): a real run fed tick by tick, its keys changing the running law through the
//! operator's control — the gain from the next tick, e-stop holding 0 V, every change on record.
#![allow(clippy::unwrap_used)]

// The twin's test helpers: the paper rig, tuned once, and a training session on it.
#[path = "../../tests/common/mod.rs"]
mod common;

use std::sync::{Arc, Mutex};

use beamtwin::console::desk::{self, DeskState};
use beamtwin::console::{draw, handle_key, Ui};
use beamtwin::control::Control;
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

#[test]
fn the_run_console_shows_a_running_law_and_its_keys_change_it_at_a_tick_boundary() {
    let (cfg, params) = common::rig();
    let spec = twin::runs::RunSpec {
        controller: twin::config::resolve("apf").unwrap(),
        excitation: twin::model::Excitation::Tap { impulse_n_s: 0.004 },
        duration_s: 3.0,
        shape_rate_hz: 50.0,
        log_path: None,
        model: Default::default(),
    };
    let control = Control::new(
        spec.controller.as_ref().map(|c| c.config.clone()),
        0.002,
        false,
    );
    let desk = Arc::new(Mutex::new(DeskState {
        title: "simulate on the twin".into(),
        duration_s: 3.0,
        amp_gain: cfg.signal_chain.amplifier.gain,
        ..Default::default()
    }));
    // Keys pressed while the run goes: + at 1 s (gain 6 → 7.5), e at 2 s — on the run's log
    // writer thread, as the console's keys reach a real run from a thread of their own.
    let seen = Arc::new(Mutex::new((
        desk::Ui::default(),
        Terminal::new(TestBackend::new(140, 44)).unwrap(),
        Vec::new(),
        Vec::new(),
    )));
    let (c, d, s) = (control.clone(), desk.clone(), seen.clone());
    let on_tick = move |m: &hw::log::TickMessages, _: Option<&mut hw::log::Recorder>| {
        let mut g = s.lock().unwrap();
        let (ui, term, dac, taken) = &mut *g;
        let actions = c.take_actions();
        d.lock().unwrap().push(m, &actions);
        taken.extend(actions);
        dac.push((m.sample.t_s, m.command.dac_v));
        let k = (m.sample.t_s / 0.002).round() as u64;
        if k == 500 {
            assert_eq!(
                desk::handle_key(&c, ui, key('+')).as_deref(),
                Some("set gain 7.5")
            );
        }
        if k == 1000 {
            term.draw(|f| desk::draw(f, &d.lock().unwrap(), &c, ui))
                .unwrap();
            desk::handle_key(&c, ui, key('e'));
        }
    };
    // Paced (at 4× real time) as a watched run is, so the loop waits between ticks as it would.
    let watch = twin::runs::simulate::Watch {
        pace: Some(4.0),
        on_tick: hw::writer::on_tick(on_tick),
        law_slot: Some(control.slot()),
    };
    twin::runs::simulate::simulate_until(cfg, params, &spec, None, Some(watch)).unwrap();
    // The hook ended with the run's writer thread: what it saw is ours again.
    let (mut ui, mut term, dac, taken) = Arc::try_unwrap(seen)
        .unwrap_or_else(|_| panic!("the watcher outlived the run"))
        .into_inner()
        .unwrap();
    let text = screen(&term);
    for want in [
        "simulate on the twin",
        "t = 2.00 s / 3.0 s",
        "ARMED",
        "Tip acceleration (V)",
        "PZT sensor (V)",
        "Actuator voltage (V)",
        "Beam (deflection",
        "law: apf",
        "gain   7.5000",
        "dt_ms  28.8000",
        "armed  true",
        "s console > set gain 7.5: gain = 7.5",
        "e E-STOP",
        "q end the run",
    ] {
        assert!(text.contains(want), "missing `{want}` in:\n{text}");
    }
    // Each change is stamped with the loop's time when its key was pressed (the keys come at
    // 1 s and 2 s of the writer thread, which may trail the loop by a few ticks), and the
    // console shows that stamp.
    let stamp = |action: &str| {
        let a = taken
            .iter()
            .find(|a| a.action == action)
            .unwrap_or_else(|| panic!("no `{action}` in {taken:?}"));
        assert!(a.accepted && a.source == "console", "{a:?}");
        a.t_s
    };
    let (t_gain, t_estop) = (stamp("set gain 7.5"), stamp("set estop true"));
    assert!((1.0..1.1).contains(&t_gain), "gain stamped {t_gain} s");
    assert!((2.0..2.1).contains(&t_estop), "e-stop stamped {t_estop} s");
    let shown = format!("{t_gain:.2} s console > set gain 7.5: gain = 7.5");
    assert!(text.contains(&shown), "missing `{shown}` in:\n{text}");
    // The e-stop: 0 V from the tick after its stamp (or the one after that, when the key landed
    // while a tick was being computed) to the end; before it, the law drove.
    let first_zero = dac
        .iter()
        .rposition(|(_, v)| *v != 0.0)
        .map_or(0, |i| i + 1);
    let t_stop = dac.get(first_zero).map_or(f64::NAN, |x| x.0);
    let after_ticks = ((t_stop - t_estop) / 0.002).round();
    assert!(
        (1.0..=2.0).contains(&after_ticks),
        "the e-stop stamped {t_estop} s took effect at {t_stop} s"
    );
    assert!(dac.iter().any(|(t, v)| *t < 2.0 && v.abs() > 1e-3));
    term.draw(|f| desk::draw(f, &desk.lock().unwrap(), &control, &ui))
        .unwrap();
    let text = screen(&term);
    assert!(
        text.contains("E-STOP") && text.contains("estop  true"),
        "{text}"
    );
    // Arming is refused while the e-stop is latched, and the refusal is shown.
    desk::handle_key(&control, &mut ui, key('a'));
    desk.lock().unwrap().push(
        &hw::log::TickMessages {
            timing: None,
            shape: None,
            ..fake_tick()
        },
        &control.take_actions(),
    );
    term.draw(|f| desk::draw(f, &desk.lock().unwrap(), &control, &ui))
        .unwrap();
    let text = screen(&term);
    assert!(text.contains("set armed true: REFUSED: e-stop"), "{text}");
    // q asks to end the run; h opens the keys.
    desk::handle_key(&control, &mut ui, key('h'));
    desk::handle_key(&control, &mut ui, key('q'));
    assert!(ui.help && ui.quit);
}

/// A tick's messages with nothing in them but the law's name.
fn fake_tick() -> hw::log::TickMessages {
    hw::log::TickMessages {
        sample: hw::log::DaqSample {
            t_s: 3.0,
            accel_v: 0.0,
            pzt_sensor_v: 0.0,
            tip_accel_mps2: None,
            tip_deflection_m: None,
            dac_held_v: None,
            device_seq: None,
        },
        command: hw::log::DaqCommand {
            t_s: 3.0,
            dac_v: 0.0,
            amp_v: None,
            generator_v: None,
        },
        state: hw::log::ControllerState {
            t_s: 3.0,
            law: "apf".into(),
            filtered_v: None,
            sliding_v: None,
            ppf_v: None,
            state_norm: None,
            output_v: None,
        },
        timing: None,
        shape: None,
        extra: Vec::new(),
    }
}
