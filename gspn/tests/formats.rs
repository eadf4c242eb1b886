//! Readers and writers: files written by other tools, round trips, bad input.

use std::path::PathBuf;

use gspn::format::{self, Format, FormatError};
use gspn::model::{Servers, Timing};
use gspn::Net;

fn data(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(file)
}

type Arcs = Vec<(String, u32)>;

/// Inputs, outputs and inhibitors of `t`, by place name, sorted.
fn arcs(net: &Net, t: &str) -> (Arcs, Arcs, Arcs) {
    let tr = &net.transitions[net.transition_index(t).unwrap()];
    let named = |a: &[gspn::model::Arc]| {
        let mut v: Vec<(String, u32)> = a
            .iter()
            .map(|a| (net.places[a.place].name.clone(), a.multiplicity))
            .collect();
        v.sort();
        v
    };
    (named(&tr.inputs), named(&tr.outputs), named(&tr.inhibitors))
}

fn s(v: &[(&str, u32)]) -> Arcs {
    v.iter().map(|(n, k)| (n.to_string(), *k)).collect()
}

#[test]
fn reads_pnpro_written_by_storm() {
    let net = format::read_file(&data("storm_export.pnpro"), &Vec::new()).unwrap();
    assert_eq!(net.places.len(), 4);
    assert_eq!(net.initial_marking(), vec![2, 0, 1, 0]);
    assert_eq!(
        arcs(&net, "arrive"),
        (s(&[]), s(&[("buf", 1)]), s(&[("buf", 4)]))
    );
    assert_eq!(
        arcs(&net, "start"),
        (s(&[("buf", 2), ("idle", 1)]), s(&[("busy", 1)]), s(&[]))
    );
    assert_eq!(arcs(&net, "serve").1, s(&[("done", 2), ("idle", 1)]));
    let start = &net.transitions[net.transition_index("start").unwrap()];
    assert_eq!(
        start.timing,
        Timing::Immediate {
            weight: 3.0,
            priority: 2
        }
    );
    // Storm's exporter writes nservers="1" for every timed transition.
    let serve = &net.transitions[net.transition_index("serve").unwrap()];
    assert_eq!(
        serve.timing,
        Timing::Timed {
            rate: 2.0,
            servers: Servers::Single
        }
    );
}

#[test]
fn pnpro_without_nservers_is_infinite_server() {
    let text = r#"<project><gspn name="g"><nodes>
        <place name="p" marking="3"/>
        <transition name="t" type="EXP" delay="2*r"/>
        <constant name="r" consttype="REAL" value="0.5"/>
      </nodes><edges><arc head="t" tail="p" kind="INPUT"/></edges></gspn></project>"#;
    let net = format::parse(text, Format::Pnpro, "inline", &Vec::new()).unwrap();
    assert_eq!(
        net.transitions[0].timing,
        Timing::Timed {
            rate: 1.0,
            servers: Servers::Infinite
        }
    );
}

#[test]
fn pnpro_round_trip_preserves_the_net() {
    let consts = vec![("N".to_string(), 2.0)];
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/benchmarks/gspn/flexible-manufacturing.PNPRO");
    let path = std::env::var_os("PETRINAV_SHARED")
        .map(|p| PathBuf::from(p).join("benchmarks/gspn/flexible-manufacturing.PNPRO"))
        .unwrap_or(path);
    let net = format::read_file(&path, &consts).unwrap();
    let text = format::write(&net, Format::Pnpro);
    let back = format::parse(&text, Format::Pnpro, "round-trip", &Vec::new()).unwrap();
    assert_eq!(net.places, back.places);
    assert_eq!(net.transitions, back.transitions);
    let toml = format::write(&net, Format::Toml);
    let back = format::parse(&toml, Format::Toml, "round-trip", &Vec::new()).unwrap();
    assert_eq!(net.transitions, back.transitions);
}

#[test]
fn missing_template_value_names_the_parameter() {
    let path = std::env::var_os("PETRINAV_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"))
        .join("benchmarks/gspn/readers-writers.pnpro");
    let err = format::read_file(&path, &Vec::new()).unwrap_err();
    assert!(err.message.contains("--const K="), "{err}");
    assert!(err.message.contains("line "), "{err}");
}

fn parse_err(text: &str, f: Format) -> FormatError {
    format::parse(text, f, "bad.net", &Vec::new()).unwrap_err()
}

#[test]
fn bad_pnpro_input_gets_a_located_message() {
    let e = parse_err("<project><gspn><nodes>", Format::Pnpro);
    assert!(e.to_string().starts_with("bad.net:"), "{e}");
    let e = parse_err(
        r#"<project><gspn><nodes><place name="p"/></nodes><edges>
<arc head="nope" tail="p" kind="INPUT"/></edges></gspn></project>"#,
        Format::Pnpro,
    );
    assert!(
        e.message.contains("line 2") && e.message.contains("nope"),
        "{e}"
    );
    let e = parse_err(
        r#"<project><gspn><nodes><transition name="t" type="EXP" delay="-1"/></nodes></gspn></project>"#,
        Format::Pnpro,
    );
    assert!(e.message.contains("rate must be finite and > 0"), "{e}");
}

#[test]
fn bad_toml_input_names_line_and_key() {
    let e = parse_err(
        "name = \"x\"\n[[place]]\nname = \"p\"\ninitail = 1\n",
        Format::Toml,
    );
    assert!(
        e.message.contains("line 4") && e.message.contains("initail"),
        "{e}"
    );
    let e = parse_err(
        "name = \"x\"\n[[place]]\nname = \"p\"\n[[transition]]\nname = \"t\"\nrate = 0.0\ninputs = [\"p\"]\n",
        Format::Toml,
    );
    assert!(
        e.message.contains("`t`") && e.message.contains("rate"),
        "{e}"
    );
    let e = parse_err(
        "name = \"x\"\n[[transition]]\nname = \"t\"\nrate = 1.0\ninputs = [\"ghost\"]\n",
        Format::Toml,
    );
    assert!(e.message.contains("ghost"), "{e}");
}
