//! GreatSPN PNPRO project files, as written by the GreatSPN editor and by
//! Storm's `export_gspn_pnpro_file`.
//!
//! - `type="EXP"` is timed and `delay` holds the rate. With no `nservers`
//!   attribute the transition is infinite-server; `nservers="1"` is single
//!   server, an integer k is k-server, `Infinite` is infinite-server.
//! - `type="IMM"` is immediate, with `priority` and `weight` (both default 1).
//! - Arcs have `kind` (older files: `type`) INPUT, OUTPUT or INHIBITOR, and
//!   `mult` (default 1). `mult-k` is layout, not multiplicity.
//! - `<template>` is a parameter given on the command line; `<constant>`
//!   carries a value. Markings, delays, weights and multiplicities may be names
//!   or arithmetic on them (`N`, `2*N`, `lambda/3`).
//! - Only the first `<gspn>` of a project is read.

use std::collections::HashMap;

use super::xml::{self, Element};
use super::{Constants, FormatError};
use crate::expr::eval_const;
use crate::model::{Arc, ArcKind, Net, Place, Servers, Timing, Transition};

/// Parses a PNPRO document.
pub fn read(text: &str, path: &str, consts: &Constants) -> Result<Net, FormatError> {
    let doc = xml::parse(text, path)?;
    let gspn = doc
        .find("gspn")
        .ok_or_else(|| FormatError::at(path, "no <gspn> element: not a GreatSPN project"))?;
    let nodes = gspn.child("nodes").ok_or_else(|| {
        FormatError::at(path, format!("line {}: <gspn> has no <nodes>", gspn.line))
    })?;
    let err = |el: &Element, msg: String| FormatError::at(path, format!("line {}: {msg}", el.line));

    // Constants may refer to each other and to templates; resolve in passes.
    let given: HashMap<&str, f64> = consts.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    // A value given for a name the net does not have is a typo, not a no-op.
    for (name, _) in consts {
        let known = nodes.children.iter().any(|el| {
            matches!(el.name.as_str(), "template" | "constant") && el.attr("name") == Some(name)
        });
        if !known {
            return Err(FormatError::at(
                path,
                format!("--const {name}: the net has no template or constant `{name}`"),
            ));
        }
    }
    let mut values: HashMap<String, f64> = HashMap::new();
    let mut pending: Vec<&Element> = Vec::new();
    for el in &nodes.children {
        let Some(name) = el.attr("name") else {
            continue;
        };
        match el.name.as_str() {
            "template" => {
                let v = given.get(name).copied().ok_or_else(|| {
                    err(
                        el,
                        format!(
                            "template parameter `{name}` needs a value: pass --const {name}=VALUE"
                        ),
                    )
                })?;
                values.insert(name.to_string(), v);
            }
            "constant" => {
                if let Some(v) = given.get(name) {
                    values.insert(name.to_string(), *v);
                } else {
                    pending.push(el);
                }
            }
            _ => {}
        }
    }
    while !pending.is_empty() {
        let before = pending.len();
        let mut still = Vec::new();
        for el in pending {
            let name = el.attr("name").unwrap_or_default();
            let raw = el
                .attr("value")
                .ok_or_else(|| err(el, format!("constant `{name}` has no value attribute")))?;
            match eval_const(
                raw,
                &|n| values.get(n).copied(),
                " (not a constant or template)",
            ) {
                Ok(v) => {
                    values.insert(name.to_string(), v);
                }
                Err(e) => still.push((el, e)),
            }
        }
        if still.len() == before {
            let (el, e) = &still[0];
            return Err(err(
                el,
                format!("constant `{}`: {e}", el.attr("name").unwrap_or_default()),
            ));
        }
        pending = still.into_iter().map(|(el, _)| el).collect();
    }
    let eval = |el: &Element, what: &str, raw: &str| -> Result<f64, FormatError> {
        eval_const(
            raw,
            &|n| values.get(n).copied(),
            " (not a constant or template)",
        )
        .map_err(|e| err(el, format!("{what}: {e}")))
    };
    let count = |el: &Element, what: &str, raw: &str| -> Result<u32, FormatError> {
        let v = eval(el, what, raw)?;
        if v < 0.0 || v.fract() != 0.0 || v > f64::from(u32::MAX) {
            return Err(err(
                el,
                format!("{what} must be a non-negative integer, got {v}"),
            ));
        }
        Ok(v as u32)
    };

    let mut places = Vec::new();
    let mut transitions = Vec::new();
    for el in &nodes.children {
        match el.name.as_str() {
            "place" => {
                let name = el.required("name", path)?;
                let initial = match el.attr("marking") {
                    Some(m) => count(el, &format!("place `{name}`: marking"), m)?,
                    None => 0,
                };
                places.push(Place {
                    name: name.to_string(),
                    initial,
                    capacity: None,
                    description: None,
                });
            }
            "transition" => {
                let name = el.required("name", path)?;
                let what = |k: &str| format!("transition `{name}`: {k}");
                let timing = match el.attr("type").unwrap_or("EXP") {
                    "EXP" => {
                        let delay = el.attr("delay").ok_or_else(|| {
                            err(el, what("an EXP transition needs `delay` (its rate)"))
                        })?;
                        let rate = eval(el, &what("delay"), delay)?;
                        let servers = match el.attr("nservers") {
                            None => Servers::Infinite,
                            Some(s) if s.eq_ignore_ascii_case("infinite") => Servers::Infinite,
                            Some(s) => match count(el, &what("nservers"), s)? {
                                1 => Servers::Single,
                                k => Servers::K(k),
                            },
                        };
                        Timing::Timed { rate, servers }
                    }
                    "IMM" => Timing::Immediate {
                        weight: match el.attr("weight") {
                            Some(w) => eval(el, &what("weight"), w)?,
                            None => 1.0,
                        },
                        priority: match el.attr("priority") {
                            Some(p) => count(el, &what("priority"), p)?,
                            None => 1,
                        },
                    },
                    other => {
                        return Err(err(
                            el,
                            what(&format!(
                                "type `{other}` is not supported; expected EXP or IMM"
                            )),
                        ))
                    }
                };
                transitions.push(Transition {
                    name: name.to_string(),
                    timing,
                    inputs: Vec::new(),
                    outputs: Vec::new(),
                    inhibitors: Vec::new(),
                    description: None,
                });
            }
            _ => {}
        }
    }
    if let Some(edges) = gspn.child("edges") {
        for el in edges.children_named("arc") {
            let head = el.required("head", path)?;
            let tail = el.required("tail", path)?;
            let kind = el
                .attr("kind")
                .or_else(|| el.attr("type"))
                .unwrap_or("INPUT");
            let (place, trans) = match kind {
                "OUTPUT" => (head, tail),
                "INPUT" | "INHIBITOR" => (tail, head),
                other => {
                    return Err(err(
                        el,
                        format!("arc kind `{other}`: expected INPUT, OUTPUT or INHIBITOR"),
                    ))
                }
            };
            let p = places
                .iter()
                .position(|x: &Place| x.name == place)
                .ok_or_else(|| err(el, format!("arc {tail} -> {head}: unknown place `{place}`")))?;
            let t = transitions
                .iter()
                .position(|x: &Transition| x.name == trans)
                .ok_or_else(|| {
                    err(
                        el,
                        format!("arc {tail} -> {head}: unknown transition `{trans}`"),
                    )
                })?;
            let multiplicity = match el.attr("mult") {
                Some(m) => count(el, &format!("arc {tail} -> {head}: mult"), m)?,
                None => 1,
            };
            let arc = Arc {
                place: p,
                multiplicity,
            };
            let list = match kind {
                "OUTPUT" => &mut transitions[t].outputs,
                "INPUT" => &mut transitions[t].inputs,
                _ => &mut transitions[t].inhibitors,
            };
            list.push(arc);
        }
    }
    super::finish(
        Net {
            name: gspn.attr("name").unwrap_or("net").to_string(),
            places,
            transitions,
            measures: Vec::new(),
        },
        path,
    )
}

