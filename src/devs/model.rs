//! Atomic models: the `<X, Y, S, δext, δint, δconf, λ, ta>` of Parallel DEVS as a trait.

use std::any::Any;

use super::time::Time;

/// Downcasting for models, so that a caller can read a model's state after a run.
pub trait AsAny: Any {
    fn as_any(&self) -> &dyn Any;
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

impl<T: Any> AsAny for T {
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

/// Writes a model over another of the same shape in place, reusing its buffers; false where
/// it cannot (see [`crate::devs::Simulator::try_fork_into`]).
pub type CopyInPlace<M> = dyn FnMut(&dyn Atomic<M>, &mut dyn Atomic<M>) -> bool;

/// A port of one model, as the index of its name in the model's declared port list.
pub type PortId = u16;

/// The input bag of one transition: messages with the port they arrived on, in the
/// deterministic order the simulators guarantee (sender's flattened index, then emission order).
pub type Bag<M> = [(PortId, M)];

/// Where λ writes its outputs. Reused between events so that output costs no allocation.
#[derive(Debug)]
pub struct Outbox<M> {
    items: Vec<(PortId, M)>,
}

impl<M> Default for Outbox<M> {
    fn default() -> Self {
        Outbox { items: Vec::new() }
    }
}

impl<M> Outbox<M> {
    /// Emits `msg` on output port `port`.
    #[inline]
    pub fn send(&mut self, port: PortId, msg: M) {
        self.items.push((port, msg));
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn items(&self) -> &[(PortId, M)] {
        &self.items
    }

    pub(crate) fn drain(&mut self) -> std::vec::Drain<'_, (PortId, M)> {
        self.items.drain(..)
    }
}

/// The kind of a state transition, as recorded in the kernel trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum TransitionKind {
    Internal = 0,
    External = 1,
    Confluent = 2,
}

/// A Parallel DEVS atomic model over message type `M`.
///
/// The simulator calls `output` (λ) on every imminent model, routes the outputs into bags,
/// then calls `confluent` on imminent models with input, `internal` on imminent models
/// without, and `external` on receivers that are not imminent. Transitions get the absolute
/// time `t` besides the elapsed time, so that a model can keep exact event times.
pub trait Atomic<M>: AsAny + Send {
    /// Names of the input ports; a port's `PortId` is its index here.
    fn input_ports(&self) -> Vec<String> {
        Vec::new()
    }

    /// Names of the output ports; a port's `PortId` is its index here.
    fn output_ports(&self) -> Vec<String> {
        Vec::new()
    }

    /// ta(s): time to the next internal event; `f64::INFINITY` when passive.
    fn time_advance(&self) -> f64;

    /// The absolute time of the next internal event after a transition at `last`.
    ///
    /// Defaults to `last + ta`. Models that keep absolute event times (the TPS subvolumes)
    /// override it, so that an event's time does not depend on when the model last moved.
    fn next_event_time(&self, last: Time) -> Time {
        last.plus(self.time_advance())
    }

    /// λ(s): outputs at the next internal event, which happens at `t`.
    fn output(&self, t: Time, out: &mut Outbox<M>);

    /// δint(s).
    fn internal(&mut self, t: Time);

    /// δext(s, e, x): `elapsed` is `t - tL`.
    fn external(&mut self, t: Time, elapsed: f64, bag: &Bag<M>);

    /// δconf(s, x): by default δint then δext with zero elapsed time.
    fn confluent(&mut self, t: Time, bag: &Bag<M>) {
        self.internal(t);
        self.external(t, 0.0, bag);
    }

    /// A deep copy of the model's whole state, which run forward from the same instant
    /// with the same inputs makes the same transitions and outputs as this model: what
    /// [`crate::devs::Simulator::try_fork`] needs to take a model set back to where it was
    /// forked. `None` (the default) for models that cannot be copied.
    fn fork(&self) -> Option<Box<dyn Atomic<M>>> {
        None
    }
}

/// Outputs a model has decided on in a transition and will emit at once (ta = 0): the
/// usual DEVS idiom for "respond now", kept in one place for every model that uses it.
#[derive(Debug, Clone)]
pub struct Outgoing<M> {
    items: Vec<(PortId, M)>,
}

impl<M> Default for Outgoing<M> {
    fn default() -> Self {
        Outgoing { items: Vec::new() }
    }
}

impl<M: Clone> Outgoing<M> {
    #[inline]
    pub fn push(&mut self, port: PortId, msg: M) {
        self.items.push((port, msg));
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The model's next event: now if outputs are pending, else `otherwise`.
    #[inline]
    pub fn next_time(&self, last: Time, otherwise: Time) -> Time {
        if self.items.is_empty() {
            otherwise
        } else {
            last
        }
    }

    /// λ: sends every pending output.
    pub fn emit(&self, out: &mut Outbox<M>) {
        for (p, m) in &self.items {
            out.send(*p, m.clone());
        }
    }

    /// δint after λ: forgets what was sent; true if anything was pending (the internal
    /// event was the emission, not a scheduled one).
    pub fn sent(&mut self) -> bool {
        let had = !self.items.is_empty();
        self.items.clear();
        had
    }
}

/// Applies the transition that PDEVS prescribes and returns the model's next event time.
/// Every engine calls this one function, so they cannot disagree on the rule.
#[inline]
pub(crate) fn transition<M: 'static>(
    model: &mut dyn Atomic<M>,
    kind: TransitionKind,
    t: Time,
    tl: Time,
    bag: &[(PortId, M)],
) -> Time {
    match kind {
        TransitionKind::Internal => model.internal(t),
        TransitionKind::External => model.external(t, t.since(tl), bag),
        TransitionKind::Confluent => model.confluent(t, bag),
    }
    model.next_event_time(t)
}
