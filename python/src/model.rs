//! DEVS models written in Python, as atomic models of the engine: [`PyModel`] forwards each
//! PDEVS function (ta, λ, δint, δext, δconf) to a method of a Python object (a subclass of
//! `tps_devs.Atomic`), and [`Message`] carries the engine's messages across.
//!
//! The engine's transitions cannot fail, a Python method can: the first exception is kept
//! in the run's [`Fault`] with the simulated time and the method, the run is asked to stop
//! (at the next event, as Ctrl-C does), and the model goes passive, so that nothing it does
//! after its failure reaches the run. The caller turns the fault into the Python error.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use parking_lot::Mutex;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use tps_devs::devs::{Atomic, Bag, Outbox, PortId, Time};
use tps_devs::tps::msg::{Msg, Signal};

/// A message of the engine, as a Python model sends and receives it. The messages a model
/// above the particles exchanges are signals, made with the static methods; any other
/// message a model receives can be looked at (`kind`, `repr`) and passed on.
#[pyclass(frozen, module = "tps_devs", name = "Message")]
#[derive(Clone)]
pub struct Message(pub Msg);

#[pymethods]
impl Message {
    /// Action potential number `k` (numbered from 0 over the run), as the PNT's `action`
    /// model sends it on its `ap` port.
    #[staticmethod]
    fn action_potential(k: u32) -> Message {
        Message(Msg::Signal(Signal::ActionPotential(k)))
    }

    /// Sets the binding affinity of every particle of species number `species`.
    #[staticmethod]
    fn affinity(species: u16, on: bool) -> Message {
        Message(Msg::Signal(Signal::Affinity { species, on }))
    }

    /// Sets the binding affinity of particle `id`.
    #[staticmethod]
    fn particle_affinity(id: u32, on: bool) -> Message {
        Message(Msg::Signal(Signal::ParticleAffinity { id, on }))
    }

    /// What the message is: `action_potential`, `affinity`, `particle_affinity`, or the
    /// engine's name of any other message (`collision`, `remove`, `physics`, ...).
    #[getter]
    fn kind(&self) -> String {
        match &self.0 {
            Msg::Signal(Signal::ActionPotential(_)) => "action_potential".into(),
            Msg::Signal(Signal::Affinity { .. }) => "affinity".into(),
            Msg::Signal(Signal::ParticleAffinity { .. }) => "particle_affinity".into(),
            other => snake_case(variant_name(other)),
        }
    }

    /// The action potential's number, for `action_potential` messages.
    #[getter]
    fn number(&self) -> Option<u32> {
        match self.0 {
            Msg::Signal(Signal::ActionPotential(k)) => Some(k),
            _ => None,
        }
    }

    /// The species of an `affinity` message.
    #[getter]
    fn species(&self) -> Option<u16> {
        match self.0 {
            Msg::Signal(Signal::Affinity { species, .. }) => Some(species),
            _ => None,
        }
    }

    /// The particle of a `particle_affinity` message.
    #[getter]
    fn id(&self) -> Option<u32> {
        match self.0 {
            Msg::Signal(Signal::ParticleAffinity { id, .. }) => Some(id),
            _ => None,
        }
    }

    /// Whether an `affinity` or `particle_affinity` message turns binding on.
    #[getter]
    fn on(&self) -> Option<bool> {
        match self.0 {
            Msg::Signal(Signal::Affinity { on, .. } | Signal::ParticleAffinity { on, .. }) => {
                Some(on)
            }
            _ => None,
        }
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<Message>().is_ok_and(|o| o.get().0 == self.0)
    }

    fn __repr__(&self) -> String {
        format!("Message({:?})", self.0)
    }
}

/// The name of a message's variant, as its `Debug` form starts.
fn variant_name(m: &Msg) -> String {
    let d = format!("{m:?}");
    d.split(|c: char| !c.is_alphanumeric())
        .next()
        .unwrap_or_default()
        .to_owned()
}

fn snake_case(name: String) -> String {
    let mut s = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            s.push('_');
        }
        s.extend(c.to_lowercase());
    }
    s
}

/// The first failure of a Python model in a run, and the run's stop flag it sets.
pub struct Fault {
    pub stop: Arc<AtomicBool>,
    first: Mutex<Option<Failure>>,
}

/// A Python model's exception, where and when it was raised.
pub struct Failure {
    pub model: String,
    pub method: &'static str,
    pub t: f64,
    pub error: PyErr,
}

impl Fault {
    pub fn new(stop: Arc<AtomicBool>) -> Arc<Fault> {
        Arc::new(Fault {
            stop,
            first: Mutex::new(None),
        })
    }

    fn failed(&self) -> bool {
        self.first.lock().is_some()
    }

    /// Keeps the first failure and asks the run to stop.
    fn record(&self, f: Failure) {
        let mut first = self.first.lock();
        if first.is_none() {
            *first = Some(f);
        }
        self.stop.store(true, Ordering::SeqCst);
    }

    pub fn take(&self) -> Option<Failure> {
        self.first.lock().take()
    }
}

/// A Python object with the methods of `tps_devs.Atomic`, as an atomic model.
pub struct PyModel {
    name: String,
    obj: Py<PyAny>,
    inputs: Vec<String>,
    outputs: Vec<String>,
    /// Whether the object says its next event's absolute time itself (`next_event_time`),
    /// as models with a schedule of absolute times do, instead of `time_advance`.
    absolute: bool,
    /// Time of the last transition: the `last` of `time_advance`'s errors.
    last: Time,
    fault: Arc<Fault>,
}