/// Writes a PNPRO project, laid out on a simple grid.
pub fn write(net: &Net) -> String {
    use std::fmt::Write;
    let e = xml::escape;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"no\"?>"
    );
    let _ = writeln!(s, "<!-- written by petrinav -->");
    let _ = writeln!(s, "<project name=\"{}\" version=\"121\">", e(&net.name));
    let _ = writeln!(s, "  <gspn name=\"{}\">", e(&net.name));
    let _ = writeln!(s, "    <nodes>");
    for (i, p) in net.places.iter().enumerate() {
        let _ = writeln!(
            s,
            "      <place marking=\"{}\" name=\"{}\" x=\"{}\" y=\"2\"/>",
            p.initial,
            e(&p.name),
            4 * i + 2
        );
    }
    for (i, t) in net.transitions.iter().enumerate() {
        let (x, y) = (4 * i + 2, 8);
        match t.timing {
            Timing::Timed { rate, servers } => {
                let ns = match servers {
                    Servers::Single => " nservers=\"1\"".to_string(),
                    Servers::K(k) => format!(" nservers=\"{k}\""),
                    Servers::Infinite => String::new(),
                };
                let _ = writeln!(
                    s,
                    "      <transition delay=\"{rate:?}\" name=\"{}\"{ns} type=\"EXP\" x=\"{x}\" y=\"{y}\"/>",
                    e(&t.name)
                );
            }
            Timing::Immediate { weight, priority } => {
                let _ = writeln!(
                    s,
                    "      <transition name=\"{}\" priority=\"{priority}\" type=\"IMM\" weight=\"{weight:?}\" x=\"{x}\" y=\"{y}\"/>",
                    e(&t.name)
                );
            }
        }
    }
    let _ = writeln!(s, "    </nodes>");
    let _ = writeln!(s, "    <edges>");
    for t in &net.transitions {
        for (kind, a) in t.arcs() {
            let place = e(&net.places[a.place].name);
            let name = e(&t.name);
            let (head, tail, kind) = match kind {
                ArcKind::Input => (name, place, "INPUT"),
                ArcKind::Output => (place, name, "OUTPUT"),
                ArcKind::Inhibitor => (name, place, "INHIBITOR"),
            };
            let _ = writeln!(
                s,
                "      <arc head=\"{head}\" kind=\"{kind}\" mult=\"{}\" tail=\"{tail}\"/>",
                a.multiplicity
            );
        }
    }
    let _ = writeln!(s, "    </edges>");
    let _ = writeln!(s, "  </gspn>");
    let _ = writeln!(s, "</project>");
    s
}
