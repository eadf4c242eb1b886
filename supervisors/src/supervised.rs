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

/// `fault` against those before it: a component takes one fault a run
/// (its shell holds one), and a second for it would be dropped without a
/// word.
pub fn one_fault_each(earlier: &[FaultSpec], fault: &FaultSpec) -> Result<(), String> {
    match earlier.iter().find(|e| e.actor == fault.actor) {
        Some(e) => Err(format!(
            "[[faults]]: `{}` is named twice (at_s {} and {}); a component takes one fault a run",
            fault.actor, e.at_s, fault.at_s
        )),
        None => Ok(()),
    }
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

/// The tick whose end a component's incarnation was handling, shared by
/// its incarnations: one that failed there took the tick's end with it,
/// and its successor must say the tick is done; one that failed on another
/// message left the tick's end in the mailbox, for its successor to
/// handle.
#[derive(Debug, Clone, Default)]
pub struct Ending(Arc<std::sync::Mutex<Option<Duration>>>);

impl Ending {
    fn set(&self, t: Option<Duration>) {
        if let Ok(mut e) = self.0.lock() {
            *e = t;
        }
    }

    fn take(&self) -> Option<Duration> {
        self.0.lock().ok().and_then(|mut e| e.take())
    }
}

/// A component, announced on restart and perhaps armed with a fault.
pub struct Supervised<A> {
    inner: A,
    fault: Option<Fault>,
    tick: Tick,
    ending: Ending,
}

impl<A> Supervised<A> {
    /// Wraps `inner`, which takes part in the lockstep ticks through
    /// `tick` (if it does); `ending` is shared by its incarnations.
    pub fn new(inner: A, fault: Option<Fault>, tick: Tick, ending: Ending) -> Self {
        Self {
            inner,
            fault,
            tick,
            ending,
        }
    }
}

impl<A> Actor for Supervised<A>
where
    A: Actor<Routed = TreeMsg, Msg = TreeMsg>,
{
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        // Set before anything here can fail, the injected fault included.
        self.ending.set(match msg {
            TreeMsg::EndOfTick(t) => Some(t),
            _ => None,
        });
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
        let flow = self.inner.handle(msg, ctx).await;
        self.ending.set(None);
        flow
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
        let component = ctx.path().to_string();
        tracing::warn!(actor = %component, t = ctx.now().as_secs_f64(), %reason, "restarted");
        // The event first: routed in this task, it is in the recoverer's
        // mailbox before this tick can end, and the recoverer (the tick's
        // last stage) acts on it in this tick. Sent after the word below,
        // it raced the tick's end, and the run after a restart was one of
        // two (a Localizer given its last estimate a tick early or late).
        let sent = match ctx
            .send(TreeMsg::Event(ComponentEvent::Restarted { component }))
            .await
        {
            Ok(()) => Ok(()),
            Err(runtime::TellError::Stopping { .. } | runtime::TellError::Closed { .. }) => Ok(()),
            Err(e) => Err(Failure::new(e)),
        };
        // The instance that failed while ending a tick took the tick's end
        // with it, and the lockstep would wait for its word until the
        // deadline: the fresh one says the tick is done. One that failed on
        // another message left the tick's end in the mailbox: the fresh one
        // handles it, and says so itself once its outputs for the tick are
        // out (said here, the tick's later stages ran before them, or
        // after, from run to run).
        if let (Some(sink), Some(t)) = (&self.tick, self.ending.take()) {
            sink.done(t);
        }
        sent
    }

    async fn stopping(&mut self, ctx: &mut Context<TreeMsg>) {
        self.inner.stopping(ctx).await;
    }
}
