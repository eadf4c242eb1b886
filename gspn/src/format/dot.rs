//! Graphviz DOT output: the net itself, and its reachability graph.
//!
//! In the net, places are circles, timed transitions white boxes, immediate
//! transitions thin black bars, inhibitor arcs end in a circle. In the
//! reachability graph, tangible markings are ellipses and vanishing markings
//! dashed grey boxes.

use std::fmt::Write;

use crate::model::{Net, Timing};
use crate::reach::{format_marking, ReachabilityGraph};

/// Quotes a DOT id or label; `\n` inside stays a DOT line break.
fn q(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "\\\""))
}

/// The net as a DOT digraph.
pub fn net(net: &Net) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "digraph {} {{\n  rankdir=LR;", q(&net.name));
    for p in &net.places {
        let label = if p.initial > 0 {
            format!("{}\\n{}", p.name, p.initial)
        } else {
            p.name.clone()
        };
        let _ = writeln!(
            s,
            "  {} [shape=circle, label={}];",
            q(&format!("p:{}", p.name)),
            q(&label)
        );
    }
    for t in &net.transitions {
        let id = q(&format!("t:{}", t.name));
        match t.timing {
            Timing::Timed { rate, .. } => {
                let _ = writeln!(
                    s,
                    "  {id} [shape=box, label={}];",
                    q(&format!("{}\\n{rate}", t.name))
                );
            }
            Timing::Immediate { weight, priority } => {
                let _ = writeln!(
                    s,
                    "  {id} [shape=box, style=filled, fillcolor=black, fontcolor=white, height=0.2, label={}];",
                    q(&format!("{} w={weight} π={priority}", t.name))
                );
            }
        }
        let place = |i: usize| q(&format!("p:{}", net.places[i].name));
        let m = |k: u32| {
            if k > 1 {
                format!(" [label=\"{k}\"]")
            } else {
                String::new()
            }
        };
        for a in &t.inputs {
            let _ = writeln!(s, "  {} -> {id}{};", place(a.place), m(a.multiplicity));
        }
        for a in &t.outputs {
            let _ = writeln!(s, "  {id} -> {}{};", place(a.place), m(a.multiplicity));
        }
        for a in &t.inhibitors {
            let _ = writeln!(
                s,
                "  {} -> {id} [arrowhead=odot, label=\"{}\"];",
                place(a.place),
                a.multiplicity
            );
        }
    }
    s.push_str("}\n");
    s
}

/// The reachability graph as a DOT digraph, edges labelled by transition.
pub fn reachability_graph(net: &Net, rg: &ReachabilityGraph) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "digraph {} {{",
        q(&format!("{} reachability graph", net.name))
    );
    for i in 0..rg.len() {
        let label = format!("M{i}\\n{}", format_marking(net, &rg.store.get(i)));
        let style = if rg.vanishing[i] {
            "shape=box, style=dashed, color=grey40"
        } else {
            "shape=ellipse"
        };
        let _ = writeln!(s, "  m{i} [{style}, label={}];", q(&label));
    }
    for i in 0..rg.len() {
        for e in rg.out(i) {
            let t = &net.transitions[e.transition as usize];
            let style = if t.is_immediate() {
                ", style=dashed"
            } else {
                ""
            };
            let _ = writeln!(s, "  m{i} -> m{} [label={}{style}];", e.target, q(&t.name));
        }
    }
    s.push_str("}\n");
    s
}
