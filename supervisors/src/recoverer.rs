//! The ErrorRecoverer as an actor under the error recovery supervisor
//! (ERS): it takes the events the supervisors' routers gather, keeps the
//! live marking, and carries out each decision by routing commands to the
//! components (the ERS's router hands them up to the root, which hands
//! them down to the mobile supervisor).
//!
//! It is the last stage of a lockstep tick: every event of a tick was
//! routed in its sender's task, so it is in this mailbox before the tick's
//! end, and the decisions of a tick go out before the next tick starts. A
//! run is therefore the same whatever the threads do. A replan's timeout is
//! checked at each tick's end, on the simulated clock.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use interfaces::messages::{ComponentEvent, NavGoal};
use interfaces::tree::{Command, Component, Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::behavior_tree::{BehaviorTree, Status};
use crate::error_recoverer::{ErrorRecoverer, Fired, PersistedState};
use crate::nav_leaves::{Action, NavLeaves};
use crate::report::Report;

/// What recovers from errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// The GSPN ErrorRecoverer.
    Gspn,
    /// None: AutoMove alone; a goal it gives up on is failed.
    None,
    /// The Nav2-style baseline: a behaviour tree ([`RecovererActor::with_tree`]).
    Bt,
}

/// The ER actor.
#[derive(Debug)]
pub struct RecovererActor {
    er: ErrorRecoverer,
    policy: Policy,
    goals: VecDeque<NavGoal>,
    goal: Option<NavGoal>,
    tick: Tick,
    replan_deadline: Option<Duration>,
    /// When AutoMove is next asked whether it has a path again, while
    /// ContourTracking drives (the handback).
    next_check: Option<Duration>,
    /// The component a switch or a map update was asked of, and by when
    /// it must have accepted.
    awaiting: Option<(String, Duration)>,
    /// The Localizer's latest estimate: a restarted Localizer starts from
    /// it.
    last_pose: Option<interfaces::tree::PoseEstimate>,
    /// Commands decided in this tick, sent at its end.
    outbox: Vec<(Component, Command)>,
    /// When the first event of this tick that led to commands arrived:
    /// the decision latency runs from then to their sending.
    decided_at: Option<std::time::Instant>,
    state_file: Option<PathBuf>,
    report: Arc<Mutex<Report>>,
    /// The `bt` policy's tree and its leaves.
    bt: Option<(BehaviorTree, NavLeaves)>,
}

impl RecovererActor {
    /// The ER driving `goals` in order, under `policy`, saving its learned
    /// state to `state_file` after every task.
    pub fn new(
        er: ErrorRecoverer,
        policy: Policy,
        goals: Vec<NavGoal>,
        state_file: Option<PathBuf>,
        report: Arc<Mutex<Report>>,
        tick: Tick,
    ) -> Self {
        if let Ok(mut r) = report.lock() {
            r.rates_before = er.rates();
        }
        Self {
            er,
            policy,
            goals: goals.into(),
            goal: None,
            tick,
            replan_deadline: None,
            next_check: None,
            awaiting: None,
            last_pose: None,
            outbox: Vec::new(),
            decided_at: None,
            state_file,
            report,
            bt: None,
        }
    }

    /// The `bt` policy: `tree` decides, ticked at every end of the tick
    /// while a goal is on.
    pub fn with_tree(mut self, tree: BehaviorTree) -> Self {
        self.policy = Policy::Bt;
        self.bt = Some((tree, NavLeaves::new()));
        self
    }

    /// Records a recovery used.
    fn recovery(&self, ctx: &Context<TreeMsg>, which: &str) {
        let t = ctx.now().as_secs_f64();
        self.report(|r| r.recoveries.push((t, which.to_string())));
    }

    /// Ticks the `bt` policy's tree, and sends what its leaves decided.
    async fn tick_tree(&mut self, now: f64, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        if self.goal.is_none() {
            return Ok(());
        }
        let Some((tree, leaves)) = self.bt.as_mut() else {
            return Ok(());
        };
        let status = tree.tick(leaves, now);
        let actions = leaves.take_actions();
        self.carry_out(actions, ctx).await?;
        match status {
            Status::Running => Ok(()),
            done => {
                tracing::info!(actor = %ctx.path(), t = now, status = ?done, "the behaviour tree is done");
                self.goal_done(done == Status::Success, ctx).await
            }
        }
    }

