//! Request and reply inside the tree: AutoMove asks the PathPlanner for a
//! path through their supervisor's router, and awaits the typed reply with a
//! timeout. No correlation ids: the reply port travels in the request.
//!
//! `cargo run -p runtime --example ask_in_tree`

use std::time::Duration;

use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Message, Reply, RouteFrom, SupervisorSpec,
    System,
};

#[derive(Debug)]
enum Msg {
    /// Go to a goal cell.
    Goal(u32),
    /// A plan request, answered with the cells of the path (or none).
    Plan(u32, Reply<Option<Vec<u32>>>),
}

impl Message for Msg {}

struct PathPlanner;

impl Actor for PathPlanner {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Plan(goal, reply) = msg {
            // Odd goals are blocked in this toy world.
            reply.send((goal % 2 == 0).then(|| (0..=goal).collect()));
        }
        Ok(Flow::Continue)
    }
}

struct AutoMove;

impl Actor for AutoMove {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Goal(goal) = msg {
            match ctx
                .ask(|r| Msg::Plan(goal, r), Duration::from_millis(200))
                .await
            {
                Ok(Some(path)) => println!("goal {goal}: following {path:?}"),
                Ok(None) => println!("goal {goal}: no path (the event for t11)"),
                Err(e) => println!("goal {goal}: the planner did not answer: {e}"),
            }
        }
        Ok(Flow::Continue)
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mobile = SupervisorSpec::new("mobile")
        .child(ChildSpec::worker("path_planner", 8, || PathPlanner))
        .child(ChildSpec::worker("auto_move", 8, || AutoMove))
        .routes(|names| {
            let planner = names.child("path_planner")?;
            Ok(move |m: &Msg, _from: RouteFrom| match m {
                Msg::Plan(..) => planner,
                Msg::Goal(_) => runtime::Route::Drop,
            })
        });
    let sys = System::start(mobile, Clock::realtime()).await?;
    let auto_move = sys.addr("/mobile/auto_move").ok_or("no auto_move")?;
    for goal in [4, 7] {
        auto_move.tell(Msg::Goal(goal)).await?;
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    sys.shutdown().await?;
    Ok(())
}
