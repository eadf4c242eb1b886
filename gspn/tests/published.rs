//! The published figures of `shared/benchmarks/gspn/README.md`, reproduced
//! from the real GreatSPN files and from the Kanban description.

use std::path::PathBuf;

use gspn::solve::{Method, SolveOptions};
use gspn::{analyze, Analysis, AnalysisOptions, Net};

fn shared() -> PathBuf {
    match std::env::var_os("PETRINAV_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"),
    }
}

fn bench_net(file: &str, consts: &[(&str, f64)]) -> Net {
    let path = shared().join("benchmarks/gspn").join(file);
    let consts = consts.iter().map(|(k, v)| (k.to_string(), *v)).collect();
    gspn::format::read_file(&path, &consts)
        .unwrap_or_else(|e| panic!("{e} (set PETRINAV_SHARED to the shared/ folder)"))
}

fn run(net: &Net, measures: &[(&str, &str)], method: Method) -> Analysis {
    let opts = AnalysisOptions {
        solve: SolveOptions {
            method,
            tolerance: 1e-14,
            ..SolveOptions::default()
        },
        measures: measures
            .iter()
            .map(|(n, e)| (n.to_string(), e.to_string()))
            .collect(),
        ..AnalysisOptions::default()
    };
    analyze(net, &opts).unwrap()
}

fn measure(r: &Analysis, name: &str) -> f64 {
    r.measures.iter().find(|(n, _)| n == name).unwrap().1
}

fn throughput(r: &Analysis, name: &str) -> f64 {
    r.throughput.iter().find(|(n, _)| n == name).unwrap().1
}

#[test]
fn fms_state_spaces_and_m3_idle_probability() {
    let published = [
        (1.0, 139, 73, 66, 0.0321033045),
        (2.0, 583, 259, 324, 0.0629410505),
        (3.0, 1675, 675, 1000, 0.0922603512),
    ];
    for (n, markings, tangible, vanishing, p) in published {
        let net = bench_net("flexible-manufacturing.PNPRO", &[("N", n)]);
        for method in [Method::Emc, Method::Direct, Method::Iterative] {
            let r = run(&net, &[("q", "P(M3on > 0 & M3go = 0)")], method);
            assert_eq!(
                (r.reachable, r.tangible, r.vanishing),
                (markings, tangible, vanishing)
            );
            let got = measure(&r, "q");
            // The published values have 10 decimals.
            assert!((got - p).abs() < 1e-10, "N={n} {method:?}: {got} vs {p}");
        }
    }
}

#[test]
fn readers_writers_k5_database_busy_probability() {
    let net = bench_net("readers-writers.pnpro", &[("K", 5.0)]);
    let r = run(&net, &[("db", "p_db = 1")], Method::Direct);
    assert_eq!((r.reachable, r.tangible, r.vanishing), (842, 201, 641));
    assert!((measure(&r, "db") - 0.88452348).abs() < 1e-8);
}

#[test]
fn philosophers_4_mean_time_to_deadlock_is_550_over_101() {
    let net = bench_net("philosophers.4.PNPRO", &[]);
    for method in [Method::Direct, Method::Iterative] {
        let r = run(&net, &[], method);
        assert_eq!(r.reachable, 34);
        assert_eq!(r.dead.len(), 1);
        let t = r.steady.mean_time_to_absorption.unwrap();
        assert!((t - 550.0 / 101.0).abs() < 1e-12, "{method:?}: {t}");
    }
}

#[test]
fn philosophers_12_mean_time_to_deadlock() {
    let net = bench_net("philosophers.12.PNPRO", &[]);
    let gs = run(&net, &[], Method::Iterative);
    assert_eq!(gs.reachable, 39_202);
    let t = gs.steady.mean_time_to_absorption.unwrap();
    // The README gives 9.557359896. `tests/data/crosscheck_philosophers.py`
    // reads the file on its own and solves in 80-bit long double to a
    // residual of 7e-18: 9.5573597074187 (and 550/101 to 2e-17 at N=4).
    // That is 2e-8 relative below the README, whose figure carries a
    // peer's ~1e-7 precision; the value checked is the long-double one.
    let long_double = 9.557_359_707_418_707;
    assert!((t - long_double).abs() / long_double < 1e-10, "{t}");
    assert!((t - 9.557359896).abs() / 9.557359896 < 1e-7, "{t}");
}

#[test]
fn absorbing_net_puts_all_long_run_mass_on_the_deadlock() {
    let net = bench_net("philosophers.4.PNPRO", &[]);
    let r = run(&net, &[], Method::Direct);
    let total: f64 = r.steady.pi.iter().sum();
    assert!((total - 1.0).abs() < 1e-12);
    assert_eq!(r.steady.classes.len(), 1);
    assert_eq!(r.steady.classes[0].states.len(), 1);
}

#[test]
fn kanban_states_transitions_and_throughput() {
    let published = [
        (1, 160, 616, 0.0925846346333826, 1e-12),
        (2, 4_600, 28_120, 0.1738717062, 1e-10),
    ];
    for (n, states, transitions, x_in, tol) in published {
        let net = gspn::models::kanban(n).unwrap();
        let r = run(&net, &[], Method::Iterative);
        assert_eq!((r.reachable, r.tangible, r.vanishing), (states, states, 0));
        assert_eq!(r.ctmc_transitions, transitions);
        let got = throughput(&r, "in");
        assert!((got - x_in).abs() < tol, "N={n}: {got} vs {x_in}");
    }
}

