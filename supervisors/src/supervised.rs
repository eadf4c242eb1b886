//! The wrapper every component of the tree runs in: it tells the
//! ErrorRecoverer when its component was restarted, and it can make the
//! component fail on purpose (the `[[faults]]` of a run's config).
//!
//! A restarted component is a fresh instance: the goal it was driving to,
//! the mapping it was doing, are gone. Its wrapper sends
//! [`ComponentEvent::Restarted`] up the tree, and the ErrorRecoverer tells
//! it again what the live marking says it should be doing.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use interfaces::messages::ComponentEvent;
use interfaces::tree::{Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};
use serde::Deserialize;

/// One injected failure: the actor at `actor` panics at `at_s`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// The actor's path, `/root/mobile/auto_move`.
    pub actor: String,
    /// When, simulated seconds: the first message it handles from then on
    /// (of the kind `during` names) makes it panic, once.
    pub at_s: f64,
    /// Which message it panics on.
    #[serde(default)]
    pub during: During,
}

/// The message an injected fault panics on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum During {
    /// A sensor frame, a command, a reply: anything but a tick's end.
    #[default]
    Message,
    /// A tick's end, before the component has said it is done with the
    /// tick.
    EndOfTick,
}

impl FaultSpec {
    /// Checks the time; the path is checked where the tree is known.
    pub fn check(&self) -> Result<(), String> {
        let max = crate::error_recoverer::MAX_SECONDS;
        if !(self.at_s.is_finite() && self.at_s >= 0.0 && self.at_s <= max) {
            return Err(format!(
                "[[faults]] for {}: `at_s` must be a time in seconds in [0, {max:e}], got {:?}",
                self.actor, self.at_s
            ));
        }
        Ok(())
    }
}

/// A failure armed in one component; shared by its incarnations, so that
/// it fires once, not again in the restarted one.
#[derive(Debug, Clone)]
pub struct Fault {
    at: Duration,
    during: During,
    fired: Arc<AtomicBool>,
}

impl Fault {
    /// The fault of `spec`.
    pub fn new(spec: &FaultSpec) -> Self {
        Self {
            // Checked by `FaultSpec::check`; never a panic if it was not.
            at: Duration::try_from_secs_f64(spec.at_s.max(0.0)).unwrap_or(Duration::MAX),
            during: spec.during,
            fired: Arc::new(AtomicBool::new(false)),
        }
    }
}

/// A component, announced on restart and perhaps armed with a fault.
pub struct Supervised<A> {
    inner: A,
    fault: Option<Fault>,
    tick: Tick,
}

impl<A> Supervised<A> {
    /// Wraps `inner`, which takes part in the lockstep ticks through
    /// `tick` (if it does).
    pub fn new(inner: A, fault: Option<Fault>, tick: Tick) -> Self {
        Self { inner, fault, tick }
    }
}

impl<A> Actor for Supervised<A>
where
    A: Actor<Routed = TreeMsg, Msg = TreeMsg>,
{
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        if let Some(f) = &self.fault {
            let end = matches!(msg, TreeMsg::EndOfTick(_));
            if end == (f.during == During::EndOfTick)
                && ctx.now() >= f.at
                && !f.fired.swap(true, Ordering::SeqCst)
            {
                panic!(
                    "{}: the fault of [[faults]] at {:.2} s",
                    ctx.path(),
                    f.at.as_secs_f64()
                );
            }
        }
        self.inner.handle(msg, ctx).await
    }

    async fn started(&mut self, ctx: &mut Context<TreeMsg>) -> Result<(), Failure> {
        self.inner.started(ctx).await
    }

    async fn restarted(
        &mut self,
        reason: &Failure,
        ctx: &mut Context<TreeMsg>,
    ) -> Result<(), Failure> {
        self.inner.restarted(reason, ctx).await?;
        // The instance that failed may have taken the tick's end with it,
        // and the lockstep would wait for its word until the deadline: the
        // fresh one is done with the tick it starts in. A word the tick
        // did not need (the failure came after the end, or before it, which
        // is still to come) is one the bridge ignores.
        if let Some(sink) = &self.tick {
            sink.done(ctx.now());
        }
        let component = ctx.path().to_string();
        tracing::warn!(actor = %component, t = ctx.now().as_secs_f64(), %reason, "restarted");
        match ctx
            .send(TreeMsg::Event(ComponentEvent::Restarted { component }))
            .await
        {
            Ok(()) => Ok(()),
            Err(runtime::TellError::Stopping { .. } | runtime::TellError::Closed { .. }) => Ok(()),
            Err(e) => Err(Failure::new(e)),
        }
    }

    async fn stopping(&mut self, ctx: &mut Context<TreeMsg>) {
        self.inner.stopping(ctx).await;
    }
}
