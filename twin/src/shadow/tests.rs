//! The shadow's refusals before a run, its channels' schemas, and the stage's messages in a
//! log written by the one writer thread.

use std::sync::{Arc, Mutex};

use hw::log::{schema_of, Recorder, TickMessages};
use hw::writer::LogWriter;

use crate::config::BeamConfig;
use crate::error::TwinError;
use crate::model::Excitation;
use crate::shadow::messages::{ShadowAlarm, ShadowModes, ShadowResidual, ShadowState};
use crate::shadow::{ShadowModel, ShadowReport, ShadowSpec, ShadowStage};

fn shadow_refusal(r: Result<impl Sized, TwinError>, needle: &str) {
    match r {
        Err(TwinError::Argument { name, message }) => {
            assert_eq!(name, "shadow");
            assert!(message.contains(needle), "{message}");
        }
        Err(e) => panic!("another error: {e}"),
        Ok(_) => panic!("accepted; want `{needle}`"),
    }
}

#[test]
fn a_model_for_another_tick_or_an_unknown_drive_is_refused_before_the_run() {
    let cfg = BeamConfig::qiu2009();
    let spec = ShadowSpec::default();
    shadow_refusal(
        ShadowModel::design(&cfg, &spec, 0.001),
        "ticks every 0.001 s",
    );
    let model = ShadowModel::design(&cfg, &spec, cfg.twin.tick_s).expect("designs");
    let report = Arc::new(Mutex::new(ShadowReport::default()));
    let random = Excitation::Random {
        rms_v: 0.5,
        seed: 1,
    };
    shadow_refusal(
        ShadowStage::new(model.clone(), &random, false, report.clone()),
        "generator_v",
    );
    // A tap needs no generator; a generator the backend reports is fine.
    let tap = Excitation::Tap { impulse_n_s: 0.01 };
    assert!(ShadowStage::new(model.clone(), &tap, false, report.clone()).is_ok());
    assert!(ShadowStage::new(model, &random, true, report).is_ok());
}

#[test]
fn the_shadow_channels_have_no_type_union() {
    fn union(v: &serde_json::Value) -> bool {
        match v {
            serde_json::Value::Object(o) => {
                o.get("type").is_some_and(|t| t.is_array())
                    || o.contains_key("anyOf")
                    || o.contains_key("oneOf")
                    || o.values().any(union)
            }
            serde_json::Value::Array(a) => a.iter().any(union),
            _ => false,
        }
    }
    for schema in [
        schema_of::<ShadowState>(),
        schema_of::<ShadowResidual>(),
        schema_of::<ShadowAlarm>(),
        schema_of::<ShadowModes>(),
    ] {
        let v: serde_json::Value = serde_json::from_str(&schema).expect("JSON");
        assert!(!union(&v) && !schema.contains("null"), "{schema}");
    }
}

#[test]
fn the_stage_adds_its_channels_to_every_tick_the_writer_records() {
    let cfg = BeamConfig::qiu2009();
    let model = ShadowModel::design(&cfg, &ShadowSpec::default(), cfg.twin.tick_s).expect("model");
    let report = Arc::new(Mutex::new(ShadowReport::default()));
    let stage = ShadowStage::new(model, &Excitation::None, false, report.clone()).expect("stage");
    let dir = std::env::temp_dir().join(format!("twin-shadow-stage-{}", std::process::id()));
    let path = dir.join("run.mcap");
    let meta = crate::runs::run_meta(&cfg, "test", "open-loop", &Excitation::None, 0.002, None)
        .expect("meta");
    let rec = Recorder::create(&path, &meta).expect("recorder");
    let w = LogWriter::start_staged(Some(rec), Some(stage.into_stage()), None, false);
    let n = 300;
    for k in 0..n {
        let tick = hw::Tick {
            sample: controller::Sample {
                time_s: k as f64 * 0.002,
                accel_v: 0.0,
                pzt_sensor_v: 0.0,
            },
            command: controller::Command::default(),
            timing: hw::TickTiming::default(),
        };
        w.tick(TickMessages::new(
            &tick,
            &hw::Probes::default(),
            "open-loop",
            &controller::Internals::default(),
            false,
            None,
        ));
    }
    w.finish().expect("finished");
    let log = hw::log::read_log(&path).expect("reads");
    let states: Vec<ShadowState> = log.messages().expect("states");
    let residuals: Vec<ShadowResidual> = log.messages().expect("residuals");
    assert_eq!((states.len(), residuals.len()), (n, n));
    assert!(states.windows(2).all(|p| p[1].t_s > p[0].t_s));
    // At rest with nothing driving it, the estimate stays at rest.
    assert!(states
        .iter()
        .all(|s| s.tip_deflection_m == 0.0 && s.modes.len() >= 2));
    let r = report.lock().expect("report");
    assert_eq!(r.ticks, n as u64);
    std::fs::remove_dir_all(&dir).ok();
}

