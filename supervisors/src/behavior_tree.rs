//! A small behaviour-tree executor, for the Nav2-style recovery baseline
//! (the `bt` policy) that the GSPN ErrorRecoverer is evaluated against.
//!
//! The tree is data: it is read from BehaviorTree.CPP's XML, the format of
//! Nav2's own trees (`navigate_to_pose_w_replanning_and_recovery.xml`), so
//! the baseline is Nav2's tree, not control flow written to resemble it.
//! The control nodes are those that tree uses, with Nav2's semantics:
//!
//! - `Sequence`: its children in order, resuming at the running one; the
//!   first failure fails it.
//! - `PipelineSequence`: every tick from the first child on, so a child
//!   already started (the planner under its `RateController`) keeps being
//!   ticked while a later one (the controller) runs.
//! - `Fallback` and `ReactiveFallback`: the first child that does not fail
//!   decides; the reactive one starts from the first child every tick.
//! - `RecoveryNode number_of_retries="N"`: its first child, and after a
//!   failure its second (the recovery) and the first again, at most N
//!   times.
//! - `RoundRobin`: one child per tick, the next one each time; a failing
//!   child passes its turn to the next within the tick.
//! - `RateController hz="H"`: its child at most H times a second (on the
//!   caller's clock), and while the child runs.
//!
//! Anything else is a leaf, an action or a condition, that the caller's
//! [`Leaves`] ticks by name with the element's attributes.

use std::collections::BTreeMap;
use std::path::Path;

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

/// What a node answers a tick with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Done, and it worked.
    Success,
    /// Done, and it did not.
    Failure,
    /// Not done yet: tick again.
    Running,
}

/// The leaves: actions and conditions, ticked by name.
pub trait Leaves {
    /// Ticks leaf `name` with its attributes at time `now` (seconds).
    fn tick(&mut self, name: &str, params: &BTreeMap<String, String>, now: f64) -> Status;
    /// Stops leaf `name` if it is running (a parent no longer needs it).
    fn halt(&mut self, name: &str);
}

/// A tree that cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct TreeError {
    path: String,
    message: String,
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Sequence,
    PipelineSequence,
    Fallback,
    ReactiveFallback,
    Recovery {
        retries: u32,
    },
    RoundRobin,
    Rate {
        period_s: f64,
    },
    Leaf {
        name: String,
        params: BTreeMap<String, String>,
    },
}

/// One node and its run-time state.
#[derive(Debug, Clone)]
struct Node {
    kind: Kind,
    children: Vec<Node>,
    /// Sequence: the running child; PipelineSequence: the furthest started;
    /// Recovery: 0 main, 1 recovery; RoundRobin: whose turn it is.
    current: usize,
    /// Recovery: the retries used.
    retries: u32,
    /// Rate: when the child was last started; running now.
    last: Option<f64>,
    running: bool,
}

/// A behaviour tree, ready to tick.
#[derive(Debug, Clone)]
pub struct BehaviorTree {
    root: Node,
}

/// The deepest a tree may nest: Nav2's nest six deep.
const MAX_DEPTH: usize = 64;