impl PyModel {
    /// The model `obj` coupled under `name`, its ports read from its `input_ports` and
    /// `output_ports`.
    pub fn new(name: &str, obj: &Bound<'_, PyAny>, fault: Arc<Fault>) -> PyResult<PyModel> {
        let ports = |attr: &str| -> PyResult<Vec<String>> {
            obj.getattr(attr)?.extract().map_err(|_| {
                PyValueError::new_err(format!(
                    "model '{name}': {attr} must be a list of port names"
                ))
            })
        };
        for method in [
            "time_advance",
            "output",
            "internal",
            "external",
            "confluent",
        ] {
            if !obj.hasattr(method)? {
                return Err(PyValueError::new_err(format!(
                    "model '{name}' has no method {method}: derive it from tps_devs.Atomic"
                )));
            }
        }
        Ok(PyModel {
            name: name.to_owned(),
            inputs: ports("input_ports")?,
            outputs: ports("output_ports")?,
            absolute: obj.hasattr("next_event_time")?,
            obj: obj.clone().unbind(),
            last: Time::ZERO,
            fault,
        })
    }

    /// Calls into the model, unless it has failed; a failure is recorded at `t`.
    fn call<R>(
        &self,
        t: Time,
        method: &'static str,
        f: impl FnOnce(Python<'_>, &Bound<'_, PyAny>) -> PyResult<R>,
    ) -> Option<R> {
        if self.fault.failed() {
            return None;
        }
        Python::attach(|py| match f(py, self.obj.bind(py)) {
            Ok(r) => Some(r),
            Err(error) => {
                self.fault.record(Failure {
                    model: self.name.clone(),
                    method,
                    t: t.as_f64(),
                    error,
                });
                None
            }
        })
    }

    fn inputs<'py>(&self, py: Python<'py>, bag: &Bag<Msg>) -> PyResult<Bound<'py, PyList>> {
        let items = bag.iter().map(|(p, m)| {
            let port = self.inputs.get(*p as usize).map_or("?", String::as_str);
            (port, Message(m.clone()))
        });
        let list = PyList::empty(py);
        for (port, msg) in items {
            list.append(PyTuple::new(
                py,
                [
                    port.into_pyobject(py)?.into_any(),
                    Bound::new(py, msg)?.into_any(),
                ],
            )?)?;
        }
        Ok(list)
    }

    fn port(&self, name: &str) -> PyResult<PortId> {
        self.outputs
            .iter()
            .position(|p| p == name)
            .map(|i| i as PortId)
            .ok_or_else(|| {
                PyValueError::new_err(format!(
                    "'{name}' is not one of the output ports {:?}",
                    self.outputs
                ))
            })
    }
}

/// A duration or time a model returned, checked.
fn checked_time(what: &str, v: f64) -> PyResult<f64> {
    if v.is_nan() || v < 0.0 {
        return Err(PyValueError::new_err(format!(
            "{what} returned {v}: it must be a non-negative number or math.inf"
        )));
    }
    Ok(v)
}

impl Atomic<Msg> for PyModel {
    fn input_ports(&self) -> Vec<String> {
        self.inputs.clone()
    }

    fn output_ports(&self) -> Vec<String> {
        self.outputs.clone()
    }

    fn time_advance(&self) -> f64 {
        self.call(self.last, "time_advance", |_, o| {
            checked_time("time_advance()", o.call_method0("time_advance")?.extract()?)
        })
        .unwrap_or(f64::INFINITY)
    }

    fn next_event_time(&self, last: Time) -> Time {
        if !self.absolute {
            return last.plus(self.time_advance());
        }
        self.call(last, "next_event_time", |_, o| {
            let t: f64 = o
                .call_method1("next_event_time", (last.as_f64(),))?
                .extract()?;
            let t = checked_time("next_event_time()", t)?;
            let t = Time::new(t).map_err(|e| {
                PyValueError::new_err(format!("next_event_time() returned {t}: {e}"))
            })?;
            if t < last {
                return Err(PyValueError::new_err(format!(
                    "next_event_time({}) returned {}, before the last transition",
                    last.as_f64(),
                    t.as_f64()
                )));
            }
            Ok(t)
        })
        .unwrap_or(Time::INFINITY)
    }

    fn output(&self, t: Time, out: &mut Outbox<Msg>) {
        let sent = self.call(t, "output", |_, o| {
            let r = o.call_method0("output")?;
            let mut sent = Vec::new();
            if r.is_none() {
                return Ok(sent);
            }
            let d = r.cast::<PyDict>().map_err(|_| {
                PyValueError::new_err("output() must return None or a dict {port: message or list of messages}")
            })?;
            for (k, v) in d.iter() {
                let port = self.port(&k.extract::<String>()?)?;
                let msgs: Vec<Message> = match v.extract::<Message>() {
                    Ok(m) => vec![m],
                    Err(_) => v.extract().map_err(|_| {
                        PyValueError::new_err(format!(
                            "output(): the value of port '{k}' must be a tps_devs.Message or a list of them"
                        ))
                    })?,
                };
                sent.extend(msgs.into_iter().map(|m| (port, m.0)));
            }
            Ok(sent)
        });
        for (p, m) in sent.unwrap_or_default() {
            out.send(p, m);
        }
    }

    fn internal(&mut self, t: Time) {
        self.last = t;
        self.call(t, "internal", |_, o| o.call_method0("internal").map(drop));
    }

    fn external(&mut self, t: Time, elapsed: f64, bag: &Bag<Msg>) {
        self.last = t;
        self.call(t, "external", |py, o| {
            o.call_method1("external", (elapsed, self.inputs(py, bag)?))
                .map(drop)
        });
    }

    fn confluent(&mut self, t: Time, bag: &Bag<Msg>) {
        self.last = t;
        self.call(t, "confluent", |py, o| {
            o.call_method1("confluent", (self.inputs(py, bag)?,))
                .map(drop)
        });
    }
}
