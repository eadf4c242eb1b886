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
    let scope = Scope {
        path,
        values: constants(nodes, path, consts)?,
    };
    let mut places = Vec::new();
    let mut transitions = Vec::new();
    for el in &nodes.children {
        match el.name.as_str() {
            "place" => places.push(place(el, &scope)?),
            "transition" => transitions.push(transition(el, &scope)?),
            _ => {}
        }
    }
    if let Some(edges) = gspn.child("edges") {
        for el in edges.children_named("arc") {
            arc(el, &scope, &places, &mut transitions)?;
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

/// An error at `el`'s line of `path`.
fn err(path: &str, el: &Element, msg: String) -> FormatError {
    FormatError::at(path, format!("line {}: {msg}", el.line))
}

/// The value of every template and constant of `nodes`: templates from
/// `consts`, constants from `consts` or from their `value`, which may
/// refer to other constants and templates, so they are resolved in
/// passes until none is left or a pass resolves none.
fn constants(
    nodes: &Element,
    path: &str,
    consts: &Constants,
) -> Result<HashMap<String, f64>, FormatError> {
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
                        path,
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
        pending = resolve_pass(pending, path, &mut values)?;
    }
    Ok(values)
}

/// One pass over the `pending` constants: each whose value evaluates on
/// `values` joins them; the others are returned. An error if none did.
fn resolve_pass<'a>(
    pending: Vec<&'a Element>,
    path: &str,
    values: &mut HashMap<String, f64>,
) -> Result<Vec<&'a Element>, FormatError> {
    let before = pending.len();
    let mut still = Vec::new();
    for el in pending {
        let name = el.attr("name").unwrap_or_default();
        let raw = el.attr("value").ok_or_else(|| {
            err(
                path,
                el,
                format!("constant `{name}` has no value attribute"),
            )
        })?;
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
            path,
            el,
            format!("constant `{}`: {e}", el.attr("name").unwrap_or_default()),
        ));
    }
    Ok(still.into_iter().map(|(el, _)| el).collect())
}

/// Where a PNPRO file's expressions are evaluated: on its constants and
/// templates, with errors at an element's line of `path`.
struct Scope<'a> {
    path: &'a str,
    values: HashMap<String, f64>,
}

impl Scope<'_> {
    fn err(&self, el: &Element, msg: String) -> FormatError {
        err(self.path, el, msg)
    }

    /// The value of `raw`, `what` naming it for an error.
    fn eval(&self, el: &Element, what: &str, raw: &str) -> Result<f64, FormatError> {
        eval_const(
            raw,
            &|n| self.values.get(n).copied(),
            " (not a constant or template)",
        )
        .map_err(|e| self.err(el, format!("{what}: {e}")))
    }

    /// [`Self::eval`], which must give a count: a whole number in `u32`.
    fn count(&self, el: &Element, what: &str, raw: &str) -> Result<u32, FormatError> {
        let v = self.eval(el, what, raw)?;
        if v < 0.0 || v.fract() != 0.0 || v > f64::from(u32::MAX) {
            return Err(self.err(
                el,
                format!("{what} must be a non-negative integer, got {v}"),
            ));
        }
        Ok(v as u32)
    }
}

/// A `<place>` and its initial marking.
fn place(el: &Element, scope: &Scope<'_>) -> Result<Place, FormatError> {
    let name = el.required("name", scope.path)?;
    let initial = match el.attr("marking") {
        Some(m) => scope.count(el, &format!("place `{name}`: marking"), m)?,
        None => 0,
    };
    Ok(Place {
        name: name.to_string(),
        initial,
        capacity: None,
        description: None,
    })
}

/// A `<transition>`, without arcs: EXP with its rate and servers, or IMM
/// with its weight and priority.
fn transition(el: &Element, scope: &Scope<'_>) -> Result<Transition, FormatError> {
    let name = el.required("name", scope.path)?;
    let what = |k: &str| format!("transition `{name}`: {k}");
    let timing = match el.attr("type").unwrap_or("EXP") {
        "EXP" => {
            let delay = el
                .attr("delay")
                .ok_or_else(|| scope.err(el, what("an EXP transition needs `delay` (its rate)")))?;
            let rate = scope.eval(el, &what("delay"), delay)?;
            let servers = match el.attr("nservers") {
                None => Servers::Infinite,
                Some(s) if s.eq_ignore_ascii_case("infinite") => Servers::Infinite,
                Some(s) => match scope.count(el, &what("nservers"), s)? {
                    1 => Servers::Single,
                    k => Servers::K(k),
                },
            };
            Timing::Timed { rate, servers }
        }
        "IMM" => Timing::Immediate {
            weight: match el.attr("weight") {
                Some(w) => scope.eval(el, &what("weight"), w)?,
                None => 1.0,
            },
            priority: match el.attr("priority") {
                Some(p) => scope.count(el, &what("priority"), p)?,
                None => 1,
            },
        },
        other => {
            return Err(scope.err(
                el,
                what(&format!(
                    "type `{other}` is not supported; expected EXP or IMM"
                )),
            ))
        }
    };
    Ok(Transition {
        name: name.to_string(),
        timing,
        inputs: Vec::new(),
        outputs: Vec::new(),
        inhibitors: Vec::new(),
        description: None,
    })
}

/// An `<arc>`, added to the transition it joins as an input, output or
/// inhibitor.
fn arc(
    el: &Element,
    scope: &Scope<'_>,
    places: &[Place],
    transitions: &mut [Transition],
) -> Result<(), FormatError> {
    let head = el.required("head", scope.path)?;
    let tail = el.required("tail", scope.path)?;
    let kind = el
        .attr("kind")
        .or_else(|| el.attr("type"))
        .unwrap_or("INPUT");
    let (place, trans) = match kind {
        "OUTPUT" => (head, tail),
        "INPUT" | "INHIBITOR" => (tail, head),
        other => {
            return Err(scope.err(
                el,
                format!("arc kind `{other}`: expected INPUT, OUTPUT or INHIBITOR"),
            ))
        }
    };
    let p = places
        .iter()
        .position(|x: &Place| x.name == place)
        .ok_or_else(|| scope.err(el, format!("arc {tail} -> {head}: unknown place `{place}`")))?;
    let t = transitions
        .iter()
        .position(|x: &Transition| x.name == trans)
        .ok_or_else(|| {
            scope.err(
                el,
                format!("arc {tail} -> {head}: unknown transition `{trans}`"),
            )
        })?;
    let multiplicity = match el.attr("mult") {
        Some(m) => scope.count(el, &format!("arc {tail} -> {head}: mult"), m)?,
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
    Ok(())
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