impl BehaviorTree {
    /// Reads a tree from BehaviorTree.CPP XML: `<root
    /// main_tree_to_execute="ID"><BehaviorTree ID="ID">…`; the tree named
    /// by `main_tree_to_execute`, or the only one.
    pub fn from_xml(text: &str, path: &Path) -> Result<Self, TreeError> {
        let err = |message: String| TreeError {
            path: path.display().to_string(),
            message,
        };
        let mut reader = Reader::from_str(text);
        reader.config_mut().trim_text(true);
        let line = |pos: u64| {
            text.as_bytes()[..(pos as usize).min(text.len())]
                .iter()
                .filter(|&&b| b == b'\n')
                .count()
                + 1
        };
        let mut main = None;
        let mut trees: Vec<(String, Node)> = Vec::new();
        // The open elements: (tree id, node) for a BehaviorTree, nodes below.
        let mut stack: Vec<Node> = Vec::new();
        let mut tree_id: Option<String> = None;
        loop {
            // Lines are counted to where the reader stands after an event:
            // the end of its tag, on the tag's own line.
            let event = reader.read_event().map_err(|e| {
                let at = reader.error_position();
                err(format!("line {}: not well-formed XML: {e}", line(at)))
            })?;
            let at = reader.buffer_position();
            let (start, empty) = match &event {
                Event::Start(s) => (Some(s.clone()), false),
                Event::Empty(s) => (Some(s.clone()), true),
                _ => (None, false),
            };
            if let Some(s) = start {
                let name = String::from_utf8_lossy(s.name().as_ref()).into_owned();
                let attrs = attributes(&s).map_err(|m| err(format!("line {}: {m}", line(at))))?;
                match name.as_str() {
                    "root" => main = attrs.get("main_tree_to_execute").cloned(),
                    "BehaviorTree" if tree_id.is_none() && stack.is_empty() => {
                        tree_id = Some(attrs.get("ID").cloned().unwrap_or_default());
                        if empty {
                            return Err(err(format!(
                                "line {}: <BehaviorTree> without a node",
                                line(at)
                            )));
                        }
                    }
                    "TreeNodesModel" => {
                        // Node declarations for Groot: nothing to run.
                        if !empty {
                            reader
                                .read_to_end(s.name())
                                .map_err(|e| err(format!("line {}: {e}", line(at))))?;
                        }
                    }
                    _ if tree_id.is_some() => {
                        if stack.len() >= MAX_DEPTH {
                            return Err(err(format!(
                                "line {}: nested deeper than {MAX_DEPTH}",
                                line(at)
                            )));
                        }
                        let kind = kind(&name, attrs)
                            .map_err(|m| err(format!("line {}: <{name}>: {m}", line(at))))?;
                        let node = Node {
                            kind,
                            children: Vec::new(),
                            current: 0,
                            retries: 0,
                            last: None,
                            running: false,
                        };
                        if empty {
                            close(node, &mut stack, &mut trees, &tree_id)
                                .map_err(|m| err(format!("line {}: {m}", line(at))))?;
                        } else {
                            stack.push(node);
                        }
                    }
                    _ => {
                        return Err(err(format!(
                            "line {}: <{name}> outside a <BehaviorTree>",
                            line(at)
                        )))
                    }
                }
                continue;
            }
            match event {
                Event::End(e) => {
                    let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
                    if name == "BehaviorTree" {
                        tree_id = None;
                    } else if name != "root" {
                        if let Some(node) = stack.pop() {
                            close(node, &mut stack, &mut trees, &tree_id)
                                .map_err(|m| err(format!("line {}: {m}", line(at))))?;
                        }
                    }
                }
                Event::Eof => break,
                _ => {}
            }
        }
        let chosen = match main {
            Some(id) => trees.into_iter().find(|t| t.0 == id).ok_or_else(|| {
                err(format!(
                    "main_tree_to_execute names {id:?}, which no <BehaviorTree ID> has"
                ))
            })?,
            None => {
                let n = trees.len();
                let mut it = trees.into_iter();
                match (it.next(), n) {
                    (Some(t), 1) => t,
                    _ => {
                        return Err(err(format!(
                            "expected one <BehaviorTree>, or main_tree_to_execute to choose among them; found {n}"
                        )))
                    }
                }
            }
        };
        let root = chosen.1;
        check(&root).map_err(err)?;
        Ok(Self { root })
    }

