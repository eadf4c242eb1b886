//! `petrinav bench runtime`: a ping-pong routed through a supervisor against
//! the same ping-pong over a bare pair of tokio mpsc channels, in one run.
//!
//! Both variants run on the same two-worker tokio runtime, with the same
//! mailbox capacity and one message in flight. Every message carries the
//! instant it was sent, and its receiver records the one-way latency, so the
//! percentiles cover every message, not a sample. Figures are medians over
//! `--repeat` runs of each variant, alternated so that drift on a noisy
//! machine hits both alike.

use std::sync::mpsc as std_mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _, Result};
use clap::Args;
use runtime::{
    Actor, ChildSpec, Clock, Context, Failure, Flow, Message, Route, RouteFrom, SupervisorSpec,
    System,
};
use serde_json::json;

#[derive(Debug, Args)]
pub(crate) struct RuntimeBench {
    /// Messages per run (half pings, half pongs).
    #[arg(long, default_value_t = 1_000_000)]
    messages: u64,
    /// Runs of each variant; medians are reported.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Mailbox capacity of both variants.
    #[arg(long, default_value_t = 64)]
    capacity: usize,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Debug)]
enum Bench {
    Start,
    Ping(u64, Instant),
    Pong(u64, Instant),
}

impl Message for Bench {
    fn kind(&self) -> &'static str {
        match self {
            Bench::Start => "Start",
            Bench::Ping(..) => "Ping",
            Bench::Pong(..) => "Pong",
        }
    }
}

/// One variant's run: elapsed time and every one-way latency in ns.
struct RunResult {
    elapsed: Duration,
    latencies: Vec<u32>,
}

fn nanos(since: Instant) -> u32 {
    since.elapsed().as_nanos().min(u128::from(u32::MAX)) as u32
}

/// Sends pings and counts round trips; reports when done.
struct Pinger {
    rounds: u64,
    t0: Option<Instant>,
    latencies: Vec<u32>,
    done: std_mpsc::Sender<RunResult>,
}

impl Actor for Pinger {
    type Routed = Bench;
    type Msg = Bench;

    async fn handle(&mut self, msg: Bench, ctx: &mut Context<Bench>) -> Result<Flow, Failure> {
        match msg {
            Bench::Start => {
                self.t0 = Some(Instant::now());
                ctx.send(Bench::Ping(0, Instant::now()))
                    .await
                    .map_err(Failure::new)?;
            }
            Bench::Pong(n, sent) => {
                self.latencies.push(nanos(sent));
                if n + 1 < self.rounds {
                    ctx.send(Bench::Ping(n + 1, Instant::now()))
                        .await
                        .map_err(Failure::new)?;
                } else {
                    let elapsed = self.t0.map(|t| t.elapsed()).unwrap_or_default();
                    let latencies = std::mem::take(&mut self.latencies);
                    let _ = self.done.send(RunResult { elapsed, latencies });
                }
            }
            Bench::Ping(..) => return Err(Failure::new("the pinger got a ping")),
        }
        Ok(Flow::Continue)
    }
}

/// Answers pings; hands over its latencies when stopped.
struct Ponger {
    latencies: Vec<u32>,
    done: std_mpsc::Sender<Vec<u32>>,
}

impl Actor for Ponger {
    type Routed = Bench;
    type Msg = Bench;

    async fn handle(&mut self, msg: Bench, ctx: &mut Context<Bench>) -> Result<Flow, Failure> {
        if let Bench::Ping(n, sent) = msg {
            self.latencies.push(nanos(sent));
            ctx.send(Bench::Pong(n, Instant::now()))
                .await
                .map_err(Failure::new)?;
        }
        Ok(Flow::Continue)
    }

    async fn stopping(&mut self, _ctx: &mut Context<Bench>) {
        let _ = self.done.send(std::mem::take(&mut self.latencies));
    }
}

async fn routed(rounds: u64, capacity: usize) -> Result<RunResult> {
    let (done_tx, done_rx) = std_mpsc::channel();
    let (pong_tx, pong_rx) = std_mpsc::channel();
    let per_side = rounds as usize;
    let spec = SupervisorSpec::new("bench")
        .child(ChildSpec::worker("ping", capacity, move || Pinger {
            rounds,
            t0: None,
            latencies: Vec::with_capacity(per_side),
            done: done_tx.clone(),
        }))
        .child(ChildSpec::worker("pong", capacity, move || Ponger {
            latencies: Vec::with_capacity(per_side),
            done: pong_tx.clone(),
        }))
        .router(|m, from| match (m, from) {
            (Bench::Ping(..), RouteFrom::Child(0)) => Route::Child(1),
            (Bench::Pong(..), RouteFrom::Child(1)) => Route::Child(0),
            _ => Route::Drop,
        });
    let sys = System::start(spec, Clock::realtime())
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let ping = sys.addr("/bench/ping").context("no /bench/ping")?;
    ping.tell(Bench::Start)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut result = tokio::task::spawn_blocking(move || done_rx.recv())
        .await?
        .context("the pinger stopped before finishing")?;
    let dead = sys.dead_letters();
    if let Some(d) = dead.first() {
        bail!(
            "the routed ping-pong dropped messages, the first at {}: {}",
            d.path,
            d.reason
        );
    }
    sys.shutdown()
        .await
        .map_err(|e| anyhow::anyhow!("shutting the bench system down: {e}"))?;
    result.latencies.extend(
        pong_rx
            .recv_timeout(Duration::from_secs(10))
            .context("the ponger did not report")?,
    );
    if result.latencies.len() as u64 != 2 * rounds {
        bail!(
            "the routed ping-pong delivered {} of {} messages",
            result.latencies.len(),
            2 * rounds
        );
    }
    Ok(result)
}

