//! The lockstep bridge between the simulator thread and the actor tree:
//! the sensor drivers of Fig. 3 for a simulated robot.
//!
//! Each tick the bridge advances the lockstep clock, hands each sensor
//! frame to the participants that consume it, then an end-of-tick marker to
//! every participant, and waits until *each* participant has said it is done
//! with the tick (the controller says so by sending the tick's velocity
//! command). Only then does the simulator integrate. Because the wait is
//! for every named participant, not for a count of replies, a tick ends
//! when all its consumers have finished with it, however many worker
//! threads the runtime has: determinism does not rest on a current-thread
//! runtime.
//!
//! It sits in the launcher because it joins two crates that must not know
//! each other: `sim_backend` (free of the runtime) and `runtime` (free of
//! robots). A real robot replaces the simulator side; the participants'
//! side stays as it is.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::Duration;

use interfaces::geometry::{Pose2D, Twist};
use interfaces::messages::{Detections, LaserScan, Odometry};
use interfaces::tree::TreeMsg;
use runtime::clock::{handshake, HandshakeError, LockstepDriver, ReplyPort, SimSide};
use runtime::{Actor, Addr, Context, Failure, Flow, Message};
use sim_backend::{Command, Frames, Pacing, Simulator, Trajectory};

/// The tree's messages for what the simulator publishes.
pub trait SensorMessages: Message + Sized {
    /// A lidar sweep.
    fn scan(scan: LaserScan) -> Self;
    /// An odometry reading.
    fn odometry(odometry: Odometry) -> Self;
    /// A camera frame's detections.
    fn detections(detections: Detections) -> Self;
    /// The bumper: the robot is pressed against this (`wall`,
    /// `object <id>`, `person <id>`).
    fn bumper(what: String) -> Self;
    /// Every frame of the tick at this time has been sent.
    fn end_of_tick(t: Duration) -> Self;
}

/// Which frames a participant consumes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Consumes {
    /// Lidar sweeps.
    pub scan: bool,
    /// Odometry.
    pub odometry: bool,
    /// Camera detections.
    pub detections: bool,
    /// The bumper, on the ticks it is pressed.
    pub bumper: bool,
}

/// An actor that takes part in every tick.
pub struct Participant<M> {
    /// Its mailbox.
    pub addr: Addr<M>,
    /// What it is sent.
    pub consumes: Consumes,
    /// Its stage: it is sent the end of the tick once every participant of
    /// the earlier stages is done with the tick.
    pub stage: usize,
}

/// What a participant tells the bridge about a tick.
#[derive(Debug, Clone)]
pub enum TickReply {
    /// This participant is done with the tick.
    Done {
        /// Its path.
        who: String,
    },
    /// The tick's velocity command; the controller is done with the tick.
    Command {
        /// The controller's path.
        who: String,
        /// The command.
        command: Command,
    },
}

/// A participant's end of the handshake: cloneable, handed to the actor
/// through its configuration.
#[derive(Debug, Clone)]
pub struct TickPort {
    port: ReplyPort<TickReply>,
    who: String,
}

impl TickPort {
    /// This participant is done with tick `t`.
    pub fn done(&self, t: Duration) {
        self.port.reply(
            t,
            TickReply::Done {
                who: self.who.clone(),
            },
        );
    }

    /// The controller's command for tick `t` (it is done with the tick too).
    pub fn command(&self, t: Duration, command: Command) {
        self.port.reply(
            t,
            TickReply::Command {
                who: self.who.clone(),
                command,
            },
        );
    }
}

/// Why a tick could not be completed.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// Publishing failed, or the actors are gone.
    #[error(transparent)]
    Handshake(#[from] HandshakeError),
    /// Some participants did not finish the tick within the deadline.
    #[error("tick at {tick:?}: no word within the deadline from {missing:?}")]
    Missing {
        /// The tick.
        tick: Duration,
        /// Who never said it was done.
        missing: Vec<String>,
    },
    /// Every participant finished the tick, but none sent a command.
    #[error("tick at {0:?}: every participant was done, but none sent a velocity command")]
    NoCommand(Duration),
    /// The bridge has no participants: nobody could ever send a command.
    #[error("the bridge has no participants")]
    NoParticipants,
}