    /// Reads a tree file.
    pub fn load(path: &Path) -> Result<Self, TreeError> {
        let text = std::fs::read_to_string(path).map_err(|e| TreeError {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_xml(&text, path)
    }

    /// The names of its leaves, each once, in the order first met.
    pub fn leaf_names(&self) -> Vec<String> {
        fn walk(n: &Node, out: &mut Vec<String>) {
            if let Kind::Leaf { name, .. } = &n.kind {
                if !out.contains(name) {
                    out.push(name.clone());
                }
            }
            n.children.iter().for_each(|c| walk(c, out));
        }
        let mut out = Vec::new();
        walk(&self.root, &mut out);
        out
    }

    /// Ticks the tree once at time `now` (seconds).
    pub fn tick(&mut self, leaves: &mut dyn Leaves, now: f64) -> Status {
        tick(&mut self.root, leaves, now)
    }

    /// Stops every running node (the goal was cancelled or replaced).
    pub fn halt(&mut self, leaves: &mut dyn Leaves) {
        halt(&mut self.root, leaves);
    }
}

fn attributes(s: &BytesStart<'_>) -> Result<BTreeMap<String, String>, String> {
    let mut out = BTreeMap::new();
    for a in s.attributes() {
        let a = a.map_err(|e| format!("a malformed attribute: {e}"))?;
        let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
        let value = a
            .unescape_value()
            .map_err(|e| format!("attribute {key}: {e}"))?
            .into_owned();
        out.insert(key, value);
    }
    Ok(out)
}

fn kind(name: &str, attrs: BTreeMap<String, String>) -> Result<Kind, String> {
    let number = |key: &str| -> Result<f64, String> {
        let v = attrs
            .get(key)
            .ok_or_else(|| format!("expected the attribute `{key}`"))?;
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| format!("`{key}` must be a number, at least 0, got {v:?}"))
    };
    Ok(match name {
        "Sequence" | "SequenceStar" => Kind::Sequence,
        "PipelineSequence" => Kind::PipelineSequence,
        "Fallback" => Kind::Fallback,
        "ReactiveFallback" => Kind::ReactiveFallback,
        "RoundRobin" => Kind::RoundRobin,
        "RecoveryNode" => {
            let n = number("number_of_retries")?;
            if n.fract() != 0.0 || n > 1e6 {
                return Err(format!(
                    "`number_of_retries` must be a whole number up to 10^6, got {n}"
                ));
            }
            Kind::Recovery { retries: n as u32 }
        }
        "RateController" => {
            let hz = number("hz")?;
            if hz <= 0.0 {
                return Err("`hz` must be above 0".into());
            }
            Kind::Rate { period_s: 1.0 / hz }
        }
        _ => Kind::Leaf {
            name: name.to_string(),
            params: attrs,
        },
    })
}

fn close(
    node: Node,
    stack: &mut [Node],
    trees: &mut Vec<(String, Node)>,
    tree_id: &Option<String>,
) -> Result<(), String> {
    match stack.last_mut() {
        Some(parent) => parent.children.push(node),
        None => {
            let id = tree_id.clone().unwrap_or_default();
            if trees.iter().any(|t| t.0 == id) {
                return Err(format!(
                    "two trees, or two roots, for <BehaviorTree ID={id:?}>"
                ));
            }
            trees.push((id, node));
        }
    }
    Ok(())
}

/// The number of children each control node needs.
fn check(n: &Node) -> Result<(), String> {
    let count = n.children.len();
    let what = match &n.kind {
        Kind::Leaf { name, .. } if count > 0 => Some(format!(
            "<{name}> is a leaf (an action or condition) and has {count} children"
        )),
        Kind::Recovery { .. } if count != 2 => Some(format!(
            "<RecoveryNode> needs 2 children (the task and its recovery), has {count}"
        )),
        Kind::Rate { .. } if count != 1 => {
            Some(format!("<RateController> needs 1 child, has {count}"))
        }
        Kind::Leaf { .. } | Kind::Recovery { .. } | Kind::Rate { .. } => None,
        _ if count == 0 => Some(format!("a {:?} node needs children", n.kind)),
        _ => None,
    };
    if let Some(m) = what {
        return Err(m);
    }
    n.children.iter().try_for_each(check)
}

/// Stops `n` if it is running, and what runs under it, as
/// BehaviorTree.CPP does: a node that is not running keeps its state (a
/// round robin whose turn has moved on keeps its turn).
fn halt(n: &mut Node, leaves: &mut dyn Leaves) {
    if !n.running {
        return;
    }
    if let Kind::Leaf { name, .. } = &n.kind {
        leaves.halt(name);
    }
    n.children.iter_mut().for_each(|c| halt(c, leaves));
    n.current = 0;
    n.retries = 0;
    n.running = false;
    // Halted, a rate controller is idle: its next tick is a first one
    // and ticks its child at once (Nav2's).
    if let Kind::Rate { .. } = n.kind {
        n.last = None;
    }
}

fn halt_from(n: &mut Node, from: usize, leaves: &mut dyn Leaves) {
    for c in n.children.iter_mut().skip(from) {
        halt(c, leaves);
    }
}

fn tick(n: &mut Node, leaves: &mut dyn Leaves, now: f64) -> Status {
    let s = match n.kind.clone() {
        Kind::Leaf { name, params } => leaves.tick(&name, &params, now),
        Kind::Sequence => loop {
            let i = n.current;
            match tick(&mut n.children[i], leaves, now) {
                Status::Running => break Status::Running,
                Status::Failure => {
                    halt_from(n, 0, leaves);
                    break Status::Failure;
                }
                Status::Success if i + 1 == n.children.len() => {
                    halt_from(n, 0, leaves);
                    break Status::Success;
                }
                Status::Success => n.current += 1,
            }
        },
        Kind::PipelineSequence => {
            let mut out = Status::Success;
            for i in 0..n.children.len() {
                match tick(&mut n.children[i], leaves, now) {
                    Status::Failure => {
                        halt_from(n, 0, leaves);
                        out = Status::Failure;
                        break;
                    }
                    Status::Running if i >= n.current => {
                        n.current = i;
                        out = Status::Running;
                        break;
                    }
                    Status::Running | Status::Success => {}
                }
            }
            if out == Status::Success {
                halt_from(n, 0, leaves);
            }
            out
        }
        Kind::Fallback | Kind::ReactiveFallback => {
            let reactive = n.kind == Kind::ReactiveFallback;
            let start = if reactive { 0 } else { n.current };
            let mut out = Status::Failure;
            for i in start..n.children.len() {
                match tick(&mut n.children[i], leaves, now) {
                    Status::Failure => continue,
                    s => {
                        // A reactive fallback that moved to an earlier
                        // child stops the later one that was running.
                        halt_from(n, i + 1, leaves);
                        n.current = i;
                        out = s;
                        break;
                    }
                }
            }
            if out != Status::Running {
                halt_from(n, 0, leaves);
            }
            out
        }
        Kind::Recovery { retries } => loop {
            if n.current == 0 {
                match tick(&mut n.children[0], leaves, now) {
                    Status::Failure if n.retries < retries => n.current = 1,
                    Status::Failure => {
                        halt_from(n, 0, leaves);
                        break Status::Failure;
                    }
                    s => break s,
                }
            } else {
                match tick(&mut n.children[1], leaves, now) {
                    Status::Running => break Status::Running,
                    Status::Success => {
                        n.retries += 1;
                        n.current = 0;
                        halt(&mut n.children[0], leaves);
                    }
                    Status::Failure => {
                        halt_from(n, 0, leaves);
                        break Status::Failure;
                    }
                }
            }
        },
        Kind::RoundRobin => {
            let k = n.children.len();
            let mut out = Status::Failure;
            for _ in 0..k {
                let i = n.current % k;
                match tick(&mut n.children[i], leaves, now) {
                    Status::Running => {
                        out = Status::Running;
                        break;
                    }
                    s => {
                        n.current = (i + 1) % k;
                        if s == Status::Success {
                            out = Status::Success;
                            break;
                        }
                    }
                }
            }
            out
        }
        Kind::Rate { period_s } => {
            let due = n.last.is_none_or(|t| now - t >= period_s - 1e-9);
            if n.children[0].running || due {
                if !n.children[0].running {
                    n.last = Some(now);
                }
                tick(&mut n.children[0], leaves, now)
            } else {
                // Not due: as Nav2's, it answers running, so that a
                // pipeline goes on to the next child.
                Status::Running
            }
        }
    };
    n.running = s == Status::Running;
    // A control node that is done starts afresh next time; a round robin
    // keeps whose turn it is, a rate controller when it last ran.
    if s != Status::Running && !matches!(n.kind, Kind::RoundRobin | Kind::Rate { .. }) {
        n.current = 0;
        n.retries = 0;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Leaves that answer from a script and record what was ticked.
    #[derive(Default)]
    struct Script {
        answers: BTreeMap<String, Vec<Status>>,
        ticked: Vec<String>,
        halted: Vec<String>,
    }

    impl Script {
        fn with(mut self, name: &str, answers: &[Status]) -> Self {
            self.answers.insert(name.into(), answers.to_vec());
            self
        }
    }

    impl Leaves for Script {
        fn tick(&mut self, name: &str, _: &BTreeMap<String, String>, _: f64) -> Status {
            self.ticked.push(name.to_string());
            let a = self.answers.entry(name.to_string()).or_default();
            if a.len() > 1 {
                a.remove(0)
            } else {
                a.first().copied().unwrap_or(Status::Success)
            }
        }
        fn halt(&mut self, name: &str) {
            self.halted.push(name.to_string());
        }
    }

    fn tree(xml: &str) -> BehaviorTree {
        BehaviorTree::from_xml(xml, Path::new("test.xml")).expect("a tree")
    }

    use Status::{Failure, Running, Success};

    #[test]
    fn recovery_node_runs_the_recovery_then_the_task_again_at_most_n_times() {
        let mut t = tree(
            r#"<root><BehaviorTree><RecoveryNode number_of_retries="2"><Plan/><Clear/></RecoveryNode></BehaviorTree></root>"#,
        );
        let mut l = Script::default().with("Plan", &[Failure]);
        assert_eq!(t.tick(&mut l, 0.0), Failure);
        assert_eq!(l.ticked, ["Plan", "Clear", "Plan", "Clear", "Plan"]);
        let mut l = Script::default().with("Plan", &[Failure, Success]);
        assert_eq!(t.tick(&mut l, 1.0), Success);
        assert_eq!(l.ticked, ["Plan", "Clear", "Plan"]);
    }

    #[test]
    fn round_robin_takes_the_next_recovery_each_time_and_skips_a_failing_one() {
        let mut t = tree(
            r#"<root><BehaviorTree><RoundRobin><Clear/><Spin/><Wait/></RoundRobin></BehaviorTree></root>"#,
        );
        let mut l = Script::default().with("Spin", &[Failure, Success]);
        for k in 0..3 {
            assert_eq!(t.tick(&mut l, f64::from(k)), Success);
        }
        // Clear; Spin failed so Wait had the turn; then Clear again.
        assert_eq!(l.ticked, ["Clear", "Spin", "Wait", "Clear"]);
        assert_eq!(t.tick(&mut l, 4.0), Success);
        assert_eq!(l.ticked.last().map(String::as_str), Some("Spin"));
    }

    #[test]
    fn pipeline_keeps_ticking_the_rate_limited_planner_while_the_controller_runs() {
        let mut t = tree(
            r#"<root><BehaviorTree><PipelineSequence>
                 <RateController hz="1.0"><ComputePathToPose/></RateController>
                 <FollowPath/>
               </PipelineSequence></BehaviorTree></root>"#,
        );
        let mut l = Script::default().with("FollowPath", &[Running]);
        for k in 0..20 {
            assert_eq!(t.tick(&mut l, f64::from(k) * 0.1), Running);
        }
        let plans = l
            .ticked
            .iter()
            .filter(|n| *n == "ComputePathToPose")
            .count();
        let follows = l.ticked.iter().filter(|n| *n == "FollowPath").count();
        // 2 s at 10 Hz: the planner at 1 Hz, the controller every tick.
        assert_eq!((plans, follows), (2, 20));
    }

    #[test]
    fn a_failing_controller_fails_the_pipeline_and_halts_nothing_left_running() {
        let mut t = tree(
            r#"<root><BehaviorTree><PipelineSequence><Plan/><Follow/></PipelineSequence></BehaviorTree></root>"#,
        );
        let mut l = Script::default().with("Follow", &[Running, Failure]);
        assert_eq!(t.tick(&mut l, 0.0), Running);
        assert_eq!(t.tick(&mut l, 0.1), Failure);
        assert_eq!(l.halted, Vec::<String>::new(), "nothing was left running");
    }

    #[test]
    fn reactive_fallback_halts_the_running_recovery_when_an_earlier_child_succeeds() {
        let mut t = tree(
            r#"<root><BehaviorTree><ReactiveFallback><GoalUpdated/><Wait/></ReactiveFallback></BehaviorTree></root>"#,
        );
        let mut l = Script::default()
            .with("GoalUpdated", &[Failure, Success])
            .with("Wait", &[Running]);
        assert_eq!(t.tick(&mut l, 0.0), Running);
        assert_eq!(t.tick(&mut l, 1.0), Success);
        assert_eq!(l.halted, ["Wait"]);
    }

    #[test]
    fn nav2s_tree_tries_each_recovery_in_turn_and_gives_up_after_six() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config/bt/navigate_w_replanning_and_recovery.xml");
        let mut t = BehaviorTree::load(&path).expect("Nav2's tree");
        // A path is found each time, but following it always fails.
        let mut l = Script::default()
            .with("FollowPath", &[Failure])
            .with("GoalUpdated", &[Failure]);
        let mut now = 0.0;
        let status = loop {
            match t.tick(&mut l, now) {
                Status::Running => now += 0.1,
                s => break s,
            }
            assert!(now < 100.0, "never done");
        };
        assert_eq!(status, Failure);
        let recoveries: Vec<&str> = l
            .ticked
            .iter()
            .map(String::as_str)
            .filter(|n| matches!(*n, "Spin" | "Wait" | "BackUp" | "ClearEntireCostmap"))
            .collect();
        // Each failure of FollowPath is first met by clearing the local
        // map and one retry (the context recovery); then the round robin.
        let rounds: Vec<&str> = l
            .ticked
            .iter()
            .map(String::as_str)
            .filter(|n| matches!(*n, "Spin" | "Wait" | "BackUp"))
            .collect();
        assert_eq!(rounds, ["Spin", "Wait", "BackUp", "Spin"], "{recoveries:?}");
        // 7 attempts (1 + 6 retries), each following twice.
        assert_eq!(l.ticked.iter().filter(|n| *n == "FollowPath").count(), 14);
    }

    #[test]
    fn nav2s_default_tree_reads_and_bad_trees_name_the_line() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config/bt/navigate_w_replanning_and_recovery.xml");
        let t = BehaviorTree::load(&path).expect("Nav2's tree");
        assert!(matches!(t.root.kind, Kind::Recovery { retries: 6 }));
        for (xml, says) in [
            ("<root><BehaviorTree><RecoveryNode number_of_retries=\"x\"><A/><B/></RecoveryNode></BehaviorTree></root>", "line 1"),
            ("<root><BehaviorTree>\n<RecoveryNode number_of_retries=\"1\"><A/></RecoveryNode></BehaviorTree></root>", "2 children"),
            ("<root><BehaviorTree>\n\n<RateController hz=\"0\"><A/></RateController></BehaviorTree></root>", "line 3"),
            ("<root><BehaviorTree><Sequence></BehaviorTree></root>", "XML"),
            ("<root><A/></root>", "outside"),
            ("<root main_tree_to_execute=\"X\"><BehaviorTree ID=\"Y\"><A/></BehaviorTree></root>", "main_tree_to_execute"),
        ] {
            let e = BehaviorTree::from_xml(xml, Path::new("t.xml")).expect_err(xml).to_string();
            assert!(e.contains("t.xml") && e.contains(says), "{xml}: {e}");
        }
    }
}
