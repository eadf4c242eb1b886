//! `petrinav logs`: reads a run's `log.jsonl` (tracing's JSON lines) and
//! prints the events that pass the filters, or the timeline of GSPN
//! firings and behaviour switches.
//!
//! Simulated time comes from an event's `t` or `at` field; an event
//! without one takes the last time seen before it, so `--since` and
//! `--until` cut the whole log at simulated instants.

use std::io::{BufRead, Write};
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use serde_json::Value;

/// Levels, least severe first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, ValueEnum)]
pub(crate) enum Level {
    /// Every handled message.
    Trace,
    /// Debugging detail.
    Debug,
    /// Decisions, firings, behaviours.
    Info,
    /// Restarts, timeouts, refused input.
    Warn,
    /// Escalations and failures.
    Error,
}

impl Level {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "TRACE" => Self::Trace,
            "DEBUG" => Self::Debug,
            "INFO" => Self::Info,
            "WARN" => Self::Warn,
            "ERROR" => Self::Error,
            _ => return None,
        })
    }
}

/// Arguments of `petrinav logs`.
#[derive(Debug, Args)]
pub(crate) struct LogsArgs {
    /// The JSON-lines log (`out/log.jsonl` of `petrinav run`).
    file: PathBuf,
    /// Only events of this actor and those under it (`/root/mobile`).
    #[arg(long)]
    actor: Option<String>,
    /// Only events at this level or more severe.
    #[arg(long, value_enum)]
    level: Option<Level>,
    /// Only events with this message (`fired`, `decision`, `behaviour`,
    /// `no path`, ...).
    #[arg(long)]
    event: Option<String>,
    /// Only events at or after this simulated time, seconds.
    #[arg(long)]
    since: Option<f64>,
    /// Only events at or before this simulated time, seconds.
    #[arg(long)]
    until: Option<f64>,
    /// Prints the timeline of GSPN firings and behaviour switches instead
    /// of the events.
    #[arg(long)]
    timeline: bool,
}

/// One event of the log, as read.
struct Event {
    t: Option<f64>,
    level: Level,
    actor: String,
    message: String,
    fields: serde_json::Map<String, Value>,
}

fn read_event(v: &Value, last_t: Option<f64>) -> Option<Event> {
    let fields = v.get("fields")?.as_object()?.clone();
    let level = Level::parse(v.get("level")?.as_str()?)?;
    let t = ["t", "at"]
        .iter()
        .find_map(|k| fields.get(*k).and_then(Value::as_f64))
        .or(last_t);
    let actor = fields
        .get("actor")
        .and_then(Value::as_str)
        .or_else(|| v.get("span")?.get("path")?.as_str())
        .unwrap_or("")
        .to_string();
    let message = fields
        .get("message")
        .and_then(Value::as_str)
        .unwrap_or("")
        .to_string();
    Some(Event {
        t,
        level,
        actor,
        message,
        fields,
    })
}

impl LogsArgs {
    fn keeps(&self, e: &Event) -> bool {
        let under = |a: &str| {
            self.actor.as_deref().is_none_or(|p| {
                let p = p.trim_end_matches('/');
                a == p || a.starts_with(&format!("{p}/"))
            })
        };
        let in_time = |t: Option<f64>| match (t, self.since, self.until) {
            (_, None, None) => true,
            (None, _, _) => false,
            (Some(t), s, u) => s.is_none_or(|s| t >= s) && u.is_none_or(|u| t <= u),
        };
        under(&e.actor)
            && self.level.is_none_or(|l| e.level >= l)
            && self.event.as_deref().is_none_or(|k| e.message == k)
            && in_time(e.t)
    }
}

fn time(t: Option<f64>) -> String {
    t.map_or_else(|| "      -  ".to_string(), |t| format!("{t:8.2} s"))
}

pub(crate) fn run(a: LogsArgs) -> Result<()> {
    for (flag, v) in [("--since", a.since), ("--until", a.until)] {
        if v.is_some_and(|v| !v.is_finite()) {
            bail!(
                "{flag} must be a time in seconds, got {v:?}",
                v = v.unwrap_or_default()
            );
        }
    }
    if let (Some(s), Some(u)) = (a.since, a.until) {
        if s > u {
            bail!("--since {s} is after --until {u}: no event can be in between");
        }
    }
    let file =
        std::fs::File::open(&a.file).with_context(|| format!("opening {}", a.file.display()))?;
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::new(stdout.lock());
    let mut last_t = None;
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.with_context(|| format!("{}: line {}", a.file.display(), i + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let v: Value = serde_json::from_str(&line).with_context(|| {
            format!(
                "{}: line {}: expected one JSON object per line (tracing's JSON format)",
                a.file.display(),
                i + 1
            )
        })?;
        let Some(e) = read_event(&v, last_t) else {
            bail!(
                "{}: line {}: expected a tracing event with `level` and `fields`",
                a.file.display(),
                i + 1
            );
        };
        last_t = e.t;
        if !a.keeps(&e) {
            continue;
        }
        let field = |k: &str| {
            e.fields
                .get(k)
                .and_then(Value::as_str)
                .unwrap_or("")
                .to_string()
        };
        if a.timeline {
            match e.message.as_str() {
                "fired" => writeln!(
                    w,
                    "{}  fire {:<4} -> {}",
                    time(e.t),
                    field("transition"),
                    field("marking")
                )?,
                "behaviour" => writeln!(w, "{}  behaviour {}", time(e.t), field("behavior"))?,
                _ => {}
            }
            continue;
        }
        let rest: Vec<String> = e
            .fields
            .iter()
            .filter(|(k, _)| !matches!(k.as_str(), "message" | "actor" | "t" | "at"))
            .map(|(k, v)| match v.as_str() {
                Some(s) => format!("{k}={s}"),
                None => format!("{k}={v}"),
            })
            .collect();
        writeln!(
            w,
            "{}  {:<5} {:<32} {}  {}",
            time(e.t),
            format!("{:?}", e.level).to_uppercase(),
            e.actor,
            e.message,
            rest.join(" ")
        )?;
    }
    w.flush()?;
    Ok(())
}
