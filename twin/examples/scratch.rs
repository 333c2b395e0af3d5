use controller::{Controller, ControllerConfig};
use hw::run_ticks;
use twin::prelude::*;
use twin::tuning::tune;

fn run(
    cfg: &BeamConfig,
    params: &twin::chain::JointParams,
    ctl: &mut dyn Controller,
    exc: Excitation,
    secs: f64,
) -> Vec<(f64, f64, f64, f64, f64)> {
    let beam = Beam::with_params(cfg, cfg.twin.segments, params.clone()).unwrap();
    let mut b = TwinBackend::new(beam, exc).unwrap();
    let mut rows = vec![];
    let n = (secs / cfg.twin.tick_s) as u64;
    run_ticks(&mut b, ctl, n, |bk, s, c| {
        rows.push((
            s.time_s,
            s.accel_v,
            s.pzt_sensor_v,
            bk.drive().amp_v,
            bk.beam().outputs().tip_deflection_m,
        ));
        let _ = c;
    })
    .unwrap();
    rows
}

fn main() {
    let cfg = BeamConfig::qiu2009();
    let t0 = std::time::Instant::now();
    let tuned = tune(&cfg).unwrap();
    eprintln!("tune {:?}", t0.elapsed());
    let layout = ChainLayout::new(&cfg, cfg.twin.segments);
    let params = JointParams::tuned(&layout, &tuned.params, cfg.beam.length_m).unwrap();
    let args: Vec<String> = std::env::args().collect();
    let exc = Excitation::parse(&args[1], &cfg.excitation).unwrap();
    let secs: f64 = args[2].parse().unwrap();
    let mut ctl: Box<dyn Controller> = if args.len() > 3 {
        let text = std::fs::read_to_string(&args[3]).unwrap();
        ControllerConfig::from_toml_str(&text)
            .unwrap()
            .build(0.002)
            .unwrap()
    } else {
        Box::new(controller::OpenLoop)
    };
    let rows = run(&cfg, &params, ctl.as_mut(), exc, secs);
    // envelope per 0.5 s
    let per = 250;
    for ch in rows.chunks(per) {
        let pa = ch.iter().map(|r| r.1.abs()).fold(0.0, f64::max);
        let pp = ch.iter().map(|r| r.2.abs()).fold(0.0, f64::max);
        let pv = ch.iter().map(|r| r.3.abs()).fold(0.0, f64::max);
        let pw = ch.iter().map(|r| r.4.abs()).fold(0.0, f64::max);
        println!(
            "t={:6.2} accel {:8.4} pzt {:8.4} amp {:7.2} tip {:8.5}",
            ch[0].0, pa, pp, pv, pw
        );
    }
}
