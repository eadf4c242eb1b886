//! The native TOML format.
//!
//! ```toml
//! name = "error_recoverer"
//!
//! [[place]]
//! name = "P0"
//! initial = 1              # default 0
//! capacity = 4             # optional
//! description = "navigation is ready"
//!
//! [[transition]]
//! name = "t1"
//! kind = "timed"           # "timed" (default) or "immediate"
//! rate = 1000.0            # timed: the exponential rate
//! servers = "single"       # timed: "single" (default), "infinite", or an integer k
//! inputs = ["P0"]          # a list of places (repeat a place for multiplicity 2) ...
//! outputs = { P1 = 1 }     # ... or a table of place = multiplicity
//! inhibitors = []          # enabled only while the place has fewer tokens than the multiplicity
//! description = "start AutoMove"
//!
//! [[transition]]
//! name = "t12"
//! kind = "immediate"
//! weight = 1.0             # default 1
//! priority = 1             # default 1; higher fires first
//! inputs = ["P4"]
//! outputs = ["P1"]
//!
//! [[measure]]
//! name = "U_AutoMove"
//! expr = "P(P1 > 0)"       # see the expr module for the syntax
//! ```
//!
//! Unknown keys are errors, reported with the line and the key.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::FormatError;
use crate::model::{Arc, MeasureDecl, Net, Place, Servers, Timing, Transition};

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    description: Option<String>,
    #[serde(default, rename = "place")]
    places: Vec<PlaceT>,
    #[serde(default, rename = "transition")]
    transitions: Vec<TransitionT>,
    #[serde(default, rename = "measure", skip_serializing_if = "Vec::is_empty")]
    measures: Vec<MeasureT>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct PlaceT {
    name: String,
    #[serde(default)]
    initial: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    capacity: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    description: Option<String>,
}

#[derive(Debug, Deserialize, Serialize, PartialEq)]
#[serde(rename_all = "lowercase")]
enum Kind {
    Timed,
    Immediate,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(untagged)]
enum ServersT {
    Named(String),
    K(u32),
}

