//! PIPE-style PNML, as written by PIPE2 and by Storm's `export_gspn_pnml_file`.
//!
//! - Places: `<initialMarking><value>Default,1</value>` (PIPE, Storm) or
//!   `<text>1</text>` (standard PNML); `<capacity><value>` when above 0.
//! - Transitions: `<rate><value>` is the rate of a timed transition and the
//!   weight of an immediate one; `<timed><value>true|false`;
//!   `<priority><value>` as `2` or `Default,2` (Storm omits it on export
//!   but needs the prefix on import; default 1); `<infiniteServer>`.
//! - Arcs: `source`/`target` ids, `<inscription><value>Default,k` or
//!   `<text>k</text>`, and `<type value="normal|inhibitor|inhibition"/>`
//!   (PIPE writes `inhibitor`, Storm `inhibition`).
//! - Ids name elements; a `<name><value>` or `<name><text>` label is used
//!   only where an id is missing.

use super::xml::{self, Element};
use super::FormatError;
use crate::model::{Arc, ArcKind, Net, Place, Servers, Timing, Transition};

fn value_of(el: &Element) -> Option<String> {
    el.child("value")
        .or_else(|| el.child("text"))
        .map(|v| v.text.trim().to_string())
}

/// `Default,3` → `3`; `3` → `3`.
fn strip_token_class(s: &str) -> &str {
    s.rsplit(',').next().unwrap_or(s).trim()
}

/// Parses a PNML document.
pub fn read(text: &str, path: &str) -> Result<Net, FormatError> {
    let doc = xml::parse(text, path)?;
    let net_el = doc
        .find("net")
        .ok_or_else(|| FormatError::at(path, "no <net> element: not a PNML file"))?;
    // Elements may sit directly in <net> or inside <page>.
    let mut items: Vec<&Element> = Vec::new();
    for c in &net_el.children {
        if c.name == "page" {
            items.extend(c.children.iter());
        } else {
            items.push(c);
        }
    }
    let mut places = Vec::new();
    let mut transitions = Vec::new();
    for el in items.iter().filter(|e| e.name == "place") {
        places.push(place(el, path)?);
    }
    for el in items.iter().filter(|e| e.name == "transition") {
        transitions.push(transition(el, path)?);
    }
    for el in items.iter().filter(|e| e.name == "arc") {
        arc(el, path, &places, &mut transitions)?;
    }
    super::finish(
        Net {
            name: net_el.attr("id").unwrap_or("net").to_string(),
            places,
            transitions,
            measures: Vec::new(),
        },
        path,
    )
}

/// An error at `el`'s line of `path`.
fn err(path: &str, el: &Element, msg: String) -> FormatError {
    FormatError::at(path, format!("line {}: {msg}", el.line))
}

/// The name of a place or transition: its id, or its `<name>` label.
fn id(el: &Element, path: &str) -> Result<String, FormatError> {
    el.attr("id")
        .map(str::to_string)
        .or_else(|| el.child("name").and_then(value_of))
        .ok_or_else(|| err(path, el, format!("<{}> without an id", el.name)))
}

/// An unsigned integer, as `3` or `Default,3`. Integers too large for 32
/// bits are errors, as in TOML and PNPRO, never clamped.
fn uint(path: &str, el: &Element, what: &str, raw: &str) -> Result<u32, FormatError> {
    let s = strip_token_class(raw);
    s.parse::<u32>()
        .or_else(|_| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.fract() == 0.0 && *v >= 0.0 && *v <= f64::from(u32::MAX))
                .map(|v| v as u32)
                .ok_or(())
        })
        .map_err(|_| {
            err(
                path,
                el,
                format!("{what}: expected a non-negative integer below 2^32, got `{raw}`"),
            )
        })
}

/// A `<place>`: its initial marking, and its capacity when above 0.
fn place(el: &Element, path: &str) -> Result<Place, FormatError> {
    let name = id(el, path)?;
    let initial = match el.child("initialMarking").and_then(value_of) {
        Some(v) if !v.is_empty() => uint(path, el, &format!("place `{name}`: initialMarking"), &v)?,
        _ => 0,
    };
    let capacity = match el.child("capacity").and_then(value_of) {
        Some(v) if !v.is_empty() => {
            Some(uint(path, el, &format!("place `{name}`: capacity"), &v)?).filter(|c| *c > 0)
        }
        _ => None,
    };
    Ok(Place {
        name,
        initial,
        capacity,
        description: None,
    })
}

/// A `<transition>`, without arcs: timed with its rate, or immediate with
/// the rate as its weight, and its priority.
fn transition(el: &Element, path: &str) -> Result<Transition, FormatError> {
    let name = id(el, path)?;
    let num = |what: &str| -> Result<Option<f64>, FormatError> {
        match el.child(what).and_then(value_of) {
            Some(v) if !v.is_empty() => {
                strip_token_class(&v).parse::<f64>().map(Some).map_err(|_| {
                    err(
                        path,
                        el,
                        format!("transition `{name}`: <{what}> `{v}` is not a number"),
                    )
                })
            }
            _ => Ok(None),
        }
    };
    let timed = el
        .child("timed")
        .and_then(value_of)
        .is_none_or(|v| v.eq_ignore_ascii_case("true"));
    let rate = num("rate")?.unwrap_or(1.0);
    let timing = if timed {
        let infinite = el
            .child("infiniteServer")
            .and_then(value_of)
            .is_some_and(|v| v.eq_ignore_ascii_case("true"));
        Timing::Timed {
            rate,
            servers: if infinite {
                Servers::Infinite
            } else {
                Servers::Single
            },
        }
    } else {
        let priority = num("priority")?.unwrap_or(1.0);
        if !(priority >= 0.0 && priority.fract() == 0.0 && priority <= f64::from(u32::MAX)) {
            return Err(err(
                path,
                el,
                format!("transition `{name}`: priority must be a non-negative integer below 2^32, got {priority}"),
            ));
        }
        Timing::Immediate {
            weight: rate,
            priority: priority as u32,
        }
    };
    Ok(Transition {
        name,
        timing,
        inputs: Vec::new(),
        outputs: Vec::new(),
        inhibitors: Vec::new(),
        description: None,
    })
}

