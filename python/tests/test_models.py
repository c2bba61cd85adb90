"""Python models in the place of the nerve terminal's `action`: one that does what the
built-in does gives its trace; one that fails stops the run with its traceback."""

import math
import traceback

import pandas as pd
import pytest

import tps_devs

# The small terminal's train: pnt.action_potentials = { start = 40.0, interval = 25.0, count = 4 }
START, INTERVAL, COUNT = 40.0, 25.0, 4


class Action(tps_devs.Atomic):
    """The built-in `action`: the scene's action potentials at their absolute times."""

    output_ports = ["ap"]

    def __init__(self, times):
        self.times = sorted(times)
        self.next = 0

    def next_event_time(self, last):
        return self.times[self.next] if self.next < len(self.times) else math.inf

    def output(self):
        return {"ap": tps_devs.Message.action_potential(self.next)}

    def internal(self):
        self.next += 1


class Train(tps_devs.Atomic):
    """The same train in the PDEVS form: a time advance from the last transition."""

    output_ports = ["ap"]

    def __init__(self, start, interval, count):
        self.start, self.interval, self.count = start, interval, count
        self.fired, self.now = 0, 0.0

    def due(self):
        return self.start + self.fired * self.interval if self.fired < self.count else math.inf

    def time_advance(self):
        return self.due() - self.now

    def output(self):
        return {"ap": [tps_devs.Message.action_potential(self.fired)]}

    def internal(self):
        self.now = self.due()
        self.fired += 1


def scene_train():
    return [START + k * INTERVAL for k in range(COUNT)]


@pytest.fixture(scope="module")
def builtin(small_pnt):
    return tps_devs.Scene.from_file(small_pnt).run()


@pytest.mark.parametrize("model", [lambda: Action(scene_train()),
                                   lambda: Train(START, INTERVAL, COUNT)],
                         ids=["absolute-times", "time-advance"])
def test_a_python_action_equal_to_the_builtin_gives_its_trace(small_pnt, builtin, model):
    res = tps_devs.Scene.from_file(small_pnt).run(models={"action": model()})
    assert res.trace_hash == builtin.trace_hash
    pd.testing.assert_frame_equal(res.series, builtin.series)
    pd.testing.assert_frame_equal(res.events, builtin.events)
    aps = res.events[res.events.kind == "action_potential"].t.tolist()
    assert aps == scene_train()


def test_a_different_python_action_gives_another_trace(small_pnt, builtin):
    res = tps_devs.Scene.from_file(small_pnt).run(models={"action": Train(START + 1.0, INTERVAL, COUNT)})
    assert res.trace_hash != builtin.trace_hash
    aps = res.events[res.events.kind == "action_potential"].t.tolist()
    assert aps == [t + 1.0 for t in scene_train()]


class Failing(Train):
    def internal(self):
        if self.fired == 1:
            raise ValueError("no second spike")
        super().internal()