#[derive(Debug, Deserialize, Serialize, Default)]
#[serde(untagged)]
enum ArcsT {
    #[default]
    None,
    List(Vec<String>),
    Table(BTreeMap<String, u32>),
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct TransitionT {
    name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    kind: Option<Kind>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rate: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    servers: Option<ServersT>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    weight: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    priority: Option<u32>,
    #[serde(default, skip_serializing_if = "is_none_arcs")]
    inputs: ArcsT,
    #[serde(default, skip_serializing_if = "is_none_arcs")]
    outputs: ArcsT,
    #[serde(default, skip_serializing_if = "is_none_arcs")]
    inhibitors: ArcsT,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    description: Option<String>,
}

fn is_none_arcs(a: &ArcsT) -> bool {
    matches!(a, ArcsT::None)
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct MeasureT {
    name: String,
    expr: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    description: Option<String>,
}

/// Parses a net from native TOML text.
pub fn read(text: &str, path: &str) -> Result<Net, FormatError> {
    let file: File = toml::from_str(text).map_err(|e| FormatError::at(path, e.to_string()))?;
    let places: Vec<Place> = file
        .places
        .into_iter()
        .map(|p| Place {
            name: p.name,
            initial: p.initial,
            capacity: p.capacity,
            description: p.description,
        })
        .collect();
    let mut transitions = Vec::new();
    for t in file.transitions {
        let timing = timing(&t, path)?;
        transitions.push(Transition {
            inputs: arcs(t.inputs, &t.name, &places, path)?,
            outputs: arcs(t.outputs, &t.name, &places, path)?,
            inhibitors: arcs(t.inhibitors, &t.name, &places, path)?,
            name: t.name,
            timing,
            description: t.description,
        });
    }
    let net = Net {
        name: file.name,
        places,
        transitions,
        measures: file
            .measures
            .into_iter()
            .map(|m| MeasureDecl {
                name: m.name,
                expr: m.expr,
                description: m.description,
            })
            .collect(),
    };
    super::finish(net, path)
}

/// A transition's timing: timed (the default) with its rate and servers,
/// or immediate with its weight and priority, and none of the other
/// kind's keys.
fn timing(t: &TransitionT, path: &str) -> Result<Timing, FormatError> {
    let err = |msg: String| FormatError::at(path, msg);
    let kind = t.kind.as_ref().unwrap_or(&Kind::Timed);
    Ok(match kind {
        Kind::Timed => {
            if t.weight.is_some() || t.priority.is_some() {
                return Err(err(format!(
                    "transition `{}`: `weight` and `priority` belong to immediate transitions",
                    t.name
                )));
            }
            let rate = t.rate.ok_or_else(|| {
                err(format!(
                    "transition `{}`: a timed transition needs `rate`",
                    t.name
                ))
            })?;
            let servers = match &t.servers {
                None => Servers::Single,
                Some(ServersT::Named(s)) if s == "single" => Servers::Single,
                Some(ServersT::Named(s)) if s == "infinite" => Servers::Infinite,
                Some(ServersT::K(k)) => Servers::K(*k),
                Some(ServersT::Named(s)) => {
                    return Err(err(format!(
                        "transition `{}`: servers = \"{s}\": expected \"single\", \"infinite\" or an integer",
                        t.name
                    )))
                }
            };
            Timing::Timed { rate, servers }
        }
        Kind::Immediate => {
            if t.rate.is_some() || t.servers.is_some() {
                return Err(err(format!(
                    "transition `{}`: `rate` and `servers` belong to timed transitions",
                    t.name
                )));
            }
            Timing::Immediate {
                weight: t.weight.unwrap_or(1.0),
                priority: t.priority.unwrap_or(1),
            }
        }
    })
}

/// The arcs of transition `t`, from a list of places (a place repeated
/// adds to its multiplicity) or a table of place = multiplicity.
fn arcs(a: ArcsT, t: &str, places: &[Place], path: &str) -> Result<Vec<Arc>, FormatError> {
    let index = |name: &str| {
        places.iter().position(|p| p.name == name).ok_or_else(|| {
            FormatError::at(
                path,
                format!("transition `{t}`: arc refers to unknown place `{name}`"),
            )
        })
    };
    let mut out: Vec<Arc> = Vec::new();
    let mut add = |place: usize, m: u32| match out.iter_mut().find(|a| a.place == place) {
        Some(a) => a.multiplicity += m,
        None => out.push(Arc {
            place,
            multiplicity: m,
        }),
    };
    match a {
        ArcsT::None => {}
        ArcsT::List(l) => {
            for n in l {
                add(index(&n)?, 1);
            }
        }
        ArcsT::Table(m) => {
            for (n, k) in m {
                add(index(&n)?, k);
            }
        }
    }
    Ok(out)
}

/// Writes a net as native TOML.
pub fn write(net: &Net) -> String {
    let arcs = |a: &[Arc]| -> ArcsT {
        if a.is_empty() {
            ArcsT::None
        } else if a.iter().all(|a| a.multiplicity == 1) {
            ArcsT::List(a.iter().map(|a| net.places[a.place].name.clone()).collect())
        } else {
            ArcsT::Table(
                a.iter()
                    .map(|a| (net.places[a.place].name.clone(), a.multiplicity))
                    .collect(),
            )
        }
    };
    let file = File {
        name: net.name.clone(),
        description: None,
        places: net
            .places
            .iter()
            .map(|p| PlaceT {
                name: p.name.clone(),
                initial: p.initial,
                capacity: p.capacity,
                description: p.description.clone(),
            })
            .collect(),
        transitions: net
            .transitions
            .iter()
            .map(|t| {
                let (kind, rate, servers, weight, priority) = match t.timing {
                    Timing::Timed { rate, servers } => (
                        Kind::Timed,
                        Some(rate),
                        match servers {
                            Servers::Single => None,
                            Servers::Infinite => Some(ServersT::Named("infinite".into())),
                            Servers::K(k) => Some(ServersT::K(k)),
                        },
                        None,
                        None,
                    ),
                    Timing::Immediate { weight, priority } => {
                        (Kind::Immediate, None, None, Some(weight), Some(priority))
                    }
                };
                TransitionT {
                    name: t.name.clone(),
                    kind: Some(kind),
                    rate,
                    servers,
                    weight,
                    priority,
                    inputs: arcs(&t.inputs),
                    outputs: arcs(&t.outputs),
                    inhibitors: arcs(&t.inhibitors),
                    description: t.description.clone(),
                }
            })
            .collect(),
        measures: net
            .measures
            .iter()
            .map(|m| MeasureT {
                name: m.name.clone(),
                expr: m.expr.clone(),
                description: m.description.clone(),
            })
            .collect(),
    };
    toml::to_string(&file).unwrap_or_else(|e| format!("# could not serialize: {e}\n"))
}