    async fn carry_out(
        &mut self,
        actions: Vec<Action>,
        ctx: &Context<TreeMsg>,
    ) -> Result<(), Failure> {
        for a in actions {
            match a {
                Action::Command(to, c) => self.command(ctx, to, c).await?,
                Action::Recovery(leaf) => {
                    self.recovery(ctx, leaf);
                    let b = match leaf {
                        "Spin" => "spin",
                        "BackUp" => "back_up",
                        "Wait" => "wait",
                        _ => continue,
                    };
                    self.behaviour(ctx, b);
                }
                Action::Driving => self.behaviour(ctx, "auto_move"),
            }
        }
        Ok(())
    }

    fn report(&self, f: impl FnOnce(&mut Report)) {
        if let Ok(mut r) = self.report.lock() {
            f(&mut r);
        }
    }

    /// Decides on a command: in lockstep it goes out at this actor's end
    /// of the tick ([`Self::flush`]), when every component of the tick's
    /// earlier stages is done with it, so that each command is taken up at
    /// the same tick whatever the threads do (sent at once, a `Go` reached
    /// ContourTracking before or after its own end of the tick, and the run
    /// depended on which). In real time it goes out at once.
    async fn command(
        &mut self,
        ctx: &Context<TreeMsg>,
        to: Component,
        c: Command,
    ) -> Result<(), Failure> {
        tracing::info!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), ?to, command = ?c, "decision");
        let answer = match (&to, &c) {
            (Component::ContourTracking, Command::Go(_)) => {
                Some(crate::tree::paths::CONTOUR_TRACKING)
            }
            (Component::AutoMapping, Command::StartMapping) => {
                Some(crate::tree::paths::AUTO_MAPPING)
            }
            _ => None,
        };
        if let Some(path) = answer {
            let within = Duration::try_from_secs_f64(self.er.config().command_timeout_s)
                .unwrap_or(Duration::MAX);
            let by = ctx.now().saturating_add(within);
            self.awaiting = Some((path.to_string(), by));
        }
        if self.tick.is_some() {
            self.outbox.push((to, c));
            Ok(())
        } else {
            send_command(ctx, to, c).await
        }
    }

    /// Sends the commands decided since the last end of the tick.
    async fn flush(&mut self, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        for (to, c) in std::mem::take(&mut self.outbox) {
            send_command(ctx, to, c).await?;
        }
        if let Some(arrived) = self.decided_at.take() {
            let us = arrived.elapsed().as_secs_f64() * 1e6;
            self.report(|r| r.decision_latency_us.push(us));
        }
        Ok(())
    }

    /// Records that behaviour `b` is the robot's from `ctx`'s now on.
    fn behaviour(&self, ctx: &Context<TreeMsg>, b: &str) {
        let t = ctx.now().as_secs_f64();
        tracing::info!(actor = %ctx.path(), t, behavior = b, "behaviour");
        self.report(|r| {
            if r.behaviors.last().map(String::as_str) != Some(b) {
                r.behaviors.push(b.to_string());
            }
            if r.behavior_switches.last().map(|s| s.1.as_str()) != Some(b) {
                r.behavior_switches.push((t, b.to_string()));
            }
        });
    }

    /// Carries out what a firing means (the roles are the config's: the
    /// decisions in order are AutoMove, ContourTracking, AutoMapping).
    async fn act(&mut self, fired: Fired, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        tracing::info!(
            actor = %ctx.path(),
            transition = %fired.transition,
            at = fired.at,
            marking = ?fired.marked,
            "fired"
        );
        let at = ctx.now().as_secs_f64();
        self.report(|r| {
            r.firings.push(fired.transition.clone());
            r.fired_at.push(at);
        });
        for t in &fired.then {
            tracing::info!(actor = %ctx.path(), transition = %t, at = fired.at, "fired of itself");
            self.report(|r| {
                r.firings.push(t.clone());
                r.fired_at.push(at);
            });
        }
        let cfg = self.er.config().clone();
        let t = fired.transition.as_str();
        let goal = self.goal.clone();
        if let Some(i) = cfg.decisions.iter().position(|d| d == t) {
            let Some(goal) = goal else { return Ok(()) };
            match i {
                0 => {
                    self.behaviour(ctx, "auto_move");
                    self.command(ctx, Component::AutoMove, Command::Go(goal))
                        .await?;
                }
                1 => {
                    self.recovery(ctx, "contour_tracking");
                    self.behaviour(ctx, "contour_tracking");
                    self.command(ctx, Component::ContourTracking, Command::Go(goal))
                        .await?;
                }
                _ => {
                    self.recovery(ctx, "auto_mapping");
                    self.behaviour(ctx, "auto_mapping");
                    self.command(ctx, Component::AutoMapping, Command::StartMapping)
                        .await?;
                    self.command(ctx, Component::AutoMove, Command::Go(goal))
                        .await?;
                }
            }
        } else if replan_asked(&cfg).any(|x| x == t) {
            // Stop and ask for a replan, with a timeout.
            self.recovery(ctx, "replan");
            self.replan_deadline = Some(ctx.now().saturating_add(
                Duration::try_from_secs_f64(cfg.replan_timeout_s).unwrap_or(Duration::MAX),
            ));
            self.command(ctx, Component::AutoMove, Command::Replan)
                .await?;
        } else if t == cfg.replan_outcomes[0] {
            self.replan_deadline = None;
            self.behaviour(ctx, "auto_move");
        } else if t == cfg.replan_outcomes[1] {
            self.replan_deadline = None;
            self.command(ctx, Component::AutoMove, Command::Suspend)
                .await?;
            if let Some(goal) = goal {
                self.recovery(ctx, "contour_tracking");
                self.behaviour(ctx, "contour_tracking");
                self.command(ctx, Component::ContourTracking, Command::Go(goal))
                    .await?;
            }
        } else if cfg
            .events
            .get("path_clear")
            .is_some_and(|ts| ts.iter().any(|x| x == t))
        {
            // The handback: the planner has a path again.
            self.next_check = None;
            self.command(ctx, Component::ContourTracking, Command::Cancel)
                .await?;
            self.recovery(ctx, "handback");
            self.behaviour(ctx, "auto_move");
            self.command(ctx, Component::AutoMove, Command::Resume)
                .await?;
        } else if cfg.goal_transitions.iter().any(|g| g == t) {
            self.goal_done(true, ctx).await?;
        }
        if let Some(learned) = fired.learned {
            tracing::info!(actor = %ctx.path(), ?learned, "learned rates");
            let (at, rates) = (ctx.now().as_secs_f64(), self.er.rates());
            self.report(|r| r.learned.push((at, fired.transition.clone(), rates)));
            self.persist();
            match self.er.indices() {
                Ok(ix) => {
                    tracing::info!(actor = %ctx.path(), indices = ?ix, "performance indices");
                    self.report(|r| r.indices = ix);
                }
                Err(e) => tracing::warn!(actor = %ctx.path(), error = %e, "indices"),
            }
        }
        Ok(())
    }

    /// The component asked for a switch or a map update did not take it:
    /// for the net, ContourTracking's goal is unreachable, and the map
    /// update is done (AutoMove takes over with the map as it is).
    async fn not_accepted(&mut self, why: &str, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let Some((component, _)) = self.awaiting.take() else {
            return Ok(());
        };
        let event = if component == crate::tree::paths::AUTO_MAPPING {
            ComponentEvent::AutoMappingDone
        } else {
            let goal = self.goal.as_ref().map_or(0, |g| g.id);
            ComponentEvent::GoalUnreachable { goal }
        };
        tracing::warn!(
            actor = %ctx.path(),
            t = ctx.now().as_secs_f64(),
            component,
            why,
            taken_as = ?event,
            "a command was not accepted"
        );
        Box::pin(self.decide_on(event, ctx)).await
    }

    async fn goal_done(&mut self, reached: bool, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        if !reached && self.policy == Policy::Gspn {
            // The net has no transition for a goal given up: back to P0
            // for the next one, the environment places as they are.
            let marked = self.er.abandon_task();
            tracing::info!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), ?marked, "task given up");
        }
        self.awaiting = None;
        if let Some((tree, leaves)) = self.bt.as_mut() {
            tree.halt(leaves);
            let actions = leaves.take_actions();
            self.carry_out(actions, ctx).await?;
            if let Some((_, leaves)) = self.bt.as_mut() {
                *leaves = NavLeaves::new();
            }
        }
        if let Some(g) = self.goal.take() {
            self.report(|r| r.goal_reached.push((g.id, reached)));
            // Whoever was driving stands down.
            self.command(ctx, Component::ContourTracking, Command::Cancel)
                .await?;
            self.command(ctx, Component::AutoMove, Command::Cancel)
                .await?;
        }
        Ok(())
    }

    /// Saves the learned state atomically (a temporary file, then a rename).
    fn persist(&self) {
        let Some(path) = &self.state_file else { return };
        let state: PersistedState = self.er.state();
        let write = || -> std::io::Result<()> {
            let text = serde_json::to_string_pretty(&state).map_err(std::io::Error::other)?;
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)?;
            }
            let tmp = path.with_extension("json.tmp");
            std::fs::write(&tmp, text)?;
            std::fs::rename(&tmp, path)
        };
        if let Err(e) = write() {
            tracing::warn!(file = %path.display(), error = %e, "could not save the recoverer's state");
        }
    }

    async fn on_event(&mut self, e: ComponentEvent, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let arrived = std::time::Instant::now();
        let decides = matches!(
            e,
            ComponentEvent::NoPath { .. } | ComponentEvent::ReplanFailed { .. }
        );
        self.decide_on(e, ctx).await?;
        if decides {
            if self.outbox.is_empty() {
                let us = arrived.elapsed().as_secs_f64() * 1e6;
                self.report(|r| r.decision_latency_us.push(us));
            } else {
                // In lockstep the command leaves at this actor's end of
                // the tick: the latency runs until then.
                self.decided_at.get_or_insert(arrived);
            }
        }
        Ok(())
    }

    async fn decide_on(
        &mut self,
        e: ComponentEvent,
        ctx: &Context<TreeMsg>,
    ) -> Result<(), Failure> {
        let now = ctx.now().as_secs_f64();
        if let ComponentEvent::Restarted { component } = &e {
            return self.recommand(component, ctx).await;
        }
        match &e {
            ComponentEvent::Accepted { component }
                if self.awaiting.as_ref().is_some_and(|a| &a.0 == component) =>
            {
                self.awaiting = None;
                return Ok(());
            }
            ComponentEvent::Fault { component, reason }
                if self.awaiting.as_ref().is_some_and(|a| &a.0 == component) =>
            {
                let why = format!("refused: {reason}");
                return self.not_accepted(&why, ctx).await;
            }
            _ => {}
        }
        if self.policy == Policy::Bt {
            if let Some((_, leaves)) = self.bt.as_mut() {
                leaves.on_event(&e);
            }
            return Ok(());
        }
        if self.policy == Policy::None {
            match e {
                ComponentEvent::GoalReached { .. } => self.goal_done(true, ctx).await?,
                ComponentEvent::NoPath { .. } | ComponentEvent::ReplanFailed { .. } => {
                    self.goal_done(false, ctx).await?
                }
                _ => {}
            }
            return Ok(());
        }
        match self.er.on_event(&e, now) {
            Some(fired) => self.act(fired, ctx).await?,
            None => {
                tracing::debug!(actor = %ctx.path(), event = ?e, marking = ?self.er.marked(), "event does not apply");
                match e {
                    // A goal reached while mapping: the map update ends.
                    ComponentEvent::GoalReached { .. } if self.mapping() => {
                        self.goal_done(true, ctx).await?;
                        self.command(ctx, Component::AutoMapping, Command::FinishMapping)
                            .await?;
                    }
                    ComponentEvent::GoalUnreachable { .. } => self.goal_done(false, ctx).await?,
                    _ => {}
                }
            }
        }
        Ok(())
    }

    fn mapping(&self) -> bool {
        self.decision_marked(2)
    }

    /// True if the place decision `i` (AutoMove, ContourTracking,
    /// AutoMapping) puts a token in is marked: that behaviour is on.
    fn decision_marked(&self, i: usize) -> bool {
        self.er
            .config()
            .decisions
            .get(i)
            .is_some_and(|t| self.output_marked(t))
    }

    /// True if transition `t`'s first output place is marked.
    fn output_marked(&self, t: &str) -> bool {
        self.er
            .net()
            .transition_index(t)
            .and_then(|i| self.er.net().transitions[i].outputs.first().copied())
            .is_some_and(|a| self.er.marking()[a.place] > 0)
    }

    /// A component was restarted and has forgotten its task: tell it
    /// again what the live marking says it is doing. AutoMove in P1 drives
    /// to the goal again; in P4 (stopped for a replan) it is given the goal
    /// and asked for the replan again; suspended (ContourTracking or
    /// AutoMapping has the robot) it stays idle. ContourTracking in P2 and
    /// AutoMapping in P3 are started again. A restarted PathPlanner may
    /// have taken AutoMove's pending request down with it: AutoMove, if it
    /// is driving (P1) or replanning (P4), is told to plan again.
    async fn recommand(&mut self, component: &str, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        if component == crate::tree::paths::LOCALIZER {
            if let Some(mut p) = self.last_pose {
                // Time has passed since that estimate: start less sure.
                p.covariance *= 4.0;
                let sent = vec![format!("Localizer SetPose {:?}", p.pose)];
                tracing::info!(actor = %ctx.path(), component, pose = ?p.pose, "a restarted Localizer starts from the last estimate");
                self.command(ctx, Component::Localizer, Command::SetPose(p))
                    .await?;
                let t = ctx.now().as_secs_f64();
                self.report(|r| r.resumed.push((t, component.to_string(), sent)));
            }
            return Ok(());
        }
        let Some(goal) = self.goal.clone() else {
            tracing::info!(actor = %ctx.path(), component, "restarted with no task to resume");
            let t = ctx.now().as_secs_f64();
            self.report(|r| r.resumed.push((t, component.to_string(), Vec::new())));
            return Ok(());
        };
        let replanning = replan_asked(self.er.config()).any(|t| self.output_marked(t));
        let gspn = self.policy == Policy::Gspn;
        let commands: Vec<(Component, Command)> = match component {
            crate::tree::paths::AUTO_MOVE if !gspn => {
                vec![(Component::AutoMove, Command::Go(goal))]
            }
            crate::tree::paths::AUTO_MOVE if replanning => vec![
                (Component::AutoMove, Command::Go(goal)),
                (Component::AutoMove, Command::Replan),
            ],
            crate::tree::paths::AUTO_MOVE if self.decision_marked(0) => {
                vec![(Component::AutoMove, Command::Go(goal))]
            }
            // ContourTracking drives, and AutoMove is asked whether it has a
            // path again (the handback): it must hold the goal, suspended.
            crate::tree::paths::AUTO_MOVE
                if gspn && self.decision_marked(1) && self.er.config().handback_period_s > 0.0 =>
            {
                vec![
                    (Component::AutoMove, Command::Go(goal)),
                    (Component::AutoMove, Command::Suspend),
                ]
            }
            // A plan AutoMove awaits may have been lost with the planner
            // (the request it crashed on): AutoMove, holding its lockstep
            // tick for the reply, asks the fresh planner again.
            crate::tree::paths::PATH_PLANNER if gspn && replanning => {
                vec![(Component::AutoMove, Command::Replan)]
            }
            crate::tree::paths::PATH_PLANNER if !gspn || self.decision_marked(0) => {
                vec![(Component::AutoMove, Command::Resume)]
            }
            crate::tree::paths::CONTOUR_TRACKING if gspn && self.decision_marked(1) => {
                vec![(Component::ContourTracking, Command::Go(goal))]
            }
            crate::tree::paths::AUTO_MAPPING if gspn && self.decision_marked(2) => {
                vec![(Component::AutoMapping, Command::StartMapping)]
            }
            _ => Vec::new(),
        };
        tracing::info!(
            actor = %ctx.path(),
            t = ctx.now().as_secs_f64(),
            component,
            marking = ?self.er.marked(),
            commands = ?commands,
            "re-commanding a restarted component from the live marking"
        );
        let (t, sent) = (
            ctx.now().as_secs_f64(),
            commands
                .iter()
                .map(|(to, c)| format!("{to:?} {c:?}"))
                .collect(),
        );
        self.report(|r| r.resumed.push((t, component.to_string(), sent)));
        // A restarted planner is answered at once: AutoMove may be holding
        // the tick for the reply it lost, and the tick's end would not come.
        let now = component == crate::tree::paths::PATH_PLANNER;
        for (to, c) in commands {
            if now {
                tracing::info!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), ?to, command = ?c, "decision");
                send_command(ctx, to, c).await?;
            } else {
                self.command(ctx, to, c).await?;
            }
        }
        Ok(())
    }

    /// While ContourTracking drives a goal, asks AutoMove every
    /// `handback_period_s` whether the planner has a path again; its
    /// `PathClear` fires the handback (`path_clear`).
    async fn check_path_if_due(
        &mut self,
        t: Duration,
        ctx: &Context<TreeMsg>,
    ) -> Result<(), Failure> {
        let period = self.er.config().handback_period_s;
        let tracking = self.policy == Policy::Gspn
            && self.goal.is_some()
            && self.decision_marked(1)
            && period > 0.0;
        if !tracking {
            self.next_check = None;
            return Ok(());
        }
        let every = Duration::try_from_secs_f64(period).unwrap_or(Duration::MAX);
        match self.next_check {
            None => self.next_check = Some(t.saturating_add(every)),
            Some(at) if t >= at => {
                self.next_check = Some(t.saturating_add(every));
                self.command(ctx, Component::AutoMove, Command::CheckPath)
                    .await?;
            }
            Some(_) => {}
        }
        Ok(())
    }

    /// The end of a tick: timeouts, then the next decision.
    async fn end_of_tick(&mut self, t: Duration, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let now = t.as_secs_f64();
        if self.replan_deadline.is_some_and(|d| t >= d) {
            self.replan_deadline = None;
            let failed = self.er.config().replan_outcomes[1].clone();
            tracing::warn!(actor = %ctx.path(), "the replan did not answer in time: taken as failed");
            if let Some(f) = self.er.fire_named(&failed, now) {
                self.act(f, ctx).await?;
            }
        }
        if self.awaiting.as_ref().is_some_and(|a| t >= a.1) {
            let why = format!("no answer within {} s", self.er.config().command_timeout_s);
            self.not_accepted(&why, ctx).await?;
        }
        self.check_path_if_due(t, ctx).await?;
        if self.goal.is_none() && !self.mapping() {
            match self.goals.pop_front() {
                Some(g) => {
                    self.goal = Some(g.clone());
                    match self.policy {
                        Policy::Gspn => {
                            if let Some(f) = self.er.decide(now) {
                                self.act(f, ctx).await?;
                            }
                        }
                        Policy::None => {
                            self.behaviour(ctx, "auto_move");
                            self.command(ctx, Component::AutoMove, Command::Go(g))
                                .await?;
                        }
                        Policy::Bt => {
                            self.behaviour(ctx, "auto_move");
                            if let Some((_, leaves)) = self.bt.as_mut() {
                                leaves.start(g);
                            }
                        }
                    }
                }
                None => self.report(|r| r.finished = true),
            }
        }
        self.tick_tree(now, ctx).await?;
        self.report(|r| {
            r.rates_after = self.er.rates();
            r.marking = self.er.marked();
        });
        self.flush(ctx).await?;
        if let Some(sink) = &self.tick {
            sink.done(t);
        }
        Ok(())
    }
}