def test_an_exception_in_a_model_stops_the_run_with_its_traceback(small_pnt, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(tps_devs.ModelError) as info:
        tps_devs.Scene.from_file(small_pnt).run(out=out, models={"action": Failing(START, INTERVAL, COUNT)})
    msg = str(info.value)
    assert "model 'action' raised in internal at t = 65" in msg, msg
    assert "no second spike" in msg
    cause = info.value.__cause__
    assert isinstance(cause, ValueError)
    frames = traceback.extract_tb(cause.__traceback__)
    assert frames[-1].name == "internal" and frames[-1].filename == __file__
    # Nothing half-written: no output folder, no staging folder left beside it.
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("model,wanted", [
    (type("BadPort", (Train,), {"output": lambda self: {"spike": tps_devs.Message.action_potential(0)}}),
     "'spike' is not one of the output ports [\"ap\"]"),
    (type("BadValue", (Train,), {"output": lambda self: {"ap": 3}}),
     "the value of port 'ap' must be a tps_devs.Message"),
    (type("Backwards", (Train,), {"time_advance": lambda self: -1.0}),
     "time_advance() returned -1: it must be a non-negative number"),
])
def test_a_model_breaking_the_protocol_stops_the_run(small_pnt, model, wanted):
    with pytest.raises(tps_devs.ModelError) as info:
        tps_devs.Scene.from_file(small_pnt).run(models={"action": model(START, INTERVAL, COUNT)})
    assert wanted in str(info.value), str(info.value)


def test_models_are_refused_where_they_cannot_go(small_pnt):
    scene = tps_devs.Scene.from_file(small_pnt)
    with pytest.raises(tps_devs.Error, match="no built-in model 'fusion' can be replaced"):
        scene.run(models={"fusion": Train(START, INTERVAL, COUNT)})
    without = tps_devs.Scene.from_toml(scene.text.replace('synapsin = "synapsin"\n', ""))
    with pytest.raises(tps_devs.Error, match="no synapsin .pnt.synapsin., so no kinase to replace"):
        without.run(models={"kinase": Kinase(1, 25.0)})
    with pytest.raises(tps_devs.Error, match="runs on the sequential engine"):
        scene.run(engine="parallel", models={"action": Train(START, INTERVAL, COUNT)})
    with pytest.raises(tps_devs.Error, match="has no \\[pnt\\] table"):
        tps_devs.gas(n=100, eta=0.2).run(events=10, models={"action": Train(START, INTERVAL, COUNT)})
    with pytest.raises(ValueError, match="has no method time_advance"):
        scene.run(models={"action": object()})


class Kinase(tps_devs.Atomic):
    """At each action potential every synapsin loses its affinity; all of it regains it
    `delay` later, unless another action potential comes first. Logs its transitions."""

    input_ports = ["ap"]
    output_ports = ["transition"]

    def __init__(self, species, delay):
        self.species, self.delay = species, delay
        self.now, self.recover_at, self.pending = 0.0, math.inf, None
        self.log = []

    def time_advance(self):
        return 0.0 if self.pending is not None else self.recover_at - self.now

    def output(self):
        on = self.pending is None
        return {"transition": tps_devs.Message.affinity(self.species, on)}

    def internal(self):
        if self.pending is not None:
            self.pending = None  # sent at once, as the built-in's Outgoing does
        else:
            self.now, self.recover_at = self.recover_at, math.inf
            self.log.append(("recovered", self.now))

    def external(self, elapsed, inputs):
        self.now += elapsed
        for port, msg in inputs:
            assert port == "ap" and msg.kind == "action_potential"
            self.log.append(("ap", self.now, msg.number))
            self.pending = tps_devs.Message.affinity(self.species, False)
            self.recover_at = self.now + self.delay

    def confluent(self, inputs):
        self.log.append(("confluent", self.recover_at))
        super().confluent(inputs)


def test_a_python_kinase_receives_the_action_potentials_and_sets_affinity(small_pnt):
    # Recovery takes exactly the time between action potentials, so the recovery and the
    # next action potential fall on one instant: a confluent transition.
    kinase = Kinase(species=1, delay=INTERVAL)
    res = tps_devs.Scene.from_file(small_pnt).run(until=250.0, models={"kinase": kinase})
    assert kinase.log == [
        ("ap", 40.0, 0),
        ("confluent", 65.0), ("recovered", 65.0), ("ap", 65.0, 1),
        ("confluent", 90.0), ("recovered", 90.0), ("ap", 90.0, 2),
        ("confluent", 115.0), ("recovered", 115.0), ("ap", 115.0, 3),
        ("recovered", 140.0),
    ]
    bound = res.series.set_index("t").bound_synapsin_fraction
    assert bound[35.0] > 0, "synapsin binds before the first action potential"
    # Without affinity no synapsin stays bound: tethers break at the action potential.
    assert (bound[(bound.index > 40.0) & (bound.index <= 140.0)] == 0).all()
    assert bound[250.0] > 0, "synapsin binds again once it has its affinity back"


def test_messages_say_what_they_are():
    m = tps_devs.Message.action_potential(3)
    assert (m.kind, m.number, m.on) == ("action_potential", 3, None)
    a = tps_devs.Message.affinity(1, False)
    assert (a.kind, a.species, a.on) == ("affinity", 1, False)
    p = tps_devs.Message.particle_affinity(17, True)
    assert (p.kind, p.id, p.on) == ("particle_affinity", 17, True)
    assert m == tps_devs.Message.action_potential(3) and m != tps_devs.Message.action_potential(4)
