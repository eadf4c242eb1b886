//! The paper's Fig. 4 net, as shipped in `config/nets/error_recoverer.toml`.
//!
//! The expected indices come from an independent computation: the 6-state
//! CTMC written out by hand from DESIGN.md §1.1 and solved here by Gaussian
//! elimination, sharing no code with the engine.

use std::path::PathBuf;

use gspn::solve::{Method, SolveOptions};
use gspn::{analyze, AnalysisOptions, Net};

fn net_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/nets/error_recoverer.toml")
}

fn load() -> Net {
    gspn::format::read_file(&net_path(), &Vec::new()).expect("the shipped net reads")
}

fn set_rates(net: &mut Net, rates: &[(&str, f64)]) {
    for (name, r) in rates {
        let t = net.transition_index(name).expect("transition exists");
        if let gspn::model::Timing::Timed { rate, .. } = &mut net.transitions[t].timing {
            *rate = *r;
        }
    }
}

/// λ1..λ11 and the two weights → (π over M0, M1, M2, M3, M5, M7).
fn hand_solution(l: [f64; 11], w12: f64, w13: f64) -> [f64; 6] {
    let (p12, p13) = (w12 / (w12 + w13), w13 / (w12 + w13));
    // States: 0=M0 1=M1 2=M2 3=M3 4=M5 5=M7.
    let mut q = [[0.0f64; 6]; 6];
    let mut add = |i: usize, j: usize, r: f64| {
        if i != j {
            q[i][j] += r;
            q[i][i] -= r;
        }
    };
    add(0, 1, l[0]);
    add(0, 2, l[1]);
    add(0, 3, l[2]);
    add(1, 4, l[3]);
    add(1, 0, l[6]);
    add(1, 1, l[10] * p12); // t11 then t12: back to M1
    add(1, 2, l[10] * p13); // t11 then t13: ContourTracking
    add(2, 0, l[8]);
    add(3, 0, l[9]);
    add(4, 1, l[4]);
    add(4, 0, l[5]);
    add(4, 4, l[10] * p12);
    add(4, 5, l[10] * p13);
    add(5, 0, l[7]);
    // Solve πQ = 0 with Σπ = 1: rows of Qᵀ, last replaced by ones.
    let mut a = [[0.0f64; 7]; 6];
    for (j, row) in a.iter_mut().enumerate() {
        for i in 0..6 {
            row[i] = if j == 5 { 1.0 } else { q[i][j] };
        }
        row[6] = if j == 5 { 1.0 } else { 0.0 };
    }
    for c in 0..6 {
        let p = (c..6)
            .max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs()))
            .unwrap();
        a.swap(c, p);
        for r in 0..6 {
            if r != c {
                let f = a[r][c] / a[c][c];
                for k in c..7 {
                    a[r][k] -= f * a[c][k];
                }
            }
        }
    }
    let mut pi = [0.0; 6];
    for i in 0..6 {
        pi[i] = a[i][6] / a[i][i];
    }
    pi
}

fn indices(pi: [f64; 6]) -> [(&'static str, f64); 5] {
    [
        ("U_AutoMove", pi[1] + pi[4]),
        ("U_CT", pi[2] + pi[5]),
        ("U_AutoMapping", pi[3]),
        ("p_E_C_OM", pi[0] + pi[1] + pi[2] + pi[3]),
        ("p_E_NC_OM", pi[4] + pi[5]),
    ]
}

fn measure(r: &gspn::Analysis, name: &str) -> f64 {
    r.measures
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, v)| *v)
        .unwrap_or_else(|| panic!("measure {name} missing"))
}

fn with(method: Method) -> AnalysisOptions {
    AnalysisOptions {
        solve: SolveOptions {
            method,
            ..SolveOptions::default()
        },
        ..AnalysisOptions::default()
    }
}

const INITIAL: [f64; 11] = [
    1000.0, 0.001, 0.001, 0.001, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0,
];
const LEARNED: [f64; 11] = [
    0.317, 0.001, 0.682, 0.682, 0.317, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0,
];

#[test]
fn fig4_net_has_eight_markings_two_vanishing() {
    let net = load();
    assert_eq!(net.places.len(), 7);
    assert_eq!(
        net.transitions.iter().filter(|t| !t.is_immediate()).count(),
        11
    );
    assert_eq!(
        net.transitions.iter().filter(|t| t.is_immediate()).count(),
        2
    );
    let rg = gspn::reach::explore(&net, Default::default()).unwrap();
    assert_eq!(rg.len(), 8);
    assert_eq!(rg.vanishing_count(), 2);
    let p4 = net.place_index("P4").unwrap();
    for s in 0..rg.len() {
        // Exactly the markings with a token in P4 (M4 and M6) are vanishing.
        assert_eq!(rg.vanishing[s], rg.store.get(s)[p4] == 1);
    }
    let r = analyze(&net, &AnalysisOptions::default()).unwrap();
    assert_eq!((r.reachable, r.tangible, r.vanishing), (8, 6, 2));
    assert!(r.dead.is_empty());
}

#[test]
fn emc_and_direct_methods_agree_to_1e12() {
    let mut net = load();
    for rates in [INITIAL, LEARNED] {
        let named: Vec<(String, f64)> =
            (0..11).map(|k| (format!("t{}", k + 1), rates[k])).collect();
        let refs: Vec<(&str, f64)> = named.iter().map(|(n, r)| (n.as_str(), *r)).collect();
        set_rates(&mut net, &refs);
        let emc = analyze(&net, &with(Method::Emc)).unwrap();
        let direct = analyze(&net, &with(Method::Direct)).unwrap();
        let gs = analyze(&net, &with(Method::Iterative)).unwrap();
        for ((a, b), c) in emc
            .steady
            .pi
            .iter()
            .zip(&direct.steady.pi)
            .zip(&gs.steady.pi)
        {
            assert!((a - b).abs() < 1e-12, "emc {a} direct {b}");
            assert!((a - c).abs() < 1e-10, "emc {a} gauss-seidel {c}");
        }
    }
}

fn check_indices(rates: [f64; 11]) {
    let mut net = load();
    let named: Vec<(String, f64)> = (0..11).map(|k| (format!("t{}", k + 1), rates[k])).collect();
    let refs: Vec<(&str, f64)> = named.iter().map(|(n, r)| (n.as_str(), *r)).collect();
    set_rates(&mut net, &refs);
    let expected = indices(hand_solution(rates, 1.0, 1.0));
    for method in [Method::Emc, Method::Direct] {
        let r = analyze(&net, &with(method)).unwrap();
        for (name, want) in expected {
            let got = measure(&r, name);
            assert!(
                (got - want).abs() < 1e-12,
                "{method:?} {name}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn named_indices_at_the_initial_rates() {
    check_indices(INITIAL);
}

#[test]
fn named_indices_at_the_learned_rates() {
    check_indices(LEARNED);
}

#[test]
fn indices_partition_the_environment_states() {
    let r = analyze(&load(), &AnalysisOptions::default()).unwrap();
    let total = measure(&r, "p_E_C_OM") + measure(&r, "p_E_NC_OM");
    assert!((total - 1.0).abs() < 1e-12);
}

#[test]
fn toml_round_trip_preserves_the_net() {
    let net = load();
    let text = gspn::format::write(&net, gspn::format::Format::Toml);
    let back =
        gspn::format::parse(&text, gspn::format::Format::Toml, "round-trip", &Vec::new()).unwrap();
    assert_eq!(net, back);
}
