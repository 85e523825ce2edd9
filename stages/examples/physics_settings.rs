//! How the physics settings change the known-answer labels: every case of `simulate::cases`
//! under a list of settings, with the steps and wall time per trial. Each argument is one
//! setting, a comma-separated list of `simulate` parameter overrides (none: the defaults and
//! the settings the defaults were chosen against).
//!
//!   cargo run --release -p graspforge-stages --example physics_settings
//!   cargo run --release -p graspforge-stages --example physics_settings -- dt=0.004,solver_iterations=16

use std::time::Instant;

use graspforge_stages::simulate::SimulateParams;
use graspforge_stages::simulate::cases::{all, run_case};
use graspforge_stages::study::with_overrides;

fn main() {
    let mut settings: Vec<String> = std::env::args().skip(1).collect();
    if settings.is_empty() {
        settings = [
            "",
            "solver_iterations=4",
            "dt=0.004166666666666667",
            "dt=0.0020833333333333333,solver_iterations=64",
            "grip_force_per_weight=0",
            "coulomb_friction=false",
            "settle_time=0",
        ]
        .map(String::from)
        .to_vec();
    }
    let cases = all();
    println!("| setting | known-answer labels right | mean steps | mean ms/trial |");
    println!("|---|---|---|---|");
    for s in &settings {
        let sets: Vec<String> = s
            .split(',')
            .filter(|x| !x.is_empty())
            .map(String::from)
            .collect();
        let p = with_overrides(&SimulateParams::default(), &sets).unwrap_or_else(|e| {
            eprintln!("{e}");
            std::process::exit(2)
        });
        let (mut right, mut steps) = (0, 0);
        let mut wrong = Vec::new();
        let t0 = Instant::now();
        for c in &cases {
            let r = run_case(c, &p);
            steps += r.steps;
            if (c.holds)(&r) {
                right += 1;
            } else {
                wrong.push(format!(
                    "{} ({:?}): {}",
                    c.name,
                    c.procedure,
                    r.outcome.name()
                ));
            }
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3 / cases.len() as f64;
        println!(
            "| {} | {right}/{} {} | {:.0} | {ms:.1} |",
            if s.is_empty() { "defaults" } else { s },
            cases.len(),
            if wrong.is_empty() {
                String::new()
            } else {
                format!("(wrong: {})", wrong.join("; "))
            },
            steps as f64 / cases.len() as f64
        );
    }
}