async fn direct(rounds: u64, capacity: usize) -> Result<RunResult> {
    let (to_pong, mut pong_rx) = tokio::sync::mpsc::channel::<(u64, Instant)>(capacity);
    let (to_ping, mut ping_rx) = tokio::sync::mpsc::channel::<(u64, Instant)>(capacity);
    let per_side = rounds as usize;
    let ponger = tokio::spawn(async move {
        let mut lat = Vec::with_capacity(per_side);
        while let Some((n, sent)) = pong_rx.recv().await {
            lat.push(nanos(sent));
            if to_ping.send((n, Instant::now())).await.is_err() {
                break;
            }
        }
        lat
    });
    let pinger = tokio::spawn(async move {
        let mut lat = Vec::with_capacity(per_side);
        let t0 = Instant::now();
        let mut ok = to_pong.send((0, Instant::now())).await.is_ok();
        while ok {
            let Some((n, sent)) = ping_rx.recv().await else {
                break;
            };
            lat.push(nanos(sent));
            if n + 1 >= rounds {
                break;
            }
            ok = to_pong.send((n + 1, Instant::now())).await.is_ok();
        }
        (t0.elapsed(), lat)
    });
    let (elapsed, mut latencies) = pinger.await?;
    latencies.extend(ponger.await?);
    Ok(RunResult { elapsed, latencies })
}

fn percentile(sorted: &[u32], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    f64::from(sorted[i]) / 1000.0
}

struct Summary {
    msgs_per_s: f64,
    p50_us: f64,
    p99_us: f64,
}

fn summarize(r: &mut RunResult) -> Summary {
    r.latencies.sort_unstable();
    Summary {
        msgs_per_s: r.latencies.len() as f64 / r.elapsed.as_secs_f64(),
        p50_us: percentile(&r.latencies, 0.50),
        p99_us: percentile(&r.latencies, 0.99),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub(crate) fn run(b: &RuntimeBench) -> Result<()> {
    if b.messages < 2 || b.repeat == 0 {
        bail!("--messages must be at least 2 and --repeat at least 1");
    }
    let rounds = b.messages / 2;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let mut routed_runs = Vec::new();
    let mut direct_runs = Vec::new();
    rt.block_on(async {
        // One untimed warm-up of each, then alternate.
        routed(rounds.min(10_000), b.capacity).await?;
        direct(rounds.min(10_000), b.capacity).await?;
        for _ in 0..b.repeat {
            routed_runs.push(summarize(&mut routed(rounds, b.capacity).await?));
            direct_runs.push(summarize(&mut direct(rounds, b.capacity).await?));
        }
        anyhow::Ok(())
    })?;
    let med = |runs: &[Summary], f: fn(&Summary) -> f64| median(runs.iter().map(f).collect());
    let routed_tp = med(&routed_runs, |s| s.msgs_per_s);
    let direct_tp = med(&direct_runs, |s| s.msgs_per_s);
    let routed_p99 = med(&routed_runs, |s| s.p99_us);
    let direct_p99 = med(&direct_runs, |s| s.p99_us);
    let routed_p50 = med(&routed_runs, |s| s.p50_us);
    let direct_p50 = med(&direct_runs, |s| s.p50_us);
    let report = json!({
        "routed_msgs_per_s": routed_tp,
        "direct_msgs_per_s": direct_tp,
        "throughput_ratio": routed_tp / direct_tp,
        "routed_p99_us": routed_p99,
        "direct_p99_us": direct_p99,
        "latency_ratio_p99": routed_p99 / direct_p99,
        "routed_p50_us": routed_p50,
        "direct_p50_us": direct_p50,
        "messages": rounds * 2,
        "repeat": b.repeat,
        "capacity": b.capacity,
        "worker_threads": 2,
    });
    if b.json {
        println!("{report}");
    } else {
        println!(
            "ping-pong, {} messages × {} runs, 2 tokio workers, mailbox {}",
            rounds * 2,
            b.repeat,
            b.capacity
        );
        println!(
            "routed through supervisor: {:>10.0} msg/s  p50 {:>6.2} µs  p99 {:>6.2} µs",
            routed_tp, routed_p50, routed_p99
        );
        println!(
            "direct tokio mpsc:         {:>10.0} msg/s  p50 {:>6.2} µs  p99 {:>6.2} µs",
            direct_tp, direct_p50, direct_p99
        );
        println!(
            "routed/direct: throughput {:.2}  (goal ≥ 0.50), p99 latency {:.2}× (goal ≤ 3)",
            routed_tp / direct_tp,
            routed_p99 / direct_p99
        );
    }
    Ok(())
}
