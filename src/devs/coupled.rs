//! Coupled models: submodels plus EIC, IC and EOC couplings, nested to any depth, and their
//! flattening into the routing table the simulators run on.

use std::collections::HashMap;

use super::error::DevsError;
use super::model::{Atomic, CopyInPlace, PortId};

/// A submodel of a coupled model.
pub enum Component<M> {
    Atomic {
        name: String,
        model: Box<dyn Atomic<M>>,
    },
    Coupled(Coupled<M>),
}

impl<M> Component<M> {
    fn name(&self) -> &str {
        match self {
            Component::Atomic { name, .. } => name,
            Component::Coupled(c) => &c.name,
        }
    }
}

/// One end of a coupling: `None` is the coupled model's own port.
#[derive(Debug, Clone)]
struct End {
    model: Option<String>,
    port: String,
}

/// A coupled model under construction. Wiring is checked by [`Coupled::flatten`], so that
/// an unknown model or port is an error when the model is built, never a panic mid-run.
pub struct Coupled<M> {
    name: String,
    inputs: Vec<String>,
    outputs: Vec<String>,
    components: Vec<Component<M>>,
    couplings: Vec<(End, End)>,
}

impl<M: 'static> Coupled<M> {
    pub fn new(name: impl Into<String>) -> Self {
        Coupled {
            name: name.into(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            components: Vec::new(),
            couplings: Vec::new(),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Declares an input port of this coupled model.
    pub fn input(&mut self, port: impl Into<String>) -> &mut Self {
        self.inputs.push(port.into());
        self
    }

    /// Declares an output port of this coupled model.
    pub fn output(&mut self, port: impl Into<String>) -> &mut Self {
        self.outputs.push(port.into());
        self
    }

    pub fn add_atomic(
        &mut self,
        name: impl Into<String>,
        model: impl Atomic<M> + 'static,
    ) -> &mut Self {
        self.add_boxed(name, Box::new(model))
    }

    pub fn add_boxed(&mut self, name: impl Into<String>, model: Box<dyn Atomic<M>>) -> &mut Self {
        self.components.push(Component::Atomic {
            name: name.into(),
            model,
        });
        self
    }

    pub fn add_coupled(&mut self, model: Coupled<M>) -> &mut Self {
        self.components.push(Component::Coupled(model));
        self
    }

    /// External input coupling: this model's input `port` to `child`'s input `child_port`.
    pub fn eic(&mut self, port: &str, child: &str, child_port: &str) -> &mut Self {
        self.couple(None, port, Some(child), child_port)
    }

    /// Internal coupling: `from`'s output `from_port` to `to`'s input `to_port`.
    pub fn ic(&mut self, from: &str, from_port: &str, to: &str, to_port: &str) -> &mut Self {
        self.couple(Some(from), from_port, Some(to), to_port)
    }

    /// External output coupling: `child`'s output `child_port` to this model's output `port`.
    pub fn eoc(&mut self, child: &str, child_port: &str, port: &str) -> &mut Self {
        self.couple(Some(child), child_port, None, port)
    }

    fn couple(&mut self, from: Option<&str>, fp: &str, to: Option<&str>, tp: &str) -> &mut Self {
        self.couplings.push((
            End {
                model: from.map(str::to_owned),
                port: fp.to_owned(),
            },
            End {
                model: to.map(str::to_owned),
                port: tp.to_owned(),
            },
        ));
        self
    }

    /// Flattens the hierarchy: atomic models in depth-first order, and for every atomic
    /// output port the atomic input ports (and root outputs) it reaches through any chain of
    /// couplings.
    pub fn flatten(self) -> Result<FlatModel<M>, DevsError> {
        let mut b = FlatBuilder::default();
        let root = b.walk(self, String::new())?;
        b.finish(root)
    }
}

/// A message's destination after flattening.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dest {
    /// Flattened index of the receiving atomic model, or [`Dest::ROOT`] for a root output.
    pub model: u32,
    pub port: PortId,
}

impl Dest {
    /// The `model` value of a destination that is an output port of the root model.
    pub const ROOT: u32 = u32::MAX;
}

/// The flattened model: atomic models by index and the routing table over them.
pub struct FlatModel<M> {
    pub(crate) models: Vec<Box<dyn Atomic<M>>>,
    pub(crate) names: Vec<String>,
    pub(crate) input_names: Vec<Vec<String>>,
    pub(crate) output_names: Vec<Vec<String>>,
    /// `port_start[i] + p` indexes `routes` for output port `p` of model `i`.
    pub(crate) port_start: Vec<u32>,
    /// Range into `dests` per (model, output port).
    pub(crate) routes: Vec<(u32, u32)>,
    pub(crate) dests: Vec<Dest>,
    pub(crate) root_inputs: Vec<String>,
    pub(crate) root_outputs: Vec<String>,
    /// Destinations of each root input port.
    pub(crate) root_input_routes: Vec<Vec<Dest>>,
}

impl<M: 'static> FlatModel<M> {
    /// Every model forked (see [`Atomic::fork`]) and the routing copied; fails naming the
    /// first model that cannot fork.
    pub(crate) fn try_fork(&self) -> Result<FlatModel<M>, DevsError> {
        let models = self
            .models
            .iter()
            .zip(&self.names)
            .map(|(m, name)| {
                m.fork().ok_or_else(|| DevsError::NotForkable {
                    model: name.clone(),
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(FlatModel {
            models,
            names: self.names.clone(),
            input_names: self.input_names.clone(),
            output_names: self.output_names.clone(),
            port_start: self.port_start.clone(),
            routes: self.routes.clone(),
            dests: self.dests.clone(),
            root_inputs: self.root_inputs.clone(),
            root_outputs: self.root_outputs.clone(),
            root_input_routes: self.root_input_routes.clone(),
        })
    }

    /// [`Self::try_fork`] into `dst`, reusing its models where `copy` can write over them
    /// in place (see [`crate::devs::Simulator::try_fork_into`]).
    pub(crate) fn try_fork_into(
        &self,
        dst: &mut FlatModel<M>,
        copy: &mut CopyInPlace<M>,
    ) -> Result<(), DevsError> {
        dst.models.truncate(self.models.len());
        for (i, (m, name)) in self.models.iter().zip(&self.names).enumerate() {
            if dst.models.get_mut(i).is_some_and(|d| copy(&**m, &mut **d)) {
                continue;
            }
            let fork = m.fork().ok_or_else(|| DevsError::NotForkable {
                model: name.clone(),
            })?;
            match dst.models.get_mut(i) {
                Some(d) => *d = fork,
                None => dst.models.push(fork),
            }
        }
        dst.names.clone_from(&self.names);
        dst.input_names.clone_from(&self.input_names);
        dst.output_names.clone_from(&self.output_names);
        dst.port_start.clone_from(&self.port_start);
        dst.routes.clone_from(&self.routes);
        dst.dests.clone_from(&self.dests);
        dst.root_inputs.clone_from(&self.root_inputs);
        dst.root_outputs.clone_from(&self.root_outputs);
        dst.root_input_routes.clone_from(&self.root_input_routes);
        Ok(())
    }

    /// Atomic models (counted by name: the parallel engine keeps the models themselves).
    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Full path of atomic model `i` (`coupled.sub.atomic`).
    pub fn name(&self, i: usize) -> &str {
        &self.names[i]
    }

    /// Flattened index of the atomic model at `path`.
    pub fn index_of(&self, path: &str) -> Option<usize> {
        self.names.iter().position(|n| n == path)
    }

    pub fn root_output_port(&self, name: &str) -> Option<PortId> {
        self.root_outputs
            .iter()
            .position(|n| n == name)
            .map(|p| p as PortId)
    }

    pub fn root_input_port(&self, name: &str) -> Option<PortId> {
        self.root_inputs
            .iter()
            .position(|n| n == name)
            .map(|p| p as PortId)
    }

    pub fn output_port(&self, model: usize, name: &str) -> Option<PortId> {
        self.output_names[model]
            .iter()
            .position(|n| n == name)
            .map(|p| p as PortId)
    }

    pub fn input_port(&self, model: usize, name: &str) -> Option<PortId> {
        self.input_names[model]
            .iter()
            .position(|n| n == name)
            .map(|p| p as PortId)
    }

    /// The destinations of output port `port` of model `model`.
    #[inline]
    pub fn dests(&self, model: usize, port: PortId) -> &[Dest] {
        let (a, b) = self.routes[self.port_start[model] as usize + port as usize];
        &self.dests[a as usize..b as usize]
    }
}

/// A node of the port graph used while flattening.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Node {
    AtomicIn(u32, PortId),
    AtomicOut(u32, PortId),
    CoupledIn(u32, PortId),
    CoupledOut(u32, PortId),
}

/// The ports of a flattened component, as seen by its parent.
enum Handle {
    Atomic(u32),
    Coupled(u32),
}

#[derive(Default)]
struct FlatBuilderCoupled {
    inputs: Vec<String>,
    outputs: Vec<String>,
}

struct FlatBuilder<M> {
    models: Vec<Box<dyn Atomic<M>>>,
    names: Vec<String>,
    input_names: Vec<Vec<String>>,
    output_names: Vec<Vec<String>>,
    coupled: Vec<FlatBuilderCoupled>,
    edges: HashMap<Node, Vec<Node>>,
}

impl<M> Default for FlatBuilder<M> {
    fn default() -> Self {
        FlatBuilder {
            models: Vec::new(),
            names: Vec::new(),
            input_names: Vec::new(),
            output_names: Vec::new(),
            coupled: Vec::new(),
            edges: HashMap::new(),
        }
    }
}

fn port_index(
    names: &[String],
    port: &str,
    model: &str,
    direction: &'static str,
) -> Result<PortId, DevsError> {
    names
        .iter()
        .position(|n| n == port)
        .map(|p| p as PortId)
        .ok_or_else(|| DevsError::UnknownPort {
            model: model.to_owned(),
            port: port.to_owned(),
            direction,
        })
}

impl<M: 'static> FlatBuilder<M> {
    fn walk(&mut self, c: Coupled<M>, prefix: String) -> Result<u32, DevsError> {
        let path = if prefix.is_empty() {
            c.name.clone()
        } else {
            format!("{prefix}.{}", c.name)
        };
        let me = self.coupled.len() as u32;
        self.coupled.push(FlatBuilderCoupled {
            inputs: c.inputs,
            outputs: c.outputs,
        });
        let mut children: HashMap<String, (Handle, String)> = HashMap::new();
        for comp in c.components {
            let name = comp.name().to_owned();
            if children.contains_key(&name) {
                return Err(DevsError::DuplicateModel {
                    coupled: path,
                    model: name,
                });
            }
            let child_path = format!("{path}.{name}");
            let handle = match comp {
                Component::Atomic { model, .. } => {
                    let i = self.models.len() as u32;
                    self.input_names.push(model.input_ports());
                    self.output_names.push(model.output_ports());
                    self.models.push(model);
                    self.names.push(child_path.clone());
                    Handle::Atomic(i)
                }
                Component::Coupled(sub) => Handle::Coupled(self.walk(sub, path.clone())?),
            };
            children.insert(name, (handle, child_path));
        }
        for (from, to) in c.couplings {
            if let (Some(a), Some(b)) = (&from.model, &to.model) {
                if a == b {
                    return Err(DevsError::SelfCoupling {
                        coupled: path,
                        model: a.clone(),
                        from_port: from.port,
                        to_port: to.port,
                    });
                }
            }
            let src = self.resolve(me, &path, &children, &from, true)?;
            let dst = self.resolve(me, &path, &children, &to, false)?;
            self.edges.entry(src).or_default().push(dst);
        }
        Ok(me)
    }

    /// The port-graph node for one end of a coupling inside coupled model `me`.
    fn resolve(
        &self,
        me: u32,
        path: &str,
        children: &HashMap<String, (Handle, String)>,
        end: &End,
        is_source: bool,
    ) -> Result<Node, DevsError> {
        match &end.model {
            None => {
                let own = &self.coupled[me as usize];
                if is_source {
                    port_index(&own.inputs, &end.port, path, "input")
                        .map(|p| Node::CoupledIn(me, p))
                } else {
                    port_index(&own.outputs, &end.port, path, "output")
                        .map(|p| Node::CoupledOut(me, p))
                }
            }
            Some(name) => {
                let (handle, child_path) =
                    children.get(name).ok_or_else(|| DevsError::UnknownModel {
                        coupled: path.to_owned(),
                        model: name.clone(),
                    })?;
                match (handle, is_source) {
                    (Handle::Atomic(i), true) => port_index(
                        &self.output_names[*i as usize],
                        &end.port,
                        child_path,
                        "output",
                    )
                    .map(|p| Node::AtomicOut(*i, p)),
                    (Handle::Atomic(i), false) => port_index(
                        &self.input_names[*i as usize],
                        &end.port,
                        child_path,
                        "input",
                    )
                    .map(|p| Node::AtomicIn(*i, p)),
                    (Handle::Coupled(k), true) => port_index(
                        &self.coupled[*k as usize].outputs,
                        &end.port,
                        child_path,
                        "output",
                    )
                    .map(|p| Node::CoupledOut(*k, p)),
                    (Handle::Coupled(k), false) => port_index(
                        &self.coupled[*k as usize].inputs,
                        &end.port,
                        child_path,
                        "input",
                    )
                    .map(|p| Node::CoupledIn(*k, p)),
                }
            }
        }
    }

    /// All final destinations reachable from `start` (atomic inputs, root outputs).
    fn reach(&self, start: Node, root: u32, out: &mut Vec<Dest>) {
        let mut stack = vec![start];
        while let Some(n) = stack.pop() {
            let Some(next) = self.edges.get(&n) else {
                continue;
            };
            // Reverse so that destinations come out in coupling order.
            for &m in next.iter().rev() {
                match m {
                    Node::AtomicIn(i, p) => out.push(Dest { model: i, port: p }),
                    Node::CoupledOut(k, p) if k == root => out.push(Dest {
                        model: Dest::ROOT,
                        port: p,
                    }),
                    other => stack.push(other),
                }
            }
        }
    }

    fn finish(self, root: u32) -> Result<FlatModel<M>, DevsError> {
        let mut port_start = Vec::with_capacity(self.models.len());
        let mut routes = Vec::new();
        let mut dests = Vec::new();
        let mut scratch = Vec::new();
        for (i, outs) in self.output_names.iter().enumerate() {
            port_start.push(routes.len() as u32);
            for p in 0..outs.len() {
                scratch.clear();
                self.reach(Node::AtomicOut(i as u32, p as PortId), root, &mut scratch);
                // The stack walk visits branches depth-first; sort for a canonical order.
                scratch.sort_by_key(|d| (d.model, d.port));
                let a = dests.len() as u32;
                dests.extend_from_slice(&scratch);
                routes.push((a, dests.len() as u32));
            }
        }
        let root_c = &self.coupled[root as usize];
        let mut root_input_routes = Vec::new();
        for p in 0..root_c.inputs.len() {
            let mut v = Vec::new();
            self.reach(Node::CoupledIn(root, p as PortId), root, &mut v);
            v.sort_by_key(|d| (d.model, d.port));
            root_input_routes.push(v);
        }
        Ok(FlatModel {
            root_inputs: root_c.inputs.clone(),
            root_outputs: root_c.outputs.clone(),
            models: self.models,
            names: self.names,
            input_names: self.input_names,
            output_names: self.output_names,
            port_start,
            routes,
            dests,
            root_input_routes,
        })
    }
}
