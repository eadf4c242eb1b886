//! The Mapper's shell. Stage 1: it integrates the tick's sweep from the
//! Localizer's pose of the same tick.

use std::sync::Arc;
use std::time::Duration;

use interfaces::messages::LaserScan;
use interfaces::tree::{Command, DynamicObstacles, PoseEstimate, Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::mapper::Mapper;

/// The Mapper as an actor: each sweep is integrated from the latest pose
/// estimate, and the dynamic obstacles are published after it.
#[derive(Debug)]
pub struct MapperActor {
    mapper: Mapper,
    pose: Option<PoseEstimate>,
    scan: Option<Arc<LaserScan>>,
    tick: Tick,
}

impl MapperActor {
    /// A shell around `mapper`.
    pub fn new(mapper: Mapper, tick: Tick) -> Self {
        Self {
            mapper,
            pose: None,
            scan: None,
            tick,
        }
    }

    async fn integrate(&mut self, t: Duration, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let (Some(scan), Some(pose)) = (self.scan.take(), self.pose) else {
            return Ok(());
        };
        let now = super::seconds(t);
        self.mapper.integrate(&scan, pose.pose, now);
        let cells = self.mapper.dynamic_obstacles(now);
        super::send(
            ctx,
            TreeMsg::Obstacles(Arc::new(DynamicObstacles { stamp: t, cells })),
        )
        .await
    }
}

impl Actor for MapperActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Scan(s) => {
                let stamp = s.stamp;
                self.scan = Some(s);
                if self.tick.is_none() {
                    self.integrate(stamp, ctx).await?;
                }
            }
            TreeMsg::Pose(p) => self.pose = Some(p),
            TreeMsg::Command(_, Command::ClearMap) => {
                tracing::info!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), "probability map cleared");
                self.mapper.clear();
            }
            TreeMsg::MapsUpdated(m) => {
                // A new grid's distance transform is heavy work (0.2 s for
                // Nav2's 2000 × 2000 benchmark map, 1.3 s at 6000 × 6000):
                // off the workers.
                let config = *self.mapper.config();
                match ctx.blocking(move || Mapper::new(&m.grid, config)).await? {
                    Ok(mapper) => self.mapper = mapper,
                    Err(e) => super::refuse_grid(ctx, &e).await?,
                }
            }
            TreeMsg::EndOfTick(t) => {
                self.integrate(t, ctx).await?;
                super::done(&self.tick, t);
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
