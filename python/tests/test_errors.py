"""Bad keys, values and options come as Python exceptions with the command line's words."""

import pytest

import tps_devs
from conftest import cli

# (key, value, a part of the message) as `tps-devs sweep --param KEY --values VALUE` refuses them.
BAD_KEYS = [
    ("generate.5.count", 1, "has 2 entries, no index 5"),
    ("pnt.no_such_key", 1, "unknown field `no_such_key`"),
    ("nothing.count", 1, "the scene has no key 'nothing'"),
    ("generate.x.count", 1, "must be an index"),
    ("generate.1.count", 2.5, "not an integer"),
    ("pnt.release_probability", 1.5, "pnt.release_probability"),
]


def cli_error(binary, *args):
    p = cli(binary, *args)
    assert p.returncode != 0
    line = p.stderr.strip().splitlines()[-1]
    assert line.startswith("error: "), p.stderr
    return line[len("error: "):]


@pytest.mark.parametrize("key,value,part", BAD_KEYS, ids=[k[0] + "=" + str(k[1]) for k in BAD_KEYS])
def test_set_refuses_what_sweep_refuses_with_its_message(binary, small_pnt, tmp_path, key, value, part):
    wanted = cli_error(binary, "sweep", str(small_pnt), "--param", key, "--values", str(value),
                       "--seeds", "1", "--quiet", "--out", str(tmp_path))
    assert part in wanted
    scene = tps_devs.Scene.from_file(small_pnt)
    with pytest.raises(tps_devs.Error) as info:
        scene.set(key, value)
    assert str(info.value) == wanted
    with pytest.raises(tps_devs.Error) as info:
        tps_devs.sweep(scene, key, [value], seeds=1)
    assert str(info.value) == wanted
    # A refused edit leaves the scene as it was.
    assert scene.text == small_pnt.read_text()


def test_sweep_refuses_values_that_are_not_numbers(binary, small_pnt, tmp_path):
    wanted = cli_error(binary, "sweep", str(small_pnt), "--param", "generate.1.count",
                       "--values", "many", "--seeds", "1", "--quiet", "--out", str(tmp_path))
    with pytest.raises(tps_devs.Error) as info:
        tps_devs.sweep(tps_devs.Scene.from_file(small_pnt), "generate.1.count", ["many"], seeds=1)
    assert str(info.value) == wanted == "--values: 'many' is not a number"


def test_set_keeps_the_type_and_takes_keys_left_at_their_default(small_pnt):
    scene = tps_devs.Scene.from_file(small_pnt)
    scene.set("generate.1.count", 30)
    scene.set("pnt.release_probability", 1)
    scene.set("pnt.sample_interval", 10.0)
    res = scene.run(until=50.0)
    assert res.stats["particles"] == 80
    assert res.series.t.tolist() == [0.0, 10.0, 20.0, 30.0, 40.0, 50.0]


def test_bad_scenes_and_options_have_the_cli_message(binary, small_pnt, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(small_pnt.read_text().replace("sample_interval = 5.0", "sample_interval = -5.0"))
    wanted = cli_error(binary, "run", str(bad), "--quiet", "--out", str(tmp_path / "o"))
    with pytest.raises(tps_devs.Error) as info:
        tps_devs.Scene.from_file(bad)
    assert str(info.value) == wanted
    wanted = cli_error(binary, "run", str(small_pnt), "--events", "10", "--quiet",
                       "--out", str(tmp_path / "o"))
    with pytest.raises(tps_devs.Error) as info:
        tps_devs.Scene.from_file(small_pnt).run(events=10)
    assert str(info.value) == wanted
    # The command line refuses an engine name while parsing its arguments (a usage error,
    # status 2, in clap's words); the library, which Python calls, names it in its own.
    p = cli(binary, "run", str(small_pnt), "--engine", "fast", "--quiet",
            "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "'fast'" in p.stderr, p.stderr
    with pytest.raises(tps_devs.Error) as info:
        tps_devs.Scene.from_file(small_pnt).run(engine="fast")
    assert "unknown engine 'fast'" in str(info.value)
