//! Seeded mutation testing of the three readers and the expression
//! parser: mutants of the shipped nets, and of measures, must each end in
//! a net, a value or an error, never a panic, and quickly.
//!
//! `GSPN_MUTATIONS=N` sets the mutants per seed file (default 150, which
//! runs in a few seconds); `GSPN_MUTATION_SEED=S` changes the seed. A
//! longer run: `GSPN_MUTATIONS=20000 cargo test --release -p gspn --test
//! mutation -- --nocapture`.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use gspn::analysis::{compile_measures, tangible_chain};
use gspn::format::{self, Format};
use gspn::reach::ExploreOptions;
use gspn::simulate::{simulate, SimulateOptions};
use gspn::solve::{steady_state, SolveOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The seed files: every shipped net, with the format its name says.
fn seeds() -> Vec<(String, Format, String)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let shared = std::env::var("PETRINAV_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("../../shared"));
    let mut paths = vec![
        root.join("../config/nets/error_recoverer.toml"),
        root.join("tests/data/twin_timed.toml"),
        root.join("tests/data/storm_export.pnml"),
        root.join("tests/data/storm_export.pnpro"),
    ];
    for f in ["philosophers.4.PNPRO", "readers-writers.pnpro"] {
        paths.push(shared.join("benchmarks/gspn").join(f));
    }
    paths
        .into_iter()
        .filter_map(|p| {
            let text = std::fs::read_to_string(&p).ok()?;
            let f = Format::from_path(&p)?;
            Some((p.display().to_string(), f, text))
        })
        .collect()
}

/// Fragments a mutation splices in: the shapes hostile input takes.
const FRAGMENTS: &[&str] = &[
    "€",
    "Ä",
    "😀",
    "\u{0}",
    "\u{a0}",
    "\\",
    "\"",
    "'",
    "<",
    ">",
    "&",
    "&amp;",
    "&#0;",
    "]]>",
    "<!--",
    "(",
    ")",
    "((((((((((",
    "!!!!!!!!",
    "-",
    "+",
    "*",
    "/0",
    "1e308",
    "1e-308",
    "-1",
    "0",
    "NaN",
    "inf",
    "4294967295",
    "4294967296",
    "2147483648",
    "9223372036854775808",
    "1e30",
    "Default,",
    "=",
    "[",
    "]",
    "{",
    "}",
    "\n",
    "[[place]]",
    "[[transition]]",
    "kind = \"immediate\"",
    "weight = 1e308",
    "rate = 0",
    "initial = 2147483647",
    "<arc",
    "</",
    "/>",
    "mult=\"",
    "type=\"IMM\"",
    "priority=\"",
    "P(",
    "E(",
    "X(",
];

fn mutate(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut bytes = text.as_bytes().to_vec();
    for _ in 0..rng.gen_range(1..4) {
        let len = bytes.len().max(1);
        let at = rng.gen_range(0..len).min(bytes.len());
        match rng.gen_range(0..6) {
            0 => {
                if at < bytes.len() {
                    bytes[at] = rng.gen();
                }
            }
            1 => {
                let end = (at + rng.gen_range(1..64)).min(bytes.len());
                bytes.drain(at..end);
            }
            2 => {
                let end = (at + rng.gen_range(1..256)).min(bytes.len());
                let chunk = bytes[at..end].to_vec();
                let times = rng.gen_range(1..20);
                for _ in 0..times {
                    bytes.splice(at..at, chunk.iter().copied());
                }
            }
            3 | 4 => {
                let f = FRAGMENTS[rng.gen_range(0..FRAGMENTS.len())];
                bytes.splice(at..at, f.bytes());
            }
            _ => {
                // Digits are where the numbers are: make one huge.
                if let Some(k) = bytes[at..].iter().position(u8::is_ascii_digit) {
                    let f = ["99999999999", "0", "-7", "1e400", ".5"][rng.gen_range(0..5)];
                    bytes.splice(at + k..at + k + 1, f.bytes());
                }
            }
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

/// The template values the seed file `text` needs, of N = 2 and K = 2.
fn constants_for(text: &str, f: Format) -> format::Constants {
    let options: [&[&str]; 4] = [&[], &["N"], &["K"], &["N", "K"]];
    options
        .iter()
        .map(|names| names.iter().map(|n| (n.to_string(), 2.0)).collect())
        .find(|c: &format::Constants| format::parse(text, f, "seed", c).is_ok())
        .unwrap_or_default()
}

/// Reads a mutant and, when it is a net, runs it through every stage with
/// small limits.
fn exercise(text: &str, f: Format, consts: &format::Constants) {
    let Ok(net) = format::parse(text, f, "mutant", consts) else {
        return;
    };
    let Ok(measures) = compile_measures(&net, &[]) else {
        return;
    };
    let _ = simulate(
        &net,
        &measures,
        &SimulateOptions {
            horizon: 10.0,
            max_firings: 20_000,
            ..SimulateOptions::default()
        },
    );
    if let Ok(chain) = tangible_chain(
        &net,
        ExploreOptions {
            max_states: 3_000,
            ..ExploreOptions::default()
        },
    ) {
        let _ = steady_state(&chain.ctmc, &SolveOptions::default());
    }
    let _ = format::write(&net, Format::Dot);
}

#[test]
fn mutants_of_the_shipped_nets_never_panic_a_reader_or_the_engine() {
    let per_seed = env_usize("GSPN_MUTATIONS", 150);
    let seed = env_usize("GSPN_MUTATION_SEED", 15) as u64;
    let seeds = seeds();
    assert!(seeds.len() >= 4, "seed files missing");
    for (k, (path, f, text)) in seeds.iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (k as u64) << 32);
        let consts = constants_for(text, *f);
        for i in 0..per_seed {
            let mutant = mutate(text, &mut rng);
            let r = catch_unwind(AssertUnwindSafe(|| exercise(&mutant, *f, &consts)));
            if r.is_err() {
                let out = std::env::temp_dir().join(format!("gspn-mutant-{k}-{i}"));
                std::fs::write(&out, &mutant).ok();
                panic!(
                    "mutant {i} of {path} panicked; it is saved in {}",
                    out.display()
                );
            }
        }
    }
}

#[test]
fn mutated_expressions_never_panic_the_parser() {
    let n = env_usize("GSPN_MUTATIONS", 150) * 20;
    let seed = env_usize("GSPN_MUTATION_SEED", 15) as u64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let bases = [
        "P(M3on > 0 & M3go = 0)",
        "E(P1 + P2) / X(t1) - 2*N+1",
        "!(x >= 2) | y != 0 && z <= 1",
        "floor(lambda/3) + ceil(-1.5e2)",
    ];
    let place = |n: &str| {
        ["M3on", "M3go", "P1", "P2", "x", "y", "z"]
            .iter()
            .position(|p| *p == n)
    };
    let transition = |n: &str| (n == "t1").then_some(0);
    for i in 0..n {
        let text = mutate(bases[i % bases.len()], &mut rng);
        let r = catch_unwind(AssertUnwindSafe(|| {
            let _ = gspn::expr::eval_const(&text, &|_| Some(3.0), "");
            let mut c = gspn::expr::CompiledMeasures::default();
            if c.add("m", &text, &place, &transition).is_ok() {
                for a in &c.atoms {
                    let _ = a.eval(&[1, 0, 2, 3, 0, 1, 7]);
                }
                let _ = c.eval(0, &vec![0.5; c.atoms.len()], &|_| 0.25);
            }
        }));
        assert!(r.is_ok(), "expression {text:?} panicked");
    }
}
