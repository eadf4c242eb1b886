//! Timers on the clock: a 20 Hz control loop and a replan timeout, with no
//! sleeping inside a handler. Runs in lockstep, so one second of simulated
//! time passes as fast as the machine allows.
//!
//! `cargo run -p runtime --example timers`

use std::time::Duration;

use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Message, SupervisorSpec, System, Timer,
};

#[derive(Debug)]
enum Msg {
    /// The control loop's tick.
    Control,
    /// No new path came in time.
    ReplanTimedOut,
    /// A new path arrived.
    PathArrived,
}

impl Message for Msg {}

struct AutoMove {
    ticks: u32,
    replan: Option<Timer>,
}

impl Actor for AutoMove {
    type Routed = Msg;
    type Msg = Msg;

    async fn started(&mut self, ctx: &mut Context<Msg>) -> Result<(), Failure> {
        ctx.interval(Duration::from_millis(50), || Msg::Control)?;
        // Ask for a replan and give it 300 ms of simulated time.
        self.replan = Some(ctx.send_after(Duration::from_millis(300), Msg::ReplanTimedOut));
        Ok(())
    }

    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Control => {
                self.ticks += 1;
                if self.ticks == 20 {
                    println!("20 control ticks by t = {:?}", ctx.now());
                }
            }
            Msg::ReplanTimedOut => println!("replan timed out at t = {:?}", ctx.now()),
            Msg::PathArrived => {
                if let Some(t) = self.replan.take() {
                    t.cancel();
                    println!(
                        "path arrived at t = {:?}; replan timeout cancelled",
                        ctx.now()
                    );
                }
                // A fresh replan timeout, which this time nobody cancels.
                self.replan = Some(ctx.send_after(Duration::from_millis(300), Msg::ReplanTimedOut));
            }
        }
        Ok(Flow::Continue)
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (clock, driver) = Clock::lockstep();
    let spec = SupervisorSpec::new("root").child(ChildSpec::worker("auto_move", 16, || AutoMove {
        ticks: 0,
        replan: None,
    }));
    let sys = System::start(spec, clock).await?;
    let auto_move = sys.addr("/root/auto_move").ok_or("no auto_move")?;
    // The simulator's part: advance simulated time in 50 ms steps.
    for k in 1..=20u64 {
        if k == 3 {
            auto_move.tell(Msg::PathArrived).await?;
        }
        driver.advance_to(Duration::from_millis(50 * k));
        tokio::task::yield_now().await;
        tokio::task::yield_now().await;
    }
    sys.shutdown().await?;
    Ok(())
}