/// A 20 s APF run on the linear twin under a random drive in which the device applied every
/// seventh command one tick late (the previous voltage held one period longer): the alarms the
/// shadow raised and its mean NIS, with or without the device's readback of what it held.
fn late_commands_run(readback: bool) -> (usize, f64) {
    use crate::runs::stepper::{Stepper, StepperSpec};
    use crate::shadow::{Shadow, ShadowInput};
    let cfg = BeamConfig::qiu2009();
    let params = crate::model::tuned_params(&cfg).expect("tuned");
    let spec = StepperSpec {
        model: crate::model::TwinModel::Linear { modes: None },
        excitation: Excitation::Random {
            rms_v: 0.5,
            seed: 3,
        },
        ..StepperSpec::default()
    };
    let mut twin = Stepper::new(&cfg, &params, &spec).expect("stepper");
    let dt = twin.tick_s();
    let model = ShadowModel::design(&cfg, &ShadowSpec::default(), dt).expect("model");
    let mut shadow = Shadow::new(model);
    let apf = crate::config::resolve("apf")
        .expect("resolves")
        .expect("law");
    let mut law = apf.config.build(dt).expect("builds");
    let (mut obs, mut last_u, mut held_v) = (twin.observe(), 0.0, 0.0);
    let (mut alarms, mut nis, n) = (0, 0.0, 10_000);
    for k in 0..n {
        let u = law
            .step(
                &controller::Sample {
                    time_s: obs.time_s,
                    accel_v: obs.accel_v,
                    pzt_sensor_v: obs.pzt_sensor_v,
                },
                dt,
            )
            .dac_v;
        let step = shadow.step(&ShadowInput {
            t_s: obs.time_s,
            dac_v: u,
            generator_v: obs.generator_v,
            accel_v: obs.accel_v,
            pzt_sensor_v: obs.pzt_sensor_v,
            missed: false,
            dac_held_v: readback.then_some(held_v),
            periods: 1,
        });
        alarms += usize::from(step.alarm.is_some());
        nis += step.residual.nis;
        let applied = if k % 7 == 3 { last_u } else { u };
        obs = twin.step(applied, 0.0).expect("steps");
        held_v = twin.backend().drive().dac_out_v;
        last_u = applied;
    }
    (alarms, nis / n as f64)
}

#[test]
fn a_command_the_device_applied_late_is_no_fault_once_it_reports_what_it_held() {
    // Without the readback the shadow cannot tell a late command from a fault (the bug the
    // emulator showed on a loaded machine); with it the prediction is corrected exactly.
    let (blind_alarms, blind_nis) = late_commands_run(false);
    assert!(
        blind_alarms > 0 && blind_nis > 2.5,
        "without the readback: {blind_alarms} alarms, mean NIS {blind_nis}"
    );
    let (alarms, nis) = late_commands_run(true);
    // χ²(2): mean 2; over 10 000 ticks of a consistent filter within ±10 %.
    assert_eq!(alarms, 0, "mean NIS {nis}");
    assert!((nis - 2.0).abs() < 0.2, "mean NIS {nis}");
}
