use std::time::Instant;
use twin::{chain::Beam, config::BeamConfig};
fn main() {
    for (n, sub) in [(10usize, 1usize), (20, 1), (20, 4), (20, 8), (40, 1)] {
        let mut cfg = BeamConfig::qiu2009();
        cfg.twin.segments = n;
        cfg.twin.substeps = sub;
        let mut b = Beam::untuned(&cfg, n).unwrap();
        b.set_tip_force(1.0);
        b.step();
        b.set_tip_force(0.0);
        let t0 = Instant::now();
        let ticks = 2000;
        for _ in 0..ticks { b.step(); }
        let dt = t0.elapsed().as_secs_f64();
        let sim = ticks as f64 * cfg.twin.tick_s;
        println!("N={n} sub={sub}: {:.1} us/substep, RTF {:.2}, tip {:e}", dt/(ticks*sub) as f64*1e6, sim/dt, b.outputs().tip_deflection_m);
    }
}
