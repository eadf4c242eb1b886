//! The Localizer's shell. Stage 0: it needs nothing of this tick from any
//! other component, and everything after it needs its pose.

use std::time::Duration;

use interfaces::geometry::Pose2D;
use interfaces::tree::{PoseEstimate, Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::localizer::mcl::MclLocalizer;
use crate::localizer::EkfLocalizer;

/// The filter behind the Localizer, chosen in config
/// (`[localization.localizer] kind`).
#[derive(Debug, Clone)]
pub enum Filter {
    /// The EKF on object landmarks: corrected by camera detections.
    Ekf(Box<EkfLocalizer>),
    /// Monte Carlo localisation: corrected by lidar sweeps.
    Mcl(Box<MclLocalizer>),
    /// Only while MCL's filter is on the blocking pool (a sweep, a new
    /// map): an instance whose sweep missed its deadline fails, and its
    /// replacement starts afresh.
    Idle,
}

impl Filter {
    fn estimate(&self) -> (Pose2D, nalgebra::Matrix3<f64>) {
        match self {
            Filter::Ekf(f) => (f.pose(), f.covariance()),
            Filter::Mcl(f) => f.estimate(),
            Filter::Idle => (Pose2D::default(), nalgebra::Matrix3::identity() * 1e6),
        }
    }

    fn predict(&mut self, delta: Pose2D) {
        match self {
            Filter::Ekf(f) => f.predict(delta),
            Filter::Mcl(f) => f.predict(delta),
            Filter::Idle => {}
        }
    }
}

/// The Localizer as an actor: predicts with odometry, corrects with what
/// its filter uses (detections or sweeps), and publishes its estimate once
/// per tick (in real time, after each odometry message).
#[derive(Debug)]
pub struct LocalizerActor {
    filter: Filter,
    odometry: super::OdometryTrack,
    tick: Tick,
    deadline: Duration,
}

impl LocalizerActor {
    /// A shell around `filter`.
    pub fn new(filter: Filter, tick: Tick) -> Self {
        Self {
            filter,
            odometry: super::OdometryTrack::default(),
            tick,
            deadline: Duration::from_secs(1),
        }
    }

    /// The wall time an MCL sweep may take on the blocking pool before this
    /// instance fails (1 s unless set); its replacement starts afresh.
    pub fn with_deadline(mut self, deadline: Duration) -> Self {
        self.deadline = deadline;
        self
    }

    fn estimate(&self, stamp: Duration) -> TreeMsg {
        let (pose, covariance) = self.filter.estimate();
        TreeMsg::Pose(PoseEstimate {
            stamp,
            pose,
            covariance,
        })
    }
}

impl Actor for LocalizerActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Odometry(o) => {
                if let Some(delta) = self.odometry.step(&o, ctx.path()) {
                    self.filter.predict(delta);
                }
                if self.tick.is_none() {
                    super::send(ctx, self.estimate(o.stamp)).await?;
                }
            }
            TreeMsg::Detections(d) => {
                if let Filter::Ekf(f) = &mut self.filter {
                    for object in super::detections(&d, ctx.path()) {
                        let outcome = f.correct(object);
                        tracing::debug!(actor = %ctx.path(), object = object.id, ?outcome, "landmark correction");
                    }
                }
            }
            TreeMsg::Scan(s) => {
                // A sweep the filter would skip (too little motion since
                // the last) is not worth the trip to the blocking pool.
                if matches!(&self.filter, Filter::Mcl(f) if f.scan_due()) {
                    // A particle filter's sweep is heavy work: off the
                    // workers, within a deadline. The filter travels to the
                    // blocking thread and back.
                    let placeholder = Filter::Idle;
                    if let Filter::Mcl(mut f) = std::mem::replace(&mut self.filter, placeholder) {
                        let f = ctx
                            .blocking_within(self.deadline, move || {
                                f.correct_scan(&s);
                                f
                            })
                            .await?;
                        self.filter = Filter::Mcl(f);
                    }
                }
            }
            TreeMsg::MapsUpdated(m) => match &mut self.filter {
                Filter::Ekf(f) => f.set_map((*m.objects).clone()),
                Filter::Mcl(_) => {
                    if let Err(e) = m.grid.validate() {
                        return super::refuse_grid(ctx, &e).await.map(|()| Flow::Continue);
                    }
                    // A new likelihood field is a distance transform of the
                    // whole grid (0.2 s for a 2000 × 2000 map, 2 s at
                    // 6000 × 6000): on the blocking pool, like a sweep.
                    if let Filter::Mcl(mut f) = std::mem::replace(&mut self.filter, Filter::Idle) {
                        let f = ctx
                            .blocking(move || f.set_map(&m.grid).map(|()| f))
                            .await?
                            .map_err(Failure::new)?;
                        self.filter = Filter::Mcl(f);
                    }
                }
                Filter::Idle => {}
            },
            TreeMsg::Command(_, interfaces::tree::Command::SetPose(p)) => {
                let ok = match &mut self.filter {
                    Filter::Ekf(f) => f.reset(p.pose, p.covariance),
                    Filter::Mcl(f) => f.reset(p.pose, p.covariance).is_ok(),
                    Filter::Idle => false,
                };
                if !ok {
                    let component = ctx.path().to_string();
                    let reason = format!("a pose to start from refused: {:?}", p.pose);
                    super::emit(ctx, interfaces::ComponentEvent::Fault { component, reason })
                        .await?;
                }
            }
            TreeMsg::EndOfTick(t) => {
                super::send(ctx, self.estimate(t)).await?;
                super::done(&self.tick, t);
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
