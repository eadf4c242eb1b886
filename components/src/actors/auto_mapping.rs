//! AutoMapping's shell. Stage 0: it keeps its own pose (jointly with the
//! landmarks), from odometry and detections, and needs nothing of this tick
//! from another component.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use interfaces::maps::{GridMap, ObjectMap};
use interfaces::messages::ComponentEvent;
use interfaces::tree::{Command, MapsUpdated, PoseEstimate, Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::auto_mapping::{AutoMapping, AutoMappingConfig};

/// AutoMapping as an actor: idle until `StartMapping`, when it starts
/// EKF-SLAM from the Localizer's latest estimate and the maps it was given;
/// then every odometry step, detection and sweep goes in, and each of the
/// Localizer's estimates as a pose fix. `FinishMapping`
/// saves the maps (atomically, when a folder is set; a save that fails is a
/// `Fault` event, not a failure), publishes them to the tree as
/// `MapsUpdated` and emits `AutoMappingDone` (t10). `FinishMapping` without
/// a `StartMapping` does nothing, and a second `StartMapping` keeps the
/// map being built.
///
/// Each sweep's occupancy update runs on the blocking pool within
/// `deadline`: mapping must not stall the runtime's workers.
#[derive(Debug)]
pub struct AutoMappingActor {
    config: AutoMappingConfig,
    grid: Arc<GridMap>,
    objects: Arc<ObjectMap>,
    save_to: Option<PathBuf>,
    deadline: Duration,
    tick: Tick,
    slam: Option<Box<AutoMapping>>,
    pose: Option<PoseEstimate>,
    odometry: super::OdometryTrack,
    starting: bool,
}

impl AutoMappingActor {
    /// AutoMapping starting from `grid` and `objects`, saving into
    /// `save_to` when given.
    pub fn new(
        config: AutoMappingConfig,
        grid: Arc<GridMap>,
        objects: Arc<ObjectMap>,
        save_to: Option<PathBuf>,
        tick: Tick,
    ) -> Self {
        Self {
            config,
            grid,
            objects,
            save_to,
            deadline: Duration::from_secs(2),
            tick,
            slam: None,
            pose: None,
            odometry: super::OdometryTrack::default(),
            starting: false,
        }
    }

    /// True while mapping.
    pub fn mapping(&self) -> bool {
        self.slam.is_some()
    }

    /// Starts mapping; a start it cannot make is reported, not a failure
    /// (a restart would not give it a pose estimate either).
    async fn start(&mut self, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let started = match self.pose {
            None => Err("no pose estimate yet".to_string()),
            Some(p) => {
                AutoMapping::new(p.pose, p.covariance, &self.objects, &self.grid, self.config)
                    .map_err(|e| e.to_string())
            }
        };
        match started {
            Ok(slam) => {
                self.slam = Some(Box::new(slam));
                super::accepted(ctx).await
            }
            Err(reason) => {
                let component = ctx.path().to_string();
                super::emit(ctx, ComponentEvent::Fault { component, reason }).await
            }
        }
    }

    /// Publishes the maps built and saves them. A save that fails (a
    /// read-only or missing folder, a full disk, past its deadline) is
    /// reported as a `Fault` and is no failure of this actor: failing
    /// would restart it and throw the maps away, while they are good and
    /// the tree can use them now. The files on disk are either the old ones
    /// or the new ones, each written atomically.
    async fn finish(&mut self, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let slam = if self.config.background {
            match &self.slam {
                Some(s) => s.clone(),
                None => return Ok(()),
            }
        } else {
            match self.slam.take() {
                Some(s) => s,
                None => return Ok(()),
            }
        };
        let (grid, objects) = (Arc::new(slam.grid_map()), Arc::new(slam.object_map()));
        if let Some(dir) = self.save_to.clone() {
            let shown = dir.display().to_string();
            let saved = ctx
                .blocking_within(self.deadline, move || slam.save(&dir))
                .await;
            let reason = match saved {
                Ok(Ok(())) => None,
                Ok(Err(e)) => Some(format!("the maps were not saved: {e}")),
                Err(e) => Some(format!("the maps were not saved in {shown}: {e}")),
            };
            if let Some(reason) = reason {
                tracing::error!(actor = %ctx.path(), %reason);
                let component = ctx.path().to_string();
                super::emit(ctx, ComponentEvent::Fault { component, reason }).await?;
            }
        }
        self.grid = Arc::clone(&grid);
        self.objects = Arc::clone(&objects);
        super::send(ctx, TreeMsg::MapsUpdated(MapsUpdated { grid, objects })).await?;
        super::emit(ctx, ComponentEvent::AutoMappingDone).await
    }
}

impl Actor for AutoMappingActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            // Started from the pose of this actor's end of the tick: in
            // lockstep a command may come before the tick's pose.
            TreeMsg::Command(_, Command::StartMapping) if self.slam.is_none() => {
                if self.tick.is_some() {
                    self.starting = true;
                } else {
                    self.start(ctx).await?
                }
            }
            // Mapping already (in the background, or a second start).
            TreeMsg::Command(_, Command::StartMapping) => super::accepted(ctx).await?,
            TreeMsg::Command(_, Command::FinishMapping) => self.finish(ctx).await?,
            TreeMsg::Pose(p) => {
                self.pose = Some(p);
                if let Some(slam) = self.slam.as_mut() {
                    slam.observe_pose(p.pose, &p.covariance);
                }
            }
            TreeMsg::Odometry(o) => {
                if let (Some(delta), Some(slam)) =
                    (self.odometry.step(&o, ctx.path()), self.slam.as_mut())
                {
                    slam.predict(delta);
                }
            }
            TreeMsg::Detections(d) => {
                if let Some(slam) = self.slam.as_mut() {
                    for object in super::detections(&d, ctx.path()) {
                        slam.observe(object);
                    }
                }
            }
            TreeMsg::Scan(s) => {
                if let Some(mut slam) = self.slam.take() {
                    let slam = ctx
                        .blocking_within(self.deadline, move || {
                            slam.integrate_scan(&s);
                            slam
                        })
                        .await?;
                    self.slam = Some(slam);
                }
            }
            TreeMsg::MapsUpdated(m) if self.slam.is_none() || self.config.background => {
                self.grid = m.grid;
                self.objects = m.objects;
            }
            TreeMsg::EndOfTick(t) => {
                let background =
                    self.config.background && self.slam.is_none() && self.pose.is_some();
                if std::mem::take(&mut self.starting) || background {
                    self.start(ctx).await?;
                }
                super::done(&self.tick, t)
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