/// The simulator's end of the bridge.
pub struct LockstepBridge<M> {
    side: SimSide<TickReply>,
    port: ReplyPort<TickReply>,
    participants: Vec<Participant<M>>,
}

impl<M: SensorMessages> LockstepBridge<M> {
    /// A bridge on the lockstep clock `driver`; a tick may take `deadline`
    /// of wall time before it is an error.
    pub fn new(driver: LockstepDriver, deadline: Duration) -> Self {
        let (side, port) = handshake(driver, deadline);
        Self {
            side,
            port,
            participants: Vec::new(),
        }
    }

    /// The port for the participant at `path`, to put in its configuration
    /// before the tree starts.
    pub fn port_for(&self, path: &str) -> TickPort {
        TickPort {
            port: self.port.clone(),
            who: path.to_string(),
        }
    }

    /// Adds a participant in the first stage (once the tree runs and its
    /// address exists).
    pub fn participant(&mut self, addr: Addr<M>, consumes: Consumes) {
        self.participant_in_stage(addr, consumes, 0);
    }

    /// Adds a participant in `stage`. Frames go to every participant at the
    /// start of the tick; the end of the tick goes to stage 0, then, once
    /// all of stage 0 is done, to stage 1, and so on. What a participant
    /// sends before saying it is done is therefore in a later stage's
    /// mailbox before that stage's end of tick: the ObjectRecognizer, in
    /// stage 1, places the tick's detections with the Localizer's pose of
    /// the same tick.
    pub fn participant_in_stage(&mut self, addr: Addr<M>, consumes: Consumes, stage: usize) {
        self.participants.push(Participant {
            addr,
            consumes,
            stage,
        });
    }

    /// One tick: publish `frames`, wait for every participant, return the
    /// command. The simulator's thread drives it with `rt.block_on`: on a
    /// current-thread runtime the actors then run on that thread while it
    /// waits, and no tick hands over between threads; on a multi-thread
    /// one they run on its workers.
    ///
    /// A tick waits at most the bridge's deadline (`Duration::MAX`: for
    /// ever, for debugging); with no participants it fails at once. The
    /// deadline is a tokio timer: drive the step on a runtime built with
    /// `enable_time` (or `enable_all`).
    pub async fn step(&mut self, frames: &Frames) -> Result<Command, BridgeError> {
        if self.participants.is_empty() {
            return Err(BridgeError::NoParticipants);
        }
        let t = frames.stamp;
        // The stages that have participants, in order: a stage number is
        // any usize, and counting up to it (to usize::MAX, say) would spin.
        let stages: BTreeSet<usize> = self.participants.iter().map(|p| p.stage).collect();
        let first_stage = stages.first().copied().unwrap_or(0);
        let mut command = None;
        let tick = self.side.begin(t);
        for stage in stages {
            let mut waiting: BTreeSet<&str> = self
                .participants
                .iter()
                .filter(|p| p.stage == stage)
                .map(|p| p.addr.path())
                .collect();
            if stage == first_stage {
                self.publish_frames(&tick, frames).await?;
            }
            for p in self.participants.iter().filter(|p| p.stage == stage) {
                tick.deliver_async(&p.addr, M::end_of_tick(t)).await?;
            }
            let result = self
                .side
                .replies(&tick, |reply| {
                    let who = match reply {
                        TickReply::Done { who } => who,
                        TickReply::Command { who, command: c } => {
                            command = Some(c);
                            who
                        }
                    };
                    waiting.remove(who.as_str());
                    waiting.is_empty()
                })
                .await;
            match result {
                Ok(()) => {}
                Err(HandshakeError::MissingReplies { .. }) => {
                    return Err(BridgeError::Missing {
                        tick: t,
                        missing: waiting.iter().map(|s| s.to_string()).collect(),
                    })
                }
                Err(e) => return Err(e.into()),
            }
        }
        command.ok_or(BridgeError::NoCommand(t))
    }

