//! The PathPlanner's shell. Not a tick participant: it is asked, and the
//! asker (AutoMove) holds its tick until the reply comes, so a plan costs
//! no simulated time and the run stays deterministic.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use interfaces::maps::GridMap;
use interfaces::tree::{DynamicObstacles, NoPath, PlanReply, PlanRequest, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::path_planner::{Costmap, PathPlanner};

/// The PathPlanner as an actor. The static costmap is built once per grid
/// map, off the runtime's workers; each request stamps the Mapper's latest
/// dynamic obstacles onto it and searches on the blocking pool within the
/// configured deadline. A search past its deadline is answered
/// [`NoPath::TimedOut`].
#[derive(Debug)]
pub struct PathPlannerActor {
    planner: Arc<Mutex<PathPlanner>>,
    grid: Arc<GridMap>,
    base: Option<Arc<Costmap>>,
    obstacles: Arc<DynamicObstacles>,
}

impl PathPlannerActor {
    /// A shell around `planner`, planning on `grid`.
    pub fn new(planner: PathPlanner, grid: Arc<GridMap>) -> Self {
        Self {
            planner: Arc::new(Mutex::new(planner)),
            grid,
            base: None,
            obstacles: Arc::default(),
        }
    }

    fn deadline(&self) -> Duration {
        let ms = self.planner.lock().map_or(2000, |p| p.config().deadline_ms);
        Duration::from_millis(ms)
    }

    async fn build_base(&mut self, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let grid = Arc::clone(&self.grid);
        let inflation = self
            .planner
            .lock()
            .map_err(|_| Failure::new("the planner's lock is poisoned"))?
            .config()
            .inflation();
        let map = ctx
            .blocking(move || Costmap::build(&grid, None, &inflation))
            .await?;
        self.base = Some(Arc::new(map));
        Ok(())
    }

    async fn plan(&mut self, req: PlanRequest, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        if self.base.is_none() {
            self.build_base(ctx).await?;
        }
        let Some(base) = self.base.clone() else {
            return Err(Failure::new("no costmap"));
        };
        let (planner, obstacles) = (Arc::clone(&self.planner), Arc::clone(&self.obstacles));
        let work = move || {
            let mut planner = planner.lock().unwrap_or_else(|e| e.into_inner());
            let inflation = planner.config().dynamic_inflation();
            let map = base.with_obstacles(&obstacles.cells, &inflation);
            planner.plan(&map, req.start, req.goal).map(|p| p.path)
        };
        // A panic in the search is this actor's failure; only a search past
        // its (wall-clock) deadline is an answer.
        let result = match tokio::time::timeout(self.deadline(), ctx.blocking(work)).await {
            Ok(done) => done?,
            Err(_) => Err(NoPath::TimedOut),
        };
        super::send(
            ctx,
            TreeMsg::PlanReply(Arc::new(PlanReply { id: req.id, result })),
        )
        .await
    }
}

impl Actor for PathPlannerActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn started(&mut self, ctx: &mut Context<TreeMsg>) -> Result<(), Failure> {
        self.build_base(ctx).await
    }

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::PlanRequest(req) => self.plan(req, ctx).await?,
            TreeMsg::Obstacles(o) => self.obstacles = o,
            TreeMsg::MapsUpdated(m) => {
                self.grid = m.grid;
                self.base = None;
                self.obstacles = Arc::default();
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
