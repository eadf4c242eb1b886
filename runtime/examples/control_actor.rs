//! A supervisor that acts: the mobile supervisor's control actor gathers
//! AutoMove's events, passes the error-related ones up to the root (where
//! the error recovery supervisor would decide), and carries out the
//! decision on its own children. Routers are built by child name, so a
//! misspelt name fails the start instead of dropping messages at run time.
//!
//! `cargo run -p runtime --example control_actor`

use std::time::Duration;

use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Message, Route, RouteFrom, SupervisorSpec,
    System,
};

#[derive(Debug)]
enum Msg {
    /// An event reported to "my supervisor".
    NoPath,
    /// A decision carried out by the mobile supervisor.
    Suspend,
}

impl Message for Msg {}

/// AutoMove: reports the planner's "no path" and obeys `Suspend`.
struct AutoMove;

impl Actor for AutoMove {
    type Routed = Msg;
    type Msg = Msg;
    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        // Pretend the first plan failed: one call emits to the supervisor.
        ctx.emit(Msg::NoPath).await.map_err(Failure::new)
    }
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::Suspend = msg {
            println!("{}: suspended, robot stopped", ctx.path());
        }
        Ok(Flow::Continue)
    }
}

/// The mobile supervisor's logic.
struct MobileControl;

impl Actor for MobileControl {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::NoPath => {
                println!(
                    "{}: AutoMove has no path; telling the recoverer",
                    ctx.path()
                );
                ctx.emit(Msg::NoPath).await.map_err(Failure::new)?;
            }
            Msg::Suspend => ctx.send(Msg::Suspend).await.map_err(Failure::new)?,
        }
        Ok(Flow::Continue)
    }
}

/// Stands in for the error recovery supervisor: decides to suspend.
struct RecoveryControl;

impl Actor for RecoveryControl {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        if let Msg::NoPath = msg {
            println!("{}: decided: suspend AutoMove", ctx.path());
            ctx.send(Msg::Suspend).await.map_err(Failure::new)?;
        }
        Ok(Flow::Continue)
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mobile = SupervisorSpec::new("mobile")
        .control(8, || MobileControl)
        .child(ChildSpec::worker("auto_move", 8, || AutoMove))
        .routes(|names| {
            let auto_move = names.child("auto_move")?;
            Ok(move |_: &Msg, from: RouteFrom| match from {
                RouteFrom::Parent => Route::Control,
                RouteFrom::Control => auto_move,
                RouteFrom::Child(_) => Route::Drop,
            })
        });
    let root = SupervisorSpec::new("root")
        .control(8, || RecoveryControl)
        .child(ChildSpec::supervisor(mobile))
        .routes(|names| {
            let mobile = names.child("mobile")?;
            Ok(move |_: &Msg, _from: RouteFrom| mobile)
        });
    let sys = System::start(root, Clock::realtime()).await?;
    tokio::time::sleep(Duration::from_millis(100)).await;
    sys.shutdown().await?;
    Ok(())
}
