//! Graphviz DOT output: the net itself, and its reachability graph.
//!
//! In the net, places are circles, timed transitions white boxes, immediate
//! transitions thin black bars, inhibitor arcs end in a circle. In the
//! reachability graph, tangible markings are ellipses and vanishing markings
//! dashed grey boxes.

use std::fmt::Write;

use crate::firing::format_marking;
use crate::model::{Net, Timing};
use crate::reach::ReachabilityGraph;

/// Quotes a DOT id or label already escaped with [`esc`]; `\n` inside
/// stays a DOT line break.
fn q(s: &str) -> String {
    format!("\"{s}\"")
}

/// Escapes a name for a quoted DOT string: a backslash (a name ending in
/// one escaped the closing quote), a quote, and line breaks.
fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '"' => out.push_str("\\\""),
            '\n' => out.push_str("\\n"),
            '\r' => {}
            c => out.push(c),
        }
    }
    out
}

/// The net as a DOT digraph.
pub fn net(net: &Net) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "digraph {} {{\n  rankdir=LR;", q(&esc(&net.name)));
    for p in &net.places {
        let label = if p.initial > 0 {
            format!("{}\\n{}", esc(&p.name), p.initial)
        } else {
            esc(&p.name)
        };
        let _ = writeln!(
            s,
            "  {} [shape=circle, label={}];",
            q(&format!("p:{}", esc(&p.name))),
            q(&label)
        );
    }
    for t in &net.transitions {
        let id = q(&format!("t:{}", esc(&t.name)));
        match t.timing {
            Timing::Timed { rate, .. } => {
                let _ = writeln!(
                    s,
                    "  {id} [shape=box, label={}];",
                    q(&format!("{}\\n{rate}", esc(&t.name)))
                );
            }
            Timing::Immediate { weight, priority } => {
                let _ = writeln!(
                    s,
                    "  {id} [shape=box, style=filled, fillcolor=black, fontcolor=white, height=0.2, label={}];",
                    q(&format!("{} w={weight} π={priority}", esc(&t.name)))
                );
            }
        }
        let place = |i: usize| q(&format!("p:{}", esc(&net.places[i].name)));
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
        q(&format!("{} reachability graph", esc(&net.name)))
    );
    for i in 0..rg.len() {
        let label = format!("M{i}\\n{}", esc(&format_marking(net, &rg.store.get(i))));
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
            let _ = writeln!(
                s,
                "  m{i} -> m{} [label={}{style}];",
                e.target,
                q(&esc(&t.name))
            );
        }
    }
    s.push_str("}\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NetBuilder;

    /// The quoted strings of a DOT text, or `None` when one is not closed
    /// on its line: a DOT reader's view of where each string ends.
    fn strings(dot: &str) -> Option<Vec<String>> {
        let mut out = Vec::new();
        for line in dot.lines() {
            let mut chars = line.chars();
            while let Some(c) = chars.next() {
                if c != '"' {
                    continue;
                }
                let mut s = String::new();
                loop {
                    match chars.next()? {
                        '\\' => {
                            s.push('\\');
                            s.push(chars.next()?);
                        }
                        '"' => break,
                        c => s.push(c),
                    }
                }
                out.push(s);
            }
        }
        Some(out)
    }

    #[test]
    fn dot_names_ending_in_a_backslash_or_holding_quotes_stay_inside_their_strings() {
        for name in ["a\\", "\\", "say \"hi\"", "two\nlines", "x\\\"y"] {
            let mut b = NetBuilder::new(name);
            let p = b.place(name, 1);
            let t = b.timed(format!("t{name}"), 1.0);
            b.input(t, p, 1).output(t, p, 1);
            let dot = net(&b.build().unwrap());
            let got =
                strings(&dot).unwrap_or_else(|| panic!("{name:?}: unclosed string in\n{dot}"));
            assert!(got.iter().any(|s| s.starts_with("p:")), "{name:?}: {got:?}");
            assert_eq!(
                dot.lines().filter(|l| l.contains("->")).count(),
                2,
                "{name:?}:\n{dot}"
            );
        }
    }
}
