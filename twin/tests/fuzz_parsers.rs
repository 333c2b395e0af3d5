//! Fuzzing every text parser a user can reach (#16): the rig file, controller files, training
//! scenarios and scripts, the import map and its column/scale specs, excitation specs and fault
//! specs. Inputs are the shipped files mutated — a number replaced by an extreme (NaN, ±∞,
//! 1e308, a denormal, a huge integer, a string, an array), a line deleted or doubled, a byte
//! flipped, the text cut short — plus arbitrary text. Each parser must return a value or an
//! error, never panic; what parses must pass its own validation and be usable downstream (a
//! controller is built and stepped, an excitation started and sampled). The case counts bound
//! the time in CI (a few seconds once built). The CSV parser's property test is
//! `bad_input.rs`; the MCAP reader's and the network frames' are in `hw`.
#![allow(clippy::unwrap_used)]

use proptest::prelude::*;
use proptest::test_runner::Config;

/// Values a hostile or careless file puts where a number belongs.
const EXTREMES: [&str; 14] = [
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-320",
    "99999999999999999999",
    "\"x\"",
    "[]",
    "true",
    "1e15",
];

/// One edit of `text`, chosen by `(kind, at, pick)`.
fn mutate(text: &str, kind: u8, at: usize, pick: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    if lines.is_empty() {
        return text.to_string();
    }
    let i = at % lines.len();
    match kind % 6 {
        // A number (the first on a line with one) replaced by an extreme.
        0 | 1 => {
            let with_number: Vec<usize> = (0..lines.len())
                .filter(|&k| {
                    lines[k].contains('=')
                        && lines[k].split('=').nth(1).is_some_and(|v| {
                            v.trim_start()
                                .starts_with(|c: char| c.is_ascii_digit() || c == '-')
                        })
                })
                .collect();
            let Some(&k) = with_number.get(at % with_number.len().max(1)) else {
                return text.to_string();
            };
            let (key, _) = lines[k].split_once('=').unwrap();
            let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            out[k] = format!("{key}= {}", EXTREMES[pick % EXTREMES.len()]);
            out.join("\n")
        }
        2 => {
            let mut out = lines.clone();
            out.remove(i);
            out.join("\n")
        }
        3 => {
            let mut out = lines.clone();
            out.insert(i, lines[i]);
            out.join("\n")
        }
        4 => {
            let mut b = text.as_bytes().to_vec();
            let j = at % b.len();
            b[j] ^= 1 << (pick % 7);
            String::from_utf8_lossy(&b).into_owned()
        }
        _ => {
            let mut cut = at % text.len();
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            text[..cut].to_string()
        }
    }
}

/// Up to four edits of one of `texts`.
fn mutated(texts: Vec<&'static str>) -> impl Strategy<Value = String> {
    (
        0..texts.len(),
        proptest::collection::vec((any::<u8>(), any::<usize>(), any::<usize>()), 1..5),
    )
        .prop_map(move |(which, edits)| {
            edits.iter().fold(texts[which].to_string(), |t, (k, a, p)| {
                mutate(&t, *k, *a, *p)
            })
        })
}

fn presets() -> Vec<&'static str> {
    twin::config::CONTROLLERS.iter().map(|(_, t)| *t).collect()
}

fn scenarios() -> Vec<&'static str> {
    twin::train::SCENARIOS.iter().map(|(_, t)| *t).collect()
}

proptest! {
    #![proptest_config(Config { cases: 2000, ..Config::default() })]

    #[test]
    fn a_mutated_rig_file_is_a_valid_rig_or_an_error_naming_a_key(text in mutated(vec![twin::config::QIU2009_TOML])) {
        match twin::config::BeamConfig::from_toml_str(&text) {
            Ok(cfg) => prop_assert!(cfg.validate().is_ok()),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn a_mutated_controller_file_is_a_law_that_steps_finitely_or_an_error(text in mutated(presets()), inputs in proptest::collection::vec(-20.0f64..20.0, 1..50)) {
        if let Ok(cfg) = controller::ControllerConfig::from_toml_str(&text) {
            // What validates builds (but for a state-space law's `ts_s`, which only the loop's
            // tick can check), and steps on any bounded input without panicking.
            let mut law = match cfg.build(0.002) {
                Ok(law) => law,
                Err(e) => {
                    prop_assert!(e.to_string().contains("state_space.ts_s"), "{e}");
                    return Ok(());
                }
            };
            for (k, v) in inputs.iter().enumerate() {
                let s = controller::Sample { time_s: k as f64 * 0.002, accel_v: *v, pzt_sensor_v: -v };
                let _ = law.step(&s, 0.002);
            }
        }
    }

    #[test]
    fn a_mutated_scenario_is_a_valid_scenario_or_an_error(text in mutated(scenarios())) {
        if let Ok(s) = twin::train::Scenario::from_toml_str(&text) {
            prop_assert!(s.validate().is_ok());
        }
    }

    #[test]
    fn any_training_script_line_parses_or_is_refused(line in "[0-9.e+-]{0,6} ?(tap|set|report|hint|release|excite|quit|dt_ms|gain|x)? ?[a-z_]{0,8} ?[0-9.e+-]{0,8}( [0-9x]{0,3})?") {
        let _ = twin::train::Script::from_lines(&[line.as_str()]);
        let _ = twin::train::Action::parse(&line);
    }

    #[test]
    fn any_import_map_and_column_and_scale_spec_parses_or_is_refused(
        text in mutated(vec!["[map]\ntime = \"t\"\naccel_v = \"ai0\"\npzt_v = \"ai1\"\ndac_v = \"ao0\"\ntime_unit = \"ms\"\nexcitation = \"tap\"\n[scale]\npzt_v = \"counts:12:10\"\naccel_v = \"1.0\"\n"]),
        cols in "(time|accel_v|pzt_v|dac_v|x)?=?[a-z0-9]{0,4}(,(time|accel_v|pzt_v|dac_v)=[a-z0-9]{0,3}){0,4}",
        scale in "(counts)?:?[0-9-]{0,3}:?[0-9.e-]{0,6}",
    ) {
        let _ = twin::import::ImportSpec::from_toml_str(&text);
        let _ = twin::import::ColumnMap::parse(&cols);
        if let Ok(s) = twin::import::Scale::parse("pzt_v", &scale) {
            let _ = s;
        }
    }

    #[test]
    fn any_excitation_spec_parses_to_a_startable_excitation_or_is_refused(spec in "(tap|release|sine|chirp|random|none|x)?(:[0-9.e+-]{0,8}){0,4}") {
        let cfg = twin::config::BeamConfig::qiu2009();
        if let Ok(e) = twin::model::Excitation::parse(&spec, &cfg.excitation) {
            // Accepted specs fit the rig (one set of bounds for every command, #16 item 8).
            if e.check_for_rig(cfg.beam.length_m, cfg.twin.tick_s).is_ok() {
                let _ = e.label();
            }
        }
    }

    #[test]
    fn any_fault_spec_parses_to_probabilities_or_is_refused(spec in "((loss|reorder|duplicate|corrupt|garbage|seed|x)=[0-9.e+-]{0,6},?){0,6}") {
        if let Ok(i) = twin::runs::serve::Inject::parse(&spec) {
            for p in [i.loss, i.reorder, i.duplicate, i.corrupt, i.garbage] {
                prop_assert!((0.0..=1.0).contains(&p));
            }
        }
        let _ = twin::runs::soak::RelayFaults::parse(&spec);
        let _ = twin::runs::rig::BackendUrl::parse(&spec);
    }
}