    /// Sends each participant the frames it consumes.
    async fn publish_frames(
        &self,
        tick: &runtime::clock::Tick,
        frames: &Frames,
    ) -> Result<(), HandshakeError> {
        for p in &self.participants {
            if p.consumes.odometry {
                if let Some(o) = &frames.odometry {
                    tick.deliver_async(&p.addr, M::odometry(o.clone())).await?;
                }
            }
            if p.consumes.scan {
                if let Some(s) = &frames.scan {
                    tick.deliver_async(&p.addr, M::scan(s.clone())).await?;
                }
            }
            if p.consumes.detections {
                if let Some(d) = &frames.detections {
                    tick.deliver_async(&p.addr, M::detections(d.clone()))
                        .await?;
                }
            }
            if p.consumes.bumper {
                if let Some(what) = &frames.bumped {
                    tick.deliver_async(&p.addr, M::bumper(what.clone())).await?;
                }
            }
        }
        Ok(())
    }

    /// Runs `sim` in lockstep with the tree, driven on `rt`, until `until`
    /// (simulated), or until a tick fails; returns the trajectory so far
    /// and the error.
    pub fn run(
        &mut self,
        rt: &tokio::runtime::Runtime,
        sim: &mut Simulator,
        until: Duration,
    ) -> (Trajectory, Option<BridgeError>) {
        let mut failure = None;
        let traj = sim_backend::run(sim, Pacing::Lockstep, until, |frames| {
            match rt.block_on(self.step(frames)) {
                Ok(c) => Some(c),
                Err(e) => {
                    failure = Some(e);
                    None
                }
            }
        });
        (traj, failure)
    }
}

impl interfaces::tree::TickSink for TickPort {
    fn done(&self, t: Duration) {
        TickPort::done(self, t);
    }

    fn command(&self, t: Duration, twist: Twist, estimate: Option<Pose2D>) {
        TickPort::command(self, t, Command { twist, estimate });
    }
}

impl SensorMessages for TreeMsg {
    fn scan(scan: LaserScan) -> Self {
        TreeMsg::Scan(Arc::new(scan))
    }
    fn odometry(odometry: Odometry) -> Self {
        TreeMsg::Odometry(odometry)
    }
    fn detections(detections: Detections) -> Self {
        TreeMsg::Detections(Arc::new(detections))
    }
    fn bumper(what: String) -> Self {
        TreeMsg::Bumper(what)
    }
    fn end_of_tick(t: Duration) -> Self {
        TreeMsg::EndOfTick(t)
    }
}

/// The base of a simulated robot: the last stage of every tick. It takes
/// the velocity commands the controllers route to it and hands the tick's
/// command to the simulator, with the localizer's estimate for the record.
///
/// Like a real base's command timeout (Nav2's velocity smoother, a motor
/// driver's watchdog), a tick whose controllers sent nothing stops the
/// robot: a command is never carried over from an earlier tick.
#[derive(Debug)]
pub struct Base {
    port: TickPort,
    twist: Option<(Duration, Twist)>,
    estimate: Option<Pose2D>,
}

impl Base {
    /// A base that answers the bridge on `port`.
    pub fn new(port: TickPort) -> Self {
        Self {
            port,
            twist: None,
            estimate: None,
        }
    }
}

impl Actor for Base {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, _ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Velocity(v) => self.twist = Some((v.stamp, v.twist)),
            TreeMsg::Pose(p) => self.estimate = Some(p.pose),
            TreeMsg::EndOfTick(t) => {
                let twist = match self.twist {
                    Some((stamp, twist)) if stamp == t => twist,
                    _ => Twist::default(),
                };
                self.port.command(
                    t,
                    Command {
                        twist,
                        estimate: self.estimate,
                    },
                );
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
