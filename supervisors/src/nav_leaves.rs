//! The leaves of the Nav2-style baseline's behaviour tree (the `bt`
//! policy): Nav2's BT actions, mapped onto this stack's components.
//!
//! | Nav2 leaf | here |
//! |---|---|
//! | `ComputePathToPose` | AutoMove `ComputePath` (the first time `Go`, then `ComputePath`): success on `PathFound`, failure on `ReplanFailed`; the robot goes on along the last path meanwhile, as Nav2's controller does |
//! | `FollowPath` | AutoMove following its path: success on `GoalReached`, failure on `NoPath` (no safe command: the swept corridor of every command near the one wanted is blocked; or the progress checker). A blocked path ahead (`PathBlocked`) is not a failure: the 1 Hz replan mends it |
//! | `ClearEntireCostmap` | by its `service_name` (or, without one, its `name`): the local costmap's is AutoMove's `ClearMap`, the global costmap's the Mapper's `ClearMap` (the probability map is the grid map again) |
//! | `Spin spin_dist` | AutoMove `Spin`: success on `BehaviorDone` |
//! | `BackUp backup_dist backup_speed` | AutoMove `BackUp` |
//! | `Wait wait_duration` | the robot held (AutoMove `Suspend`) for that long |
//! | `GoalUpdated` | never: goals are not replaced mid-way here |
//!
//! The leaves only record what they decide ([`Action`]); the recoverer
//! actor sends it, in lockstep at its end of the tick, as it does the
//! GSPN's decisions.

use std::collections::BTreeMap;

use interfaces::messages::{ComponentEvent, NavGoal};
use interfaces::tree::{Command, Component};

use crate::behavior_tree::{Leaves, Status};

/// The leaves this module ticks; a tree with any other is refused.
pub const KNOWN: [&str; 7] = [
    "ComputePathToPose",
    "FollowPath",
    "ClearEntireCostmap",
    "Spin",
    "BackUp",
    "Wait",
    "GoalUpdated",
];

