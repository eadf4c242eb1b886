//! Counters per actor, and the one `init` that sets up tracing.
//!
//! Every actor runs inside an `actor` span whose `path` field is the actor's
//! path; every handled message is a `trace`-level event with its `kind`.
//! Restarts, escalations and dead letters are `warn`/`error` events.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

/// Live counters of one actor, updated without locks.
#[derive(Debug, Default)]
pub struct ActorStats {
    pub(crate) path: Arc<str>,
    pub(crate) capacity: usize,
    pub(crate) handled: AtomicU64,
    pub(crate) restarts: AtomicU64,
    pub(crate) high_water: AtomicUsize,
    pub(crate) dropped: AtomicU64,
    pub(crate) handling_ns: AtomicU64,
}

impl ActorStats {
    pub(crate) fn new(path: Arc<str>, capacity: usize) -> Self {
        Self {
            path,
            capacity,
            ..Self::default()
        }
    }

    /// The actor's path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Mailbox capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Messages handled, by every instance together.
    pub fn handled(&self) -> u64 {
        self.handled.load(Ordering::Relaxed)
    }

    /// Times the actor was restarted.
    pub fn restarts(&self) -> u64 {
        self.restarts.load(Ordering::Relaxed)
    }

    /// The most messages ever waiting in the mailbox at once.
    pub fn high_water(&self) -> usize {
        self.high_water.load(Ordering::Relaxed)
    }

    /// `try_tell`s refused because the mailbox was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Wall time spent in the handler, in total.
    pub fn handling_time(&self) -> std::time::Duration {
        std::time::Duration::from_nanos(self.handling_ns.load(Ordering::Relaxed))
    }
}

/// Where trace output goes.
#[derive(Debug, Clone)]
pub struct TelemetryConfig {
    /// The console's filter when `RUST_LOG` is unset, such as `warn`.
    pub default_filter: String,
    /// The trace files' filter when `RUST_LOG` is unset, such as `info`.
    pub file_filter: String,
    /// A pretty, human-readable console on stderr.
    pub console: bool,
    /// One JSON object per line, for tools.
    pub json_file: Option<PathBuf>,
    /// Chrome trace-event JSON that opens in Perfetto (ui.perfetto.dev).
    pub chrome_file: Option<PathBuf>,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        Self {
            default_filter: "info".into(),
            file_filter: "info".into(),
            console: true,
            json_file: None,
            chrome_file: None,
        }
    }
}

/// Keeps the trace files flushed; drop it at the end of `main`.
pub struct TelemetryGuard {
    _chrome: Option<tracing_chrome::FlushGuard>,
}

/// Why tracing could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    /// A trace file could not be created.
    #[error("cannot create trace file {path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// `RUST_LOG` or the default filter does not parse.
    #[error("bad log filter: {0}")]
    Filter(String),
    /// A global subscriber was already installed.
    #[error("tracing was already initialised")]
    AlreadySet,
}

fn create(path: &Path) -> Result<File, TelemetryError> {
    File::create(path).map_err(|source| TelemetryError::File {
        path: path.to_path_buf(),
        source,
    })
}

/// Installs the global subscriber with the outputs `cfg` asks for. `RUST_LOG`,
/// when set, filters every output; otherwise the console uses
/// `default_filter` and the files `file_filter`.
pub fn init(cfg: &TelemetryConfig) -> Result<TelemetryGuard, TelemetryError> {
    let rust_log = std::env::var("RUST_LOG").ok().filter(|s| !s.is_empty());
    let filter = |default: &str| {
        EnvFilter::try_new(rust_log.as_deref().unwrap_or(default))
            .map_err(|e| TelemetryError::Filter(e.to_string()))
    };
    let console = match cfg.console {
        true => Some(
            tracing_subscriber::fmt::layer()
                .pretty()
                .with_writer(std::io::stderr)
                .with_filter(filter(&cfg.default_filter)?),
        ),
        false => None,
    };
    let json = match &cfg.json_file {
        Some(p) => {
            let file = create(p)?;
            Some(
                tracing_subscriber::fmt::layer()
                    .json()
                    .with_current_span(true)
                    .with_span_list(true)
                    .with_writer(Arc::new(file))
                    .with_filter(filter(&cfg.file_filter)?),
            )
        }
        None => None,
    };
    let (chrome, guard) = match &cfg.chrome_file {
        Some(p) => {
            // Fail early with our own error if the file cannot be written.
            drop(create(p)?);
            let (layer, guard) = tracing_chrome::ChromeLayerBuilder::new()
                .file(p.clone())
                .include_args(true)
                .build();
            (
                Some(layer.with_filter(filter(&cfg.file_filter)?)),
                Some(guard),
            )
        }
        None => (None, None),
    };
    tracing_subscriber::registry()
        .with(console)
        .with(json)
        .with(chrome)
        .try_init()
        .map_err(|_| TelemetryError::AlreadySet)?;
    Ok(TelemetryGuard { _chrome: guard })
}
