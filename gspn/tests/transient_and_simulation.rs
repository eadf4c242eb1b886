//! Transient analysis and the token game, checked against the steady state.

use std::path::PathBuf;

use gspn::analysis::{compile_measures, evaluate, tangible_chain};
use gspn::simulate::{simulate, SimulateOptions};
use gspn::transient::transient;
use gspn::{analyze, AnalysisOptions, Net};

fn error_recoverer() -> Net {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/nets/error_recoverer.toml");
    gspn::format::read_file(&path, &Vec::new()).unwrap()
}

/// The paper's net with the learned rates of §5.2, whose probabilities are
/// all of a size a simulation can estimate.
fn learned() -> Net {
    let mut net = error_recoverer();
    for (name, r) in [
        ("t1", 0.317),
        ("t2", 0.001),
        ("t3", 0.682),
        ("t4", 0.682),
        ("t5", 0.317),
    ] {
        let t = net.transition_index(name).unwrap();
        net.transitions[t].timing = gspn::model::Timing::Timed {
            rate: r,
            servers: gspn::model::Servers::Single,
        };
    }
    net
}

#[test]
fn transient_tends_to_the_steady_state() {
    let net = gspn::models::kanban(1).unwrap();
    let steady = analyze(&net, &AnalysisOptions::default()).unwrap();
    let chain = tangible_chain(&net, Default::default()).unwrap();
    let late = transient(&chain.ctmc, 2_000.0, 1e-12).unwrap();
    for (a, b) in late.pi.iter().zip(&steady.steady.pi) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    let early = transient(&chain.ctmc, 0.0, 1e-12).unwrap();
    assert_eq!(early.pi[0], 1.0);
}

#[test]
fn transient_probabilities_stay_a_distribution_through_vanishing_markings() {
    let net = learned();
    let chain = tangible_chain(&net, Default::default()).unwrap();
    let measures = compile_measures(&net, &[]).unwrap();
    for t in [0.5, 2.0, 10.0] {
        let r = transient(&chain.ctmc, t, 1e-12).unwrap();
        let total: f64 = r.pi.iter().sum();
        assert!((total - 1.0).abs() < 1e-10);
        let e = evaluate(&net, &chain, &r.pi, &measures);
        let env: f64 = e
            .measures
            .iter()
            .filter(|(n, _)| n.starts_with("p_E"))
            .map(|(_, v)| v)
            .sum();
        assert!((env - 1.0).abs() < 1e-10, "t={t}: {env}");
    }
}

#[test]
fn token_game_agrees_with_the_analytic_measures() {
    let net = learned();
    let exact = analyze(&net, &AnalysisOptions::default()).unwrap();
    let measures = compile_measures(&net, &[]).unwrap();
    let opts = SimulateOptions {
        horizon: 20_000.0,
        seed: 7,
        ..SimulateOptions::default()
    };
    let sim = simulate(&net, &measures, &opts).unwrap();
    for ((name, est), (_, want)) in sim.measures.iter().zip(&exact.measures) {
        // 4 half-widths: the seed is fixed, so this cannot flake, and a wrong
        // firing rule is off by far more.
        assert!(
            (est.mean - want).abs() <= 4.0 * est.half_width + 1e-9,
            "{name}: simulated {} ± {} vs exact {want}",
            est.mean,
            est.half_width
        );
        assert!(est.half_width < 0.02, "{name}: interval too wide");
    }
    for ((name, est), (_, want)) in sim.throughput.iter().zip(&exact.throughput) {
        if want * opts.horizon < 10.0 {
            // Expected to fire fewer than 10 times in the run: no estimate.
            continue;
        }
        assert!(
            (est.mean - want).abs() <= 4.0 * est.half_width + 1e-9,
            "X({name}): simulated {} ± {} vs exact {want}",
            est.mean,
            est.half_width
        );
    }
}

#[test]
fn same_seed_same_run() {
    let net = learned();
    let measures = compile_measures(&net, &[]).unwrap();
    let opts = SimulateOptions {
        horizon: 500.0,
        seed: 42,
        ..SimulateOptions::default()
    };
    let a = simulate(&net, &measures, &opts).unwrap();
    let b = simulate(&net, &measures, &opts).unwrap();
    assert_eq!(a.firings, b.firings);
    assert_eq!(a.measures, b.measures);
    let c = simulate(&net, &measures, &SimulateOptions { seed: 43, ..opts }).unwrap();
    assert_ne!(a.firings, c.firings);
}

#[test]
fn token_game_stops_at_a_deadlock() {
    let mut b = gspn::NetBuilder::new("one-shot");
    let p = b.place("p", 1);
    let q = b.place("q", 0);
    let t = b.timed("t", 2.0);
    b.input(t, p, 1).output(t, q, 1);
    let net = b.build().unwrap();
    let measures = compile_measures(&net, &[]).unwrap();
    let sim = simulate(&net, &measures, &SimulateOptions::default()).unwrap();
    assert_eq!(sim.firings, 1);
    assert!(sim.dead_at.is_some());
}