/// An `<arc>`, added to the transition it joins: an input or inhibitor
/// from a place, or an output to one.
fn arc(
    el: &Element,
    path: &str,
    places: &[Place],
    transitions: &mut [Transition],
) -> Result<(), FormatError> {
    let src = el.required("source", path)?;
    let dst = el.required("target", path)?;
    let kind = el
        .child("type")
        .and_then(|t| t.attr("value").map(str::to_string).or_else(|| value_of(t)))
        .unwrap_or_else(|| "normal".into());
    let multiplicity = match el.child("inscription").and_then(value_of) {
        Some(v) if !v.is_empty() => {
            uint(path, el, &format!("arc {src} -> {dst}: inscription"), &v)?
        }
        _ => 1,
    };
    let pi = |n: &str| places.iter().position(|p: &Place| p.name == n);
    let ti = |n: &str| transitions.iter().position(|t: &Transition| t.name == n);
    let inhibitor = matches!(kind.as_str(), "inhibitor" | "inhibition");
    if !inhibitor && kind != "normal" {
        return Err(err(
            path,
            el,
            format!("arc {src} -> {dst}: type `{kind}`: expected normal or inhibitor"),
        ));
    }
    match (pi(src), ti(dst), ti(src), pi(dst)) {
        (Some(p), Some(t), _, _) => {
            let arc = Arc { place: p, multiplicity };
            if inhibitor {
                transitions[t].inhibitors.push(arc);
            } else {
                transitions[t].inputs.push(arc);
            }
        }
        (_, _, Some(t), Some(p)) if !inhibitor => {
            transitions[t].outputs.push(Arc { place: p, multiplicity })
        }
        _ => {
            return Err(err(
                path,
                el,
                format!("arc {src} -> {dst}: must join a place and a transition that exist (inhibitors go place -> transition)"),
            ))
        }
    }
    Ok(())
}

/// Which tool's PNML spellings to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    /// PIPE2: `inhibitor` arcs, plain priorities.
    Pipe,
    /// Storm: `inhibition` arcs, priorities as `Default,k` (its reader rejects
    /// the PIPE spellings).
    Storm,
}

/// Writes PNML in the given dialect. k-server semantics have no PNML
/// spelling and are written as single-server.
pub fn write(net: &Net, dialect: Dialect) -> String {
    let (inhibitor, prio) = match dialect {
        Dialect::Pipe => ("inhibitor", ""),
        Dialect::Storm => ("inhibition", "Default,"),
    };
    use std::fmt::Write;
    let e = xml::escape;
    let v = |s: &mut String, tag: &str, val: &str| {
        let _ = writeln!(s, "      <{tag}><value>{val}</value></{tag}>");
    };
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(s, "<pnml>");
    let _ = writeln!(s, "  <net id=\"{}\" type=\"P/T net\">", e(&net.name));
    for p in &net.places {
        let _ = writeln!(s, "    <place id=\"{}\">", e(&p.name));
        v(&mut s, "name", &e(&p.name));
        v(&mut s, "initialMarking", &format!("Default,{}", p.initial));
        // Storm's PNML reader fails on a capacity written as a plain "0", so
        // unbounded places carry no <capacity> at all.
        if let Some(c) = p.capacity {
            v(&mut s, "capacity", &c.to_string());
        }
        let _ = writeln!(s, "    </place>");
    }
    for t in &net.transitions {
        let _ = writeln!(s, "    <transition id=\"{}\">", e(&t.name));
        v(&mut s, "name", &e(&t.name));
        match t.timing {
            Timing::Timed { rate, servers } => {
                v(&mut s, "rate", &format!("{rate:?}"));
                v(&mut s, "timed", "true");
                v(
                    &mut s,
                    "infiniteServer",
                    if servers == Servers::Infinite {
                        "true"
                    } else {
                        "false"
                    },
                );
                v(&mut s, "priority", &format!("{prio}0"));
            }
            Timing::Immediate { weight, priority } => {
                v(&mut s, "rate", &format!("{weight:?}"));
                v(&mut s, "timed", "false");
                v(&mut s, "infiniteServer", "false");
                v(&mut s, "priority", &format!("{prio}{priority}"));
            }
        }
        let _ = writeln!(s, "    </transition>");
    }
    let mut k = 0;
    let mut arc = |s: &mut String, src: &str, dst: &str, m: u32, kind: &str| {
        let _ = writeln!(
            s,
            "    <arc id=\"a{k}\" source=\"{}\" target=\"{}\">",
            e(src),
            e(dst)
        );
        let _ = writeln!(
            s,
            "      <inscription><value>Default,{m}</value></inscription>"
        );
        let _ = writeln!(s, "      <type value=\"{kind}\"/>");
        let _ = writeln!(s, "    </arc>");
        k += 1;
    };
    for t in &net.transitions {
        for (kind, a) in t.arcs() {
            let place = &net.places[a.place].name;
            let (src, dst, kind) = match kind {
                ArcKind::Input => (place, &t.name, "normal"),
                ArcKind::Output => (&t.name, place, "normal"),
                ArcKind::Inhibitor => (place, &t.name, inhibitor),
            };
            arc(&mut s, src, dst, a.multiplicity, kind);
        }
    }
    let _ = writeln!(s, "  </net>");
    let _ = writeln!(s, "</pnml>");
    s
}
