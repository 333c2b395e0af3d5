use controller::{Apf, SensingPath, SlidingMode, Switching};
use twin::loop_analysis::*;
use twin::prelude::*;
fn main() {
    let cfg = BeamConfig::qiu2009();
    let mut beam = Beam::new(&cfg).unwrap();
    let t = std::time::Instant::now();
    let plant = plant_model(&mut beam, Channel::Accelerometer).unwrap();
    eprintln!("plant {:?} order {}", t.elapsed(), plant.0.order());
    let ol = closed_loop(&plant, &controller::OpenLoop, 0.002).unwrap();
    let m1 = ol.nearest(2.5).unwrap();
    let m2 = ol.nearest(16.4).unwrap();
    println!(
        "open: {:.4} {:.5} | {:.4} {:.5} rho {:.6}",
        m1.frequency_hz, m1.damping_ratio, m2.frequency_hz, m2.damping_ratio, ol.spectral_radius
    );
    for dt in [0.0, 0.0288] {
        for ka in [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0] {
            let apf = Apf::new(
                ka,
                false,
                SensingPath::new(dt, 35.0, 20.0, 0.002).unwrap(),
                5.0,
            )
            .unwrap();
            let l = closed_loop(&plant, &apf, 0.002).unwrap();
            let m1 = l.nearest(2.5).unwrap();
            let m2 = l.nearest(16.4).unwrap();
            println!(
                "apf dt {dt} ka {ka}: {:.3} {:.4} | {:.3} {:.4} rho {:.5}",
                m1.frequency_hz,
                m1.damping_ratio,
                m2.frequency_hz,
                m2.damping_ratio,
                l.spectral_radius
            );
        }
    }
    let pplant = plant_model(&mut beam, Channel::PztSensor).unwrap();
    for inv in [false, true] {
        for (g1, g2) in [(0.3, 0.1), (1.0, 0.3), (3.0, 1.0), (10.0, 3.0)] {
            let f = |f, z, g| controller::PpfFilter {
                resonator: controller::Resonator::new(f, z, 0.002).unwrap(),
                gain_v_per_v: g,
            };
            let p = controller::Ppf::new(
                controller::Input::PztSensor,
                vec![f(2.5, 0.3, g1), f(16.41, 0.1, g2)],
                inv,
                5.0,
            )
            .unwrap();
            let l = closed_loop(&pplant, &p, 0.002).unwrap();
            let m1 = l.nearest(2.5).unwrap();
            let m2 = l.nearest(16.4).unwrap();
            println!(
                "ppf inv {inv} {g1} {g2}: {:.3} {:.4} | {:.3} {:.4} rho {:.5}",
                m1.frequency_hz,
                m1.damping_ratio,
                m2.frequency_hz,
                m2.damping_ratio,
                l.spectral_radius
            );
        }
    }
    for (eps, kr, sigma) in [
        (0.5, 3.0, 0.2),
        (5.0, 3.0, 0.2),
        (5.0, 1.0, 0.2),
        (5.0, 2.0, 0.2),
        (5.0, 2.0, 0.5),
        (5.0, 0.0, 0.3),
        (3.0, 2.0, 0.3),
        (8.0, 2.0, 0.3),
    ] {
        let v = SlidingMode::new(
            SensingPath::new(0.0288, eps, 20.0, 0.002).unwrap(),
            1.0,
            1.25,
            kr,
            Switching::Saturation { sigma },
            None,
            5.0,
        )
        .unwrap();
        let l = closed_loop(&plant, &v, 0.002).unwrap();
        let m1 = l.nearest(2.5).unwrap();
        let m2 = l.nearest(16.4).unwrap();
        println!(
            "satvsc eps {eps} kr {kr} sigma {sigma}: {:.3} {:.4} | {:.3} {:.4} rho {:.5}",
            m1.frequency_hz, m1.damping_ratio, m2.frequency_hz, m2.damping_ratio, l.spectral_radius
        );
    }
}
