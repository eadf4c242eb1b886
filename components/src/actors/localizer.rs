//! The Localizer's shell. Stage 0: it needs nothing of this tick from any
//! other component, and everything after it needs its pose.

use std::time::Duration;

use interfaces::geometry::Pose2D;
use interfaces::tree::{PoseEstimate, Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::localizer::EkfLocalizer;

/// The Localizer as an actor: predicts with odometry, corrects with each
/// detection, and publishes its estimate once per tick (in real time, after
/// each odometry message).
#[derive(Debug)]
pub struct LocalizerActor {
    filter: EkfLocalizer,
    last_odometry: Option<Pose2D>,
    tick: Tick,
}

impl LocalizerActor {
    /// A shell around `filter`.
    pub fn new(filter: EkfLocalizer, tick: Tick) -> Self {
        Self {
            filter,
            last_odometry: None,
            tick,
        }
    }

    fn estimate(&self, stamp: Duration) -> TreeMsg {
        TreeMsg::Pose(PoseEstimate {
            stamp,
            pose: self.filter.pose(),
            covariance: self.filter.covariance(),
        })
    }
}

impl Actor for LocalizerActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Odometry(o) => {
                let p = o.pose;
                if p.x.is_finite() && p.y.is_finite() && p.theta.is_finite() {
                    if let Some(prev) = self.last_odometry {
                        self.filter.predict(prev.inverse().compose(&p));
                    }
                    self.last_odometry = Some(p);
                }
                if self.tick.is_none() {
                    super::send(ctx, self.estimate(o.stamp)).await?;
                }
            }
            TreeMsg::Detections(d) => {
                for object in &d.objects {
                    self.filter.correct(object);
                }
            }
            TreeMsg::MapsUpdated(m) => self.filter.set_map((*m.objects).clone()),
            TreeMsg::EndOfTick(t) => {
                super::send(ctx, self.estimate(t)).await?;
                super::done(&self.tick, t);
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
