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

#[test]
fn reads_pnml_written_by_storm() {
    let net = format::read_file(&data("storm_export.pnml"), &Vec::new()).unwrap();
    let pnpro = format::read_file(&data("storm_export.pnpro"), &Vec::new()).unwrap();
    assert_eq!(net.initial_marking(), vec![2, 0, 1, 0]);
    // Storm writes `inhibition`, PIPE `inhibitor`.
    assert_eq!(
        arcs(&net, "arrive"),
        (s(&[]), s(&[("buf", 1)]), s(&[("buf", 4)]))
    );
    for t in ["start", "serve", "skip", "flush"] {
        assert_eq!(arcs(&net, t), arcs(&pnpro, t), "{t}");
    }
    // Storm's PNML keeps the weight in <rate> but drops priorities.
    let start = &net.transitions[net.transition_index("start").unwrap()];
    assert_eq!(
        start.timing,
        Timing::Immediate {
            weight: 3.0,
            priority: 1
        }
    );
}

#[test]
fn pnml_round_trip_keeps_priorities_and_inhibitors_in_both_dialects() {
    let net = format::read_file(&data("storm_export.pnpro"), &Vec::new()).unwrap();
    for (dialect, spelling) in [
        (Format::Pnml, "\"inhibitor\""),
        (Format::PnmlStorm, "\"inhibition\""),
    ] {
        let text = format::write(&net, dialect);
        assert!(text.contains(spelling), "{dialect:?}");
        let back = format::parse(&text, Format::Pnml, "round-trip", &Vec::new()).unwrap();
        assert_eq!(net.places, back.places);
        assert_eq!(net.transitions, back.transitions);
    }
}

#[test]
fn pipe_pnml_with_text_labels_and_inhibitor_spelling_reads() {
    let text = r#"<pnml><net id="n"><page id="pg">
      <place id="p"><initialMarking><text>3</text></initialMarking></place>
      <transition id="t"><rate><value>2.5</value></rate><timed><value>true</value></timed>
        <infiniteServer><value>true</value></infiniteServer></transition>
      <transition id="i"><rate><value>4</value></rate><timed><value>false</value></timed>
        <priority><value>3</value></priority></transition>
      <arc id="a" source="p" target="t"><inscription><text>2</text></inscription></arc>
      <arc id="b" source="p" target="i"><type value="inhibitor"/></arc>
    </page></net></pnml>"#;
    let net = format::parse(text, Format::Pnml, "pipe.pnml", &Vec::new()).unwrap();
    assert_eq!(net.initial_marking(), vec![3]);
    assert_eq!(
        net.transitions[0].timing,
        Timing::Timed {
            rate: 2.5,
            servers: Servers::Infinite
        }
    );
    assert_eq!(
        net.transitions[1].timing,
        Timing::Immediate {
            weight: 4.0,
            priority: 3
        }
    );
    assert_eq!(arcs(&net, "t").0, s(&[("p", 2)]));
    assert_eq!(arcs(&net, "i").2, s(&[("p", 1)]));
}

#[test]
fn dot_marks_vanishing_markings_differently() {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/nets/error_recoverer.toml");
    let net = format::read_file(&path, &Vec::new()).unwrap();
    let rg = gspn::reach::explore(&net, Default::default()).unwrap();
    let dot = format::dot::reachability_graph(&net, &rg);
    assert_eq!(dot.matches("style=dashed, color=grey40").count(), 2);
    assert_eq!(dot.matches("shape=ellipse").count(), 6);
    let drawn = format::write(&net, Format::Dot);
    assert!(drawn.starts_with("digraph") && drawn.contains("fillcolor=black"));
}

/// A PIPE PNML net of one place and one transition, with `marking`,
/// `inscription` and `priority` spliced in.
fn pnml(marking: &str, inscription: &str, priority: &str) -> String {
    format!(
        r#"<pnml><net id="n">
<place id="p"><initialMarking><value>Default,{marking}</value></initialMarking></place>
<transition id="t"><timed><value>false</value></timed><priority><value>{priority}</value></priority></transition>
<arc id="a" source="p" target="t"><inscription><value>Default,{inscription}</value></inscription></arc>
</net></pnml>"#
    )
}

#[test]
fn pnml_values_past_32_bits_are_errors_not_clamped() {
    for (m, i, p) in [
        ("9223372036854775808", "1", "1"),
        ("1", "9223372036854775808", "1"),
        ("1", "1", "1e30"),
        ("1", "1", "NaN"),
        ("4294967296", "1", "1"),
        ("1", "1e19", "1"),
    ] {
        let e = parse_err(&pnml(m, i, p), Format::Pnml);
        assert!(e.message.contains("line "), "{m} {i} {p}: {e}");
    }
    assert!(format::parse(&pnml("3", "2", "4"), Format::Pnml, "ok", &Vec::new()).is_ok());
}

#[test]
fn markings_past_the_engines_2_to_the_31_limit_are_refused_by_every_reader_naming_the_place() {
    let big = "2147483648";
    let toml = format!("name = \"n\"\n[[place]]\nname = \"p\"\ninitial = {big}\n");
    let pnpro = format!(
        r#"<project><gspn><nodes><place name="p" marking="{big}"/></nodes></gspn></project>"#
    );
    for (text, f) in [
        (toml, Format::Toml),
        (pnpro, Format::Pnpro),
        (pnml(big, "1", "1"), Format::Pnml),
    ] {
        let e = parse_err(&text, f);
        assert!(
            e.message.contains("`p`") && e.message.contains("2^31"),
            "{f:?}: {e}"
        );
    }
}

#[test]
fn an_endless_or_huge_input_file_is_refused_after_the_size_limit() {
    if std::path::Path::new("/dev/zero").exists() {
        // /dev/zero has no extension: give it one through a symlink.
        let dir = std::env::temp_dir().join(format!("gspn-zero-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("zero.pnml");
        let _ = std::fs::remove_file(&link);
        #[cfg(unix)]
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let t0 = std::time::Instant::now();
        let e = format::read_file(&link, &Vec::new()).unwrap_err();
        assert!(e.message.contains("larger than 64 MiB"), "{e}");
        assert!(t0.elapsed().as_secs() < 10);
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn a_constant_the_net_does_not_have_is_an_error_naming_it() {
    let toml = "name = \"n\"\n[[place]]\nname = \"p\"\n";
    let pnpro = r#"<project><gspn><nodes><template name="N" type="INTEGER"/><place name="p" marking="N"/></nodes></gspn></project>"#;
    let consts = vec![("NOPE".to_string(), 1.0)];
    for (text, f) in [
        (toml, Format::Toml),
        (pnpro, Format::Pnpro),
        (&pnml("1", "1", "1")[..], Format::Pnml),
    ] {
        let e = format::parse(text, f, "n", &consts).unwrap_err();
        assert!(e.message.contains("--const NOPE"), "{f:?}: {e}");
    }
    let ok = vec![("N".to_string(), 3.0)];
    assert_eq!(
        format::parse(pnpro, Format::Pnpro, "n", &ok)
            .unwrap()
            .initial_marking(),
        vec![3]
    );
}
