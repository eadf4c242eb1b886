//! The simulator on its own OS thread drives an actor system in lockstep
//! through the launcher's bridge: frames go into the mailboxes of the
//! actors that consume them, each says when it is done with the tick, the
//! controller's command comes back, and only then does the simulator
//! integrate. Run twice on a multi-threaded runtime, the trajectory is
//! bit-identical.

use std::sync::mpsc;
use std::time::Duration;

use interfaces::geometry::Twist;
use interfaces::messages::{Detections, LaserScan, Odometry};
use petrinav::bridge::{Consumes, LockstepBridge, SensorMessages, TickPort};
use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Message, Route, RouteFrom, SupervisorSpec,
    System,
};
use sim_backend::{Command, Simulator};

#[derive(Debug)]
enum Msg {
    Scan(LaserScan),
    Odom(Odometry),
    Seen(Detections),
    /// How many objects the camera saw this tick, from the counter.
    Count(Duration, usize),
    /// The bumper is pressed.
    Bumped(String),
    /// Every frame for this tick has been sent.
    EndOfTick(Duration),
}

impl Message for Msg {
    fn kind(&self) -> &'static str {
        match self {
            Msg::Scan(_) => "Scan",
            Msg::Odom(_) => "Odom",
            Msg::Seen(_) => "Seen",
            Msg::Count(..) => "Count",
            Msg::Bumped(_) => "Bumped",
            Msg::EndOfTick(_) => "EndOfTick",
        }
    }
}

impl SensorMessages for Msg {
    fn scan(scan: LaserScan) -> Self {
        Msg::Scan(scan)
    }
    fn odometry(odometry: Odometry) -> Self {
        Msg::Odom(odometry)
    }
    fn detections(detections: Detections) -> Self {
        Msg::Seen(detections)
    }
    fn end_of_tick(t: Duration) -> Self {
        Msg::EndOfTick(t)
    }
    fn bumper(what: String) -> Self {
        Msg::Bumped(what)
    }
}

/// Counts what the camera sees and tells the controller, then says it is
/// done: a second participant, on another worker thread.
struct Counter {
    port: TickPort,
    seen: usize,
}

impl Actor for Counter {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Seen(d) => self.seen = d.objects.len(),
            Msg::EndOfTick(t) => {
                ctx.send(Msg::Count(t, self.seen))
                    .await
                    .map_err(Failure::new)?;
                self.port.done(t);
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

/// Drives forward and turns away from what the lidar sees ahead. Knows
/// nothing of the simulator: it sees scans and odometry, as on a robot.
struct Reactive {
    port: TickPort,
    twist: Twist,
    last_odometry: Option<Duration>,
    /// The counter's count, and the tick it is for.
    objects: Option<(Duration, usize)>,
    /// The tick whose end has come, waiting for its count.
    ended: Option<Duration>,
}

impl Reactive {
    /// Commands tick `t` once both its end and its count are in, in
    /// whichever order the two threads delivered them.
    fn command_when_ready(&mut self) {
        let (Some(t), Some((counted, n))) = (self.ended, self.objects) else {
            return;
        };
        if counted != t {
            return;
        }
        // Slower where the camera sees landmarks.
        let mut twist = self.twist;
        if n > 0 {
            twist.linear *= 0.8;
        }
        self.port.command(
            t,
            Command {
                twist,
                estimate: None,
            },
        );
        self.ended = None;
    }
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
            Msg::Count(t, n) => {
                self.objects = Some((t, n));
                self.command_when_ready();
            }
            Msg::Seen(_) => {}
            // Back off what the bumper touched; people get more room.
            Msg::Bumped(what) => {
                self.twist = Twist {
                    linear: if what.starts_with("person") {
                        -0.3
                    } else {
                        -0.2
                    },
                    angular: 0.5,
                }
            }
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
                self.ended = Some(t);
                self.command_when_ready();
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
    let mut bridge = LockstepBridge::<Msg>::new(driver, Duration::from_secs(10));
    let (controller_port, counter_port) = (
        bridge.port_for("/root/controller"),
        bridge.port_for("/root/counter"),
    );
    let (addr_tx, addr_rx) = mpsc::channel();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let actors = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_time()
            .build()
            .unwrap();
        rt.block_on(async move {
            let spec = SupervisorSpec::new("root")
                .child(ChildSpec::worker("controller", 16, move || Reactive {
                    port: controller_port.clone(),
                    twist: Twist::default(),
                    last_odometry: None,
                    objects: None,
                    ended: None,
                }))
                .child(ChildSpec::worker("counter", 16, move || Counter {
                    port: counter_port.clone(),
                    seen: 0,
                }))
                .routes(|names| {
                    let controller = names.child("controller")?;
                    Ok(move |m: &Msg, _from: RouteFrom| match m {
                        Msg::Count(..) => controller,
                        _ => Route::Drop,
                    })
                });
            let sys = System::start(spec, clock).await.unwrap();
            let addrs = (
                sys.addr("/root/controller").unwrap(),
                sys.addr("/root/counter").unwrap(),
            );
            addr_tx.send(addrs).unwrap();
            let _ = stop_rx.await;
            let dead = sys.dead_letters();
            sys.shutdown().await.unwrap();
            dead
        })
    });
    let (controller, counter) = addr_rx.recv().unwrap();
    // Two participants on two worker threads: the tick ends only when both
    // are done, and the controller waits for the count of its own tick, so
    // the run does not depend on which thread runs first.
    bridge.participant(
        counter,
        Consumes {
            detections: true,
            ..Consumes::default()
        },
    );
    bridge.participant(
        controller,
        Consumes {
            scan: true,
            odometry: true,
            bumper: true,
            ..Consumes::default()
        },
    );
    // This thread is the simulator's own; the actors run on the other
    // thread's runtime, and this one only drives the bridge's waits.
    let sim_rt = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .unwrap();
    let (traj, failure) = bridge.run(&sim_rt, &mut sim, Duration::from_secs(30));
    assert!(failure.is_none(), "{failure:?}");
    stop_tx.send(()).unwrap();
    let dead = actors.join().unwrap();
    assert!(dead.is_empty(), "{dead:?}");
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

/// Takes frames and never says it is done.
struct Silent;

impl Actor for Silent {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, _msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        Ok(Flow::Continue)
    }
}