/// What a leaf decided.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Send this command.
    Command(Component, Command),
    /// A recovery behaviour starts (its leaf's name).
    Recovery(&'static str),
    /// AutoMove drives again.
    Driving,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Plan {
    Idle,
    Awaiting,
    Found,
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Follow {
    Idle,
    Running,
    Reached,
    Failed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Behavior {
    Idle,
    Running,
    Done(bool),
}

/// Nav2's actions over this stack, for one goal at a time.
#[derive(Debug, Clone)]
pub struct NavLeaves {
    goal: Option<NavGoal>,
    /// AutoMove has been given the goal.
    started: bool,
    plan: Plan,
    follow: Follow,
    /// AutoMove is driving or planning (not stopped after a failure, a
    /// recovery or a halt).
    active: bool,
    behavior: Behavior,
    wait_until: Option<f64>,
    actions: Vec<Action>,
}

impl Default for NavLeaves {
    fn default() -> Self {
        Self::new()
    }
}

impl NavLeaves {
    /// No goal yet.
    pub fn new() -> Self {
        Self {
            goal: None,
            started: false,
            plan: Plan::Idle,
            follow: Follow::Idle,
            active: false,
            behavior: Behavior::Idle,
            wait_until: None,
            actions: Vec::new(),
        }
    }

    /// Starts on `goal`, forgetting the last one.
    pub fn start(&mut self, goal: NavGoal) {
        *self = Self {
            goal: Some(goal),
            actions: std::mem::take(&mut self.actions),
            ..Self::new()
        };
    }

    /// What the leaves decided since the last call.
    pub fn take_actions(&mut self) -> Vec<Action> {
        std::mem::take(&mut self.actions)
    }

    /// A component's event: what the running leaves wait for.
    pub fn on_event(&mut self, e: &ComponentEvent) {
        match e {
            ComponentEvent::PathFound { .. } if self.plan == Plan::Awaiting => {
                self.plan = Plan::Found;
            }
            // AutoMove goes on along its last path.
            ComponentEvent::ReplanFailed { .. } if self.plan == Plan::Awaiting => {
                self.plan = Plan::Failed;
            }
            ComponentEvent::NoPath { .. } => {
                // AutoMove has stopped: its path is blocked, its progress
                // checker gave up, or a fresh plan failed. Whoever waits
                // on it fails.
                self.active = false;
                if self.follow == Follow::Running {
                    self.follow = Follow::Failed;
                } else if self.plan == Plan::Awaiting {
                    self.plan = Plan::Failed;
                }
            }
            ComponentEvent::GoalReached { .. } => self.follow = Follow::Reached,
            ComponentEvent::BehaviorDone { succeeded, .. }
                if self.behavior == Behavior::Running =>
            {
                self.behavior = Behavior::Done(*succeeded);
            }
            _ => {}
        }
    }

    fn send(&mut self, to: Component, c: Command) {
        self.actions.push(Action::Command(to, c));
    }

    fn hold(&mut self) {
        if self.active || self.follow == Follow::Running {
            self.send(Component::AutoMove, Command::Suspend);
        }
        self.active = false;
    }

    fn behavior(&mut self, leaf: &'static str, command: Command) -> Status {
        match self.behavior {
            Behavior::Idle => {
                self.actions.push(Action::Recovery(leaf));
                self.send(Component::AutoMove, command);
                self.active = false;
                self.behavior = Behavior::Running;
                Status::Running
            }
            Behavior::Running => Status::Running,
            Behavior::Done(ok) => {
                self.behavior = Behavior::Idle;
                if ok {
                    Status::Success
                } else {
                    Status::Failure
                }
            }
        }
    }
}

fn number(params: &BTreeMap<String, String>, key: &str, default: f64) -> f64 {
    params
        .get(key)
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|v| v.is_finite())
        .unwrap_or(default)
}

impl Leaves for NavLeaves {
    fn tick(&mut self, name: &str, params: &BTreeMap<String, String>, now: f64) -> Status {
        let Some(goal) = self.goal.clone() else {
            return Status::Failure;
        };
        match name {
            "ComputePathToPose" => match self.plan {
                Plan::Idle => {
                    if !self.started {
                        // `Go` gives AutoMove the goal; the `Replan` right
                        // after it (one plan request, at AutoMove's end of
                        // the tick) is the one answered with an event.
                        self.started = true;
                        self.send(Component::AutoMove, Command::Go(goal));
                    }
                    self.send(Component::AutoMove, Command::ComputePath);
                    self.active = true;
                    self.plan = Plan::Awaiting;
                    Status::Running
                }
                Plan::Awaiting => Status::Running,
                Plan::Found => {
                    self.plan = Plan::Idle;
                    Status::Success
                }
                Plan::Failed => {
                    self.plan = Plan::Idle;
                    Status::Failure
                }
            },
            "FollowPath" => match self.follow {
                Follow::Reached => Status::Success,
                Follow::Failed => {
                    self.follow = Follow::Idle;
                    Status::Failure
                }
                Follow::Idle => {
                    self.follow = Follow::Running;
                    if !self.active {
                        self.send(Component::AutoMove, Command::Resume);
                        self.active = true;
                    }
                    self.actions.push(Action::Driving);
                    Status::Running
                }
                Follow::Running => Status::Running,
            },
            "ClearEntireCostmap" => {
                let which = params
                    .get("service_name")
                    .or_else(|| params.get("name"))
                    .map(|s| s.to_ascii_lowercase())
                    .unwrap_or_default();
                if which.contains("local") {
                    self.actions.push(Action::Recovery("ClearLocalCostmap"));
                    self.send(Component::AutoMove, Command::ClearMap);
                } else {
                    self.actions.push(Action::Recovery("ClearGlobalCostmap"));
                    self.send(Component::Mapper, Command::ClearMap);
                }
                Status::Success
            }
            "Spin" => {
                let angle = number(params, "spin_dist", std::f64::consts::FRAC_PI_2);
                self.behavior("Spin", Command::Spin(angle))
            }
            "BackUp" => {
                let distance_m = number(params, "backup_dist", 0.3);
                let speed_mps = number(params, "backup_speed", 0.05);
                self.behavior(
                    "BackUp",
                    Command::BackUp {
                        distance_m,
                        speed_mps,
                    },
                )
            }
            "Wait" => {
                let until = match self.wait_until {
                    Some(t) => t,
                    None => {
                        self.actions.push(Action::Recovery("Wait"));
                        self.hold();
                        let t = now + number(params, "wait_duration", 5.0).max(0.0);
                        self.wait_until = Some(t);
                        t
                    }
                };
                if now + 1e-9 >= until {
                    self.wait_until = None;
                    Status::Success
                } else {
                    Status::Running
                }
            }
            // "GoalUpdated", and anything [`KNOWN`] does not list (a tree
            // with one is refused when it is loaded).
            _ => Status::Failure,
        }
    }

    fn halt(&mut self, name: &str) {
        match name {
            "FollowPath" if self.follow != Follow::Reached => {
                self.follow = Follow::Idle;
                self.hold();
            }
            "ComputePathToPose" => self.plan = Plan::Idle,
            "Spin" | "BackUp" => {
                if self.behavior == Behavior::Running {
                    self.send(Component::AutoMove, Command::Suspend);
                }
                self.behavior = Behavior::Idle;
            }
            "Wait" => self.wait_until = None,
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::behavior_tree::BehaviorTree;
    use interfaces::geometry::Pose2D;
    use std::path::Path;

    fn nav2_tree() -> BehaviorTree {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config/bt/navigate_w_replanning_and_recovery.xml");
        BehaviorTree::load(&path).expect("the shipped tree reads")
    }

    fn goal() -> NavGoal {
        NavGoal {
            id: 1,
            pose: Pose2D::new(5.0, 0.0, 0.0),
            tolerance: 0.3,
        }
    }

    fn commands(a: &[Action]) -> Vec<Command> {
        a.iter()
            .filter_map(|a| match a {
                Action::Command(_, c) => Some(c.clone()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_first_tick_gives_auto_move_the_goal_and_asks_for_a_plan() {
        let mut tree = nav2_tree();
        let mut leaves = NavLeaves::new();
        leaves.start(goal());
        assert_eq!(tree.tick(&mut leaves, 0.0), Status::Running);
        assert_eq!(
            commands(&leaves.take_actions()),
            vec![Command::Go(goal()), Command::ComputePath]
        );
        leaves.on_event(&ComponentEvent::PathFound { goal: 1 });
        assert_eq!(tree.tick(&mut leaves, 0.05), Status::Running);
        // The path is found and followed; no new plan before 1 s.
        assert!(commands(&leaves.take_actions()).is_empty());
        assert_eq!(tree.tick(&mut leaves, 0.5), Status::Running);
        assert!(commands(&leaves.take_actions()).is_empty());
        // At 1 Hz, the replan.
        assert_eq!(tree.tick(&mut leaves, 1.0), Status::Running);
        assert_eq!(commands(&leaves.take_actions()), vec![Command::ComputePath]);
        leaves.on_event(&ComponentEvent::GoalReached { goal: 1 });
        assert_eq!(tree.tick(&mut leaves, 1.05), Status::Success);
    }

    #[test]
    fn a_failed_plan_clears_the_map_retries_then_takes_the_round_robin_recoveries() {
        let mut tree = nav2_tree();
        let mut leaves = NavLeaves::new();
        leaves.start(goal());
        let mut t = 0.0;
        let mut recoveries = Vec::new();
        // Every plan fails, every spin and back-up succeeds.
        for _ in 0..4000 {
            let s = tree.tick(&mut leaves, t);
            for a in leaves.take_actions() {
                match a {
                    Action::Recovery(r) => recoveries.push(r),
                    Action::Command(_, Command::ComputePath) => {
                        leaves.on_event(&ComponentEvent::ReplanFailed { goal: 1 })
                    }
                    Action::Command(_, Command::Spin(_) | Command::BackUp { .. }) => leaves
                        .on_event(&ComponentEvent::BehaviorDone {
                            behavior: "x".into(),
                            succeeded: true,
                        }),
                    _ => {}
                }
            }
            if s != Status::Running {
                assert_eq!(s, Status::Failure);
                break;
            }
            t += 0.05;
        }
        // Each system-level try: one context clear of the global costmap
        // after the failed plan; 6 retries take clear-both, spin, wait,
        // back up, clear-both, spin.
        let system: Vec<&str> = recoveries
            .iter()
            .copied()
            .filter(|r| !r.ends_with("Costmap"))
            .collect();
        assert_eq!(system, vec!["Spin", "Wait", "BackUp", "Spin"]);
        // 7 tries × one global context clear, and 2 × both in the subtree.
        let count = |which: &str| recoveries.iter().filter(|r| **r == which).count();
        assert_eq!(count("ClearGlobalCostmap"), 7 + 2);
        assert_eq!(count("ClearLocalCostmap"), 2);
        assert!(t >= 5.0, "the wait took its 5 s: ended at {t}");
    }

    #[test]
    fn no_safe_command_fails_follow_path_and_a_local_clear_resumes_auto_move() {
        let mut tree = nav2_tree();
        let mut leaves = NavLeaves::new();
        leaves.start(goal());
        tree.tick(&mut leaves, 0.0);
        leaves.take_actions();
        leaves.on_event(&ComponentEvent::PathFound { goal: 1 });
        tree.tick(&mut leaves, 0.05);
        leaves.take_actions();
        // AutoMove stops: its path is blocked.
        leaves.on_event(&ComponentEvent::NoPath { goal: 1 });
        tree.tick(&mut leaves, 0.1);
        // FollowPath failed, its context clear (of the local costmap: the
        // controller's) ran, and FollowPath started again: AutoMove,
        // stopped, is resumed.
        let a = leaves.take_actions();
        assert!(a.contains(&Action::Command(Component::AutoMove, Command::ClearMap)));
        assert!(!a.contains(&Action::Command(Component::Mapper, Command::ClearMap)));
        assert!(a.contains(&Action::Command(Component::AutoMove, Command::Resume)));
        // A blocked path ahead is no failure of FollowPath: the replan at
        // 1 Hz mends it, the robot driving on meanwhile.
        leaves.on_event(&ComponentEvent::PathBlocked { goal: 1 });
        tree.tick(&mut leaves, 0.15);
        assert!(commands(&leaves.take_actions()).is_empty());
    }
}
