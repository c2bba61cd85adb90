"""A stimulus protocol written in Python, coupled into the nerve terminal.

`Train` is a Parallel DEVS atomic model: a train of `count` action potentials at `rate`
per unit time from `start`. It takes the place of the default terminal's own `action`
model: its `ap` output goes to `fusion` and `kinase`, which never learn who sent it.
The terminal is the default one with a quarter of its vesicles and synapsin, so that the
run takes seconds.

Run with `python python/examples/stimulus.py`.
"""

import math

import tps_devs


class Train(tps_devs.Atomic):
    """`count` action potentials, `1 / rate` apart, the first at `start`."""

    output_ports = ["ap"]

    def __init__(self, start: float, rate: float, count: int):
        self.start, self.period, self.count = start, 1.0 / rate, count
        self.fired = 0  # action potentials so far: the whole state
        self.now = 0.0  # time of the last transition

    def next_time(self) -> float:
        return self.start + self.fired * self.period if self.fired < self.count else math.inf

    def time_advance(self) -> float:
        return self.next_time() - self.now

    def output(self):
        return {"ap": tps_devs.Message.action_potential(self.fired)}

    def internal(self):
        self.now = self.next_time()
        self.fired += 1


def main() -> None:
    scene = tps_devs.default_pnt()
    scene.set("generate.0.count", 50)  # vesicles
    scene.set("generate.1.count", 250)  # synapsin
    train = Train(start=300.0, rate=0.05, count=5)
    res = scene.run(until=600.0, models={"action": train})
    aps = res.events[res.events.kind == "action_potential"].t.tolist()
    print(f"action potentials at {aps}")
    print(res.series[["t", "vesicles_remaining", "docked", "released_total",
                      "bound_synapsin_fraction"]].iloc[::10].to_string(index=False))
    last = res.series.iloc[-1]
    print(f"{res.stats['events']} physics events in {res.stats['wall_seconds']:.2f} s; "
          f"{int(last.released_total)} vesicles released; trace {res.trace_hash}")


if __name__ == "__main__":
    main()