/// The transitions that stop AutoMove and ask for a replan: those of a
/// blocked path, and of no path.
fn replan_asked(cfg: &crate::error_recoverer::RecoveryConfig) -> impl Iterator<Item = &String> {
    ["no_path", "path_blocked"]
        .into_iter()
        .filter_map(|e| cfg.events.get(e))
        .flatten()
}

async fn send_command(ctx: &Context<TreeMsg>, to: Component, c: Command) -> Result<(), Failure> {
    match ctx.send(TreeMsg::Command(to, c)).await {
        Ok(()) => Ok(()),
        Err(runtime::TellError::Stopping { .. } | runtime::TellError::Closed { .. }) => Ok(()),
        Err(e) => Err(Failure::new(e)),
    }
}

impl Actor for RecovererActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Event(e) => self.on_event(e, ctx).await?,
            TreeMsg::EndOfTick(t) => self.end_of_tick(t, ctx).await?,
            TreeMsg::MapsUpdated(m) => self.report(|r| r.object_map = Some(m.objects)),
            TreeMsg::Pose(p) => {
                self.last_pose = Some(p);
                // In real time there is no end of the tick: the poses
                // keep the handback's clock.
                if self.tick.is_none() {
                    self.check_path_if_due(p.stamp, ctx).await?;
                }
                let c = p.covariance;
                let (pos, th) = ((0.5 * (c[(0, 0)] + c[(1, 1)])).sqrt(), c[(2, 2)].sqrt());
                if pos.is_finite() && th.is_finite() {
                    let t = p.stamp.as_secs_f64();
                    self.report(|r| {
                        r.pose_std_sums.0 += pos;
                        r.pose_std_sums.1 += th;
                        r.pose_std_sums.2 += 1;
                        r.pose_std.push((t, pos, th));
                    });
                }
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