#[test]
fn a_participant_that_never_finishes_a_tick_is_named_not_waited_for() {
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config/scenarios/path_blocking.toml");
    let mut sim = Simulator::load(&scenario, None).unwrap();
    let (clock, driver) = Clock::lockstep();
    let mut bridge = LockstepBridge::<Msg>::new(driver, Duration::from_millis(200));
    let port = bridge.port_for("/root/controller");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_time()
        .build()
        .unwrap();
    let sys = rt.block_on(async {
        let spec = SupervisorSpec::new("root")
            .child(ChildSpec::worker("controller", 16, move || Reactive {
                port: port.clone(),
                twist: Twist::default(),
                last_odometry: None,
                // No counter here: the controller has its count already.
                objects: Some((Duration::ZERO, 0)),
                ended: None,
            }))
            .child(ChildSpec::worker("silent", 16, || Silent));
        System::start(spec, clock).await.unwrap()
    });
    for path in ["/root/controller", "/root/silent"] {
        bridge.participant(
            sys.addr(path).unwrap(),
            Consumes {
                scan: true,
                odometry: true,
                ..Consumes::default()
            },
        );
    }
    let t0 = std::time::Instant::now();
    let (_, failure) = bridge.run(&rt, &mut sim, Duration::from_secs(30));
    assert!(t0.elapsed() < Duration::from_secs(2));
    let failure = failure.expect("the first tick cannot complete");
    assert!(
        failure.to_string().contains("[\"/root/silent\"]"),
        "{failure}"
    );
    rt.block_on(sys.shutdown()).unwrap();
}

/// Commands a slow drive each tick, once the tick's odometry is in.
struct Steady {
    port: TickPort,
    odometry: Option<Duration>,
}

impl Actor for Steady {
    type Routed = Msg;
    type Msg = Msg;
    async fn handle(&mut self, msg: Msg, _ctx: &mut Context<Msg>) -> Result<Flow, Failure> {
        match msg {
            Msg::Odom(o) => self.odometry = Some(o.stamp),
            Msg::EndOfTick(t) => {
                if self.odometry != Some(t) {
                    return Err(Failure::new(format!(
                        "no odometry for tick {t:?}: {:?}",
                        self.odometry
                    )));
                }
                self.port.command(
                    t,
                    Command {
                        twist: Twist {
                            linear: 0.2,
                            angular: 0.0,
                        },
                        estimate: None,
                    },
                );
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

#[test]
fn a_bridge_whose_only_stage_is_late_or_huge_still_sends_the_frames_and_ends_its_ticks() {
    for stage in [3, usize::MAX] {
        let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("config/scenarios/path_blocking.toml");
        let mut sim = Simulator::load(&scenario, None).unwrap();
        let (clock, driver) = Clock::lockstep();
        let mut bridge = LockstepBridge::<Msg>::new(driver, Duration::from_secs(2));
        let port = bridge.port_for("/root/controller");
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_time()
            .build()
            .unwrap();
        let sys = rt.block_on(async {
            let spec =
                SupervisorSpec::new("root").child(ChildSpec::worker("controller", 16, move || {
                    Steady {
                        port: port.clone(),
                        odometry: None,
                    }
                }));
            System::start(spec, clock).await.unwrap()
        });
        bridge.participant_in_stage(
            sys.addr("/root/controller").unwrap(),
            Consumes {
                odometry: true,
                ..Consumes::default()
            },
            stage,
        );
        let t0 = std::time::Instant::now();
        // Frames went out only with a stage 0, so a bridge without one sent
        // none; and the stages were counted from 0 up to the last, so
        // usize::MAX spun for ever.
        let (traj, failure) = bridge.run(&rt, &mut sim, Duration::from_secs(1));
        assert!(failure.is_none(), "stage {stage}: {failure:?}");
        assert_eq!(traj.rows.len(), 21, "stage {stage}");
        assert!(t0.elapsed() < Duration::from_secs(5), "stage {stage}");
        let dead = rt.block_on(async { sys.dead_letters() });
        assert!(dead.is_empty(), "stage {stage}: {dead:?}");
        rt.block_on(sys.shutdown()).unwrap();
    }
}
