//! The simulator on its own OS thread drives an actor system in lockstep
//! through the runtime's tick handshake: frames go into a controller's
//! mailbox, its command comes back over crossbeam, and only then does the
//! simulator integrate. Run twice, the trajectory is bit-identical.

use std::sync::mpsc;
use std::time::Duration;

use interfaces::geometry::Twist;
use interfaces::messages::{LaserScan, Odometry};
use runtime::clock::{handshake, ReplyPort};
use runtime::{Actor, ChildSpec, Clock, Context, Failure, Flow, Message, SupervisorSpec, System};
use sim_backend::{Command, Pacing, Simulator};

#[derive(Debug)]
enum Msg {
    Scan(LaserScan),
    Odom(Odometry),
    /// Every frame for this tick has been sent.
    EndOfTick(Duration),
}

impl Message for Msg {
    fn kind(&self) -> &'static str {
        match self {
            Msg::Scan(_) => "Scan",
            Msg::Odom(_) => "Odom",
            Msg::EndOfTick(_) => "EndOfTick",
        }
    }
}

/// Drives forward and turns away from what the lidar sees ahead. Knows
/// nothing of the simulator: it sees scans and odometry, as on a robot.
struct Reactive {
    port: ReplyPort<Twist>,
    twist: Twist,
    last_odometry: Option<Duration>,
}

impl Actor for Reactive {
    type Routed = Msg;
    type Msg = Msg;

    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Scan(scan) => {
                let near = (0..scan.ranges.len())
                    .filter(|&i| scan.bearing(i).abs() < 0.5)
                    .map(|i| scan.ranges[i])
                    .filter(|r| r.is_finite())
                    .fold(f64::INFINITY, f64::min);
                self.twist = if near < 0.8 {
                    Twist {
                        linear: 0.0,
                        angular: 1.0,
                    }
                } else {
                    Twist {
                        linear: 0.7,
                        angular: 0.1,
                    }
                };
            }
            Msg::Odom(o) => self.last_odometry = Some(o.stamp),
            Msg::EndOfTick(t) => {
                // The actor's clock is the simulator's.
                if ctx.now() != t {
                    return Err(Failure::new(format!(
                        "clock at {:?} for tick {t:?}",
                        ctx.now()
                    )));
                }
                // Odometry runs at the control rate: this tick's came first.
                if self.last_odometry != Some(t) {
                    return Err(Failure::new(format!(
                        "odometry {:?} at tick {t:?}",
                        self.last_odometry
                    )));
                }
                self.port.reply(t, self.twist);
            }
        }
        Ok(Flow::Continue)
    }
}

fn run_once() -> Vec<u64> {
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/scenarios/path_blocking.toml");
    let mut sim = Simulator::load(&scenario, None).unwrap();
    let (clock, driver) = Clock::lockstep();
    let (side, port) = handshake::<Twist>(driver, Duration::from_secs(10));
    let (addr_tx, addr_rx) = mpsc::channel();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let actors = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .unwrap();
        rt.block_on(async move {
            let spec =
                SupervisorSpec::new("root").child(ChildSpec::worker("controller", 16, move || {
                    Reactive {
                        port: port.clone(),
                        twist: Twist::default(),
                        last_odometry: None,
                    }
                }));
            let sys = System::start(spec, clock).await.unwrap();
            addr_tx.send(sys.addr("/root/controller").unwrap()).unwrap();
            let _ = stop_rx.await;
            let dead = sys.dead_letters();
            sys.shutdown().await.unwrap();
            dead
        })
    });
    let controller = addr_rx.recv().unwrap();
    // This thread is the simulator's own.
    let traj = sim_backend::run(
        &mut sim,
        Pacing::Lockstep,
        Duration::from_secs(30),
        |frames| {
            let replies = side
                .step(
                    frames.stamp,
                    |tick| {
                        if let Some(s) = &frames.scan {
                            tick.deliver(&controller, Msg::Scan(s.clone()))?;
                        }
                        if let Some(o) = &frames.odometry {
                            tick.deliver(&controller, Msg::Odom(o.clone()))?;
                        }
                        tick.deliver(&controller, Msg::EndOfTick(tick.time()))
                    },
                    1,
                )
                .unwrap();
            Some(Command {
                twist: replies[0],
                estimate: None,
            })
        },
    );
    stop_tx.send(()).unwrap();
    let dead = actors.join().unwrap();
    assert!(dead.is_empty(), "{dead:?}");
    // 30 s at 20 Hz, and the state after the last step.
    assert_eq!(traj.rows.len(), 601);
    let moved = traj
        .rows
        .last()
        .unwrap()
        .truth
        .distance(&traj.rows[0].truth);
    assert!(moved > 1.0, "the controller never drove the robot: {moved}");
    traj.rows
        .iter()
        .flat_map(|r| {
            [
                r.truth.x.to_bits(),
                r.truth.y.to_bits(),
                r.truth.theta.to_bits(),
            ]
        })
        .collect()
}

#[test]
fn simulator_thread_drives_actors_in_lockstep_and_repeats_exactly() {
    let a = run_once();
    let b = run_once();
    assert_eq!(a, b);
}
