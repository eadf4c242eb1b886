//! Nets on which Storm 2.0.0 and petrinav disagree, each decided by an exact
//! small-case computation and a long seeded simulation (issue 2: "Storm is a
//! peer, not ground truth").

use std::path::PathBuf;

use gspn::analysis::compile_measures;
use gspn::simulate::{simulate, SimulateOptions};
use gspn::solve::{Method, SolveOptions};
use gspn::{analyze, AnalysisOptions};

/// Two timed transitions with identical arcs, `fast` (rate 3) and `slow`
/// (rate 1), both P0 -> P1; an immediate `hop` P1 -> P2; `back` (rate 2)
/// P2 -> P0. The tangible chain is P0 -(3+1)-> P2 -(2)-> P0, so
/// P(P0) = (1/4) / (1/4 + 1/2) = 1/3. Storm 2.0.0 answers 0.6667, as if only
/// one of the twin transitions fired: off by a factor of two.
#[test]
fn twin_timed_transitions_both_count() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/twin_timed.toml");
    let net = gspn::format::read_file(&path, &Vec::new()).unwrap();
    let exact = (1.0 / 4.0) / (1.0 / 4.0 + 1.0 / 2.0);
    for method in [Method::Emc, Method::Direct, Method::Iterative] {
        let opts = AnalysisOptions {
            solve: SolveOptions {
                method,
                ..SolveOptions::default()
            },
            measures: vec![("p0".into(), "P0 > 0".into())],
            ..AnalysisOptions::default()
        };
        let r = analyze(&net, &opts).unwrap();
        assert!(
            (r.measures[0].1 - exact).abs() < 1e-12,
            "{method:?}: {}",
            r.measures[0].1
        );
    }
    let measures = compile_measures(&net, &[("p0".into(), "P0 > 0".into())]).unwrap();
    let sim = simulate(
        &net,
        &measures,
        &SimulateOptions {
            horizon: 200_000.0,
            seed: 2026,
            ..SimulateOptions::default()
        },
    )
    .unwrap();
    let est = sim.measures[0].1;
    assert!((est.mean - exact).abs() < 4.0 * est.half_width, "{est:?}");
    assert!(
        (est.mean - 2.0 / 3.0).abs() > 100.0 * est.half_width,
        "Storm's answer is excluded"
    );
}
