//! The PathPlanner's shell. Not a tick participant: it is asked, and the
//! asker (AutoMove) holds its tick until the reply comes, so a plan costs
//! no simulated time and the run stays deterministic.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use interfaces::maps::GridMap;
use interfaces::tree::{DynamicObstacles, NoPath, PlanReply, PlanRequest, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::path_planner::{Costmap, PathPlanner};

/// The most points of a request's `avoid` taken: AutoMove keeps 32; a
/// request of millions must not cost a rebuild of the map per point.
const AVOID_MAX: usize = 256;

/// The PathPlanner as an actor. The static costmap is built once per grid
/// map, off the runtime's workers; each request stamps the Mapper's latest
/// dynamic obstacles onto it and searches on the blocking pool within the
/// configured deadline.
///
/// Every request is answered, since its asker may be holding a lockstep
/// tick for the reply:
///
/// - a search past its deadline stops there (the search reads the clock
///   as it goes) and is answered [`NoPath::TimedOut`];
/// - a search that panics is answered [`NoPath::Unavailable`], and then
///   this actor fails (and is restarted): a panic is a bug, not an answer,
///   but the asker must not wait for ever on it.
#[derive(Debug)]
pub struct PathPlannerActor {
    planner: Arc<Mutex<PathPlanner>>,
    grid: Arc<GridMap>,
    base: Option<Arc<Costmap>>,
    obstacles: Arc<DynamicObstacles>,
    /// The configured deadline, read once: a timed-out search still holds
    /// the planner's lock until it notices, and a worker thread must never
    /// wait on that lock.
    deadline: Duration,
}

impl PathPlannerActor {
    /// A shell around `planner`, planning on `grid`.
    pub fn new(planner: PathPlanner, grid: Arc<GridMap>) -> Self {
        let deadline = Duration::from_millis(planner.config().deadline_ms);
        Self {
            planner: Arc::new(Mutex::new(planner)),
            grid,
            base: None,
            obstacles: Arc::default(),
            deadline,
        }
    }

    async fn build_base(&mut self, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let (grid, planner) = (Arc::clone(&self.grid), Arc::clone(&self.planner));
        // The lock is taken on the blocking pool, never on a worker.
        let map = ctx
            .blocking(move || {
                let mut planner = planner.lock().unwrap_or_else(|e| e.into_inner());
                let map = Costmap::build(&grid, None, &planner.config().inflation());
                planner.prepare(&map);
                map
            })
            .await?;
        self.base = Some(Arc::new(map));
        Ok(())
    }

    async fn reply(
        &self,
        ctx: &Context<TreeMsg>,
        id: u64,
        result: Result<interfaces::messages::Path, NoPath>,
    ) -> Result<(), Failure> {
        super::send(ctx, TreeMsg::PlanReply(Arc::new(PlanReply { id, result }))).await
    }

    async fn plan(&mut self, req: PlanRequest, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        if self.base.is_none() {
            if let Err(failure) = self.build_base(ctx).await {
                self.reply(ctx, req.id, Err(NoPath::Unavailable)).await?;
                return Err(failure);
            }
        }
        let Some(base) = self.base.clone() else {
            self.reply(ctx, req.id, Err(NoPath::Unavailable)).await?;
            return Err(Failure::new("no costmap"));
        };
        let (planner, obstacles) = (Arc::clone(&self.planner), Arc::clone(&self.obstacles));
        // Where the asker found its way blocked: walls, with the Mapper's
        // still things.
        let mut still = obstacles.cells.clone();
        still.extend(
            req.avoid
                .iter()
                .take(AVOID_MAX)
                .filter_map(|&(x, y)| self.grid.world_to_cell(x, y)),
        );
        // `None` for a deadline too far to express: no deadline.
        let at = Instant::now().checked_add(self.deadline);
        let work = move || {
            let mut planner = planner.lock().unwrap_or_else(|e| e.into_inner());
            planner
                .plan_among(&base, &still, &obstacles.people, req.start, req.goal, at)
                .map(|p| p.path)
        };
        // The search stops itself at its deadline; this wait is the
        // backstop, for work that does not reach the search's clock (a
        // costmap being stamped, a thread the pool started late).
        let backstop = self.deadline.saturating_mul(2);
        match tokio::time::timeout(backstop, ctx.blocking(work)).await {
            Ok(Ok(result)) => self.reply(ctx, req.id, result).await,
            Ok(Err(failure)) => {
                self.reply(ctx, req.id, Err(NoPath::Unavailable)).await?;
                Err(failure)
            }
            Err(_) => self.reply(ctx, req.id, Err(NoPath::TimedOut)).await,
        }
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
                if let Err(e) = m.grid.validate() {
                    super::refuse_grid(ctx, &e).await?;
                    return Ok(Flow::Continue);
                }
                self.grid = m.grid;
                self.base = None;
                self.obstacles = Arc::default();
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