/// Kanban N=3. The README's throughput, 0.2330632923, is 8e-6 away from
/// what petrinav computes. Storm 2.0.0 on the same net gives 0.2330711690
/// (its precision is ~1e-8 here), agreeing with petrinav and not with the
/// README, and so does the independent scipy computation in
/// `tests/data/crosscheck_kanban.py`. The state and transition counts match the
/// README exactly. The value checked is therefore the one the two independent
/// tools agree on, to Storm's precision.
#[test]
fn kanban_3_throughput_agrees_with_storm() {
    kanban_agrees_with_storm(3, (58_400, 446_400), 0.233_071_168_967_501_77);
}

/// Kanban with `n` cards: the README's counts of markings and CTMC
/// transitions, and the throughput of `in` to 1e-8 of Storm's.
fn kanban_agrees_with_storm(n: u32, counts: (usize, usize), storm: f64) {
    let net = gspn::models::kanban(n).unwrap();
    let r = run(&net, &[], Method::Iterative);
    assert_eq!((r.reachable, r.ctmc_transitions), counts);
    let got = throughput(&r, "in");
    assert!((got - storm).abs() < 1e-8, "N={n}: {got} vs Storm {storm}");
}

/// Kanban N=4. The README gives 0.2762966549 for the throughput of `in`,
/// and says Storm is 4e-4 off it. petrinav computes 0.2758897531 and
/// Storm 2.0.0 gives 0.2758897564: 3e-9 apart, within Storm's precision,
/// and both 4.07e-4 from the README. The counts of states and transitions
/// match the README, and so do the throughputs at N=1, 2 and 5, so the net
/// is the same. A seeded token game decides (the ignored test below): over
/// 1.5e8 time units (473 M firings) it estimates 0.275907 ± 0.000070 (95 %),
/// with the computed value 0.5 σ away and the README's 11 σ. The value
/// checked is therefore the computed one, to Storm's precision.
#[test]
fn kanban_4_throughput_agrees_with_storm() {
    kanban_agrees_with_storm(4, (454_475, 3_979_850), 0.275_889_756_385_744);
}

/// The simulation behind the note above, shortened to 4e7 time units: the
/// interval must hold the computed throughput and leave out the README's.
/// Both margins are wide (about 0.5 σ and 6 σ), so another random stream
/// would not flip the outcome.
#[test]
#[ignore = "about 25 s in release: cargo test --release -p gspn --test published -- --ignored"]
fn kanban_4_long_simulation_sides_with_the_computed_throughput() {
    let net = gspn::models::kanban(4).unwrap();
    let computed = throughput(&run(&net, &[], Method::Iterative), "in");
    let measures = gspn::analysis::compile_measures(&net, &[]).unwrap();
    let opts = gspn::simulate::SimulateOptions {
        horizon: 4e7,
        seed: 7,
        // A long run on purpose: past the default guard of 10^8 firings.
        max_firings: 2_000_000_000,
        ..Default::default()
    };
    let sim = gspn::simulate::simulate(&net, &measures, &opts).unwrap();
    let x = sim.throughput.iter().find(|(n, _)| n == "in").unwrap().1;
    let sigma = x.half_width / 2.093; // Student t, 19 degrees of freedom.
    let readme = 0.276_296_654_9;
    assert!(
        (x.mean - computed).abs() < 3.3 * sigma,
        "{x:?} vs computed {computed}"
    );
    assert!(
        (x.mean - readme).abs() > 3.3 * sigma,
        "{x:?} vs README {readme}"
    );
}

#[test]
fn semiflow_bounds_hold_in_every_reachable_marking_and_no_field_widens() {
    let nets = [
        bench_net("flexible-manufacturing.PNPRO", &[("N", 3.0)]),
        bench_net("readers-writers.pnpro", &[("K", 5.0)]),
        bench_net("philosophers.12.PNPRO", &[]),
        gspn::models::kanban(3).unwrap(),
    ];
    for net in &nets {
        let bounds = gspn::invariants::place_bounds(net, 10_000);
        assert!(
            bounds.iter().all(Option::is_some),
            "{} is conservative",
            net.name
        );
        let rg = gspn::reach::explore(net, Default::default()).unwrap();
        assert_eq!(rg.widenings, 0, "{}: fields sized by the bounds", net.name);
        // Exploration widens a field a marking outgrows, so a bound that
        // were too small would still show here as a larger count.
        let mut most = vec![0u64; net.places.len()];
        for i in 0..rg.len() {
            for (m, v) in most.iter_mut().zip(rg.store.get(i)) {
                *m = (*m).max(u64::from(v));
            }
        }
        for (p, (b, m)) in bounds.iter().zip(&most).enumerate() {
            assert!(
                b.unwrap() >= *m,
                "{}: place {} holds {m}, above its bound {b:?}",
                net.name,
                net.places[p].name
            );
        }
    }
}
