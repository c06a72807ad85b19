#![allow(clippy::all)]
use gearlube_gpu::model::*;
use gearlube_gpu::solver::rk4::Rk4;
use gearlube_gpu::solver::rk45::Rk45;
use gearlube_gpu::solver::*;
fn main() {
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string("tests/data/reference_points.json").unwrap())
            .unwrap();
    let pts = d["points"].as_array().unwrap();
    let which: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    for (i, pt) in pts.iter().enumerate() {
        if !which.is_empty() && !which.contains(&i) {
            continue;
        }
        let mut phys = Physical::default();
        phys.viscosity = pt["viscosity"].as_f64().unwrap();
        let opt = Options {
            model: Model::parse(pt["model"].as_str().unwrap()).unwrap(),
            profile: if pt["contact_profile"] == "exact" {
                ContactProfile::Exact
            } else {
                ContactProfile::Fourier30
            },
            ..Default::default()
        };
        let ns = pt["substeps"].as_u64().unwrap() as u32;
        let rpm = pt["speed_rpm"].as_f64().unwrap();
        let p: Params<f64> = Params::new(&phys, &opt);
        let sp = [Speed::new(rpm, 50.0, 1e-5, ns)];
        let t = std::time::Instant::now();
        let (m, _) = run_lane(
            &p,
            &sp,
            Window {
                discard: 100000,
                average: 20000,
            },
            &mut Rk4 {
                dt: 1e-5,
                substeps: ns,
            },
            Start::default(),
            |_| {},
        );
        let m = m[0];
        let rr = m.rdte / pt["rdte"].as_f64().unwrap() - 1.0;
        let ro = m.odte / pt["odte"].as_f64().unwrap() - 1.0;
        print!(
            "{i:2} {} {rpm} {} ns={ns} {:?} rdte {rr:+.2e} odte {ro:+.2e} sep {} vs {} fen {:.1} vs {:.1} ({:.2}s)",
            opt.model.name(),
            phys.viscosity,
            opt.profile,
            m.separated_fraction,
            pt["separated_fraction"],
            m.max_fen,
            pt["max_fen"].as_f64().unwrap(),
            t.elapsed().as_secs_f64()
        );
        if std::env::var("RK45").is_ok() {
            let t = std::time::Instant::now();
            let sp1 = [Speed::new(rpm, 50.0, 1e-5, 1)];
            let mut st = Rk45::new(&p, 1e-5, 1e-9);
            let (m2, _) = run_lane(
                &p,
                &sp1,
                Window {
                    discard: 100000,
                    average: 20000,
                },
                &mut st,
                Start::default(),
                |_| {},
            );
            print!(
                " | rk45 rdte {:+.2e} odte {:+.2e} steps {} rej {} ev {} ({:.2}s)",
                m2[0].rdte / m.rdte - 1.0,
                m2[0].odte / m.odte - 1.0,
                st.steps,
                st.rejected,
                st.events,
                t.elapsed().as_secs_f64()
            );
        }
        println!();
    }
}
