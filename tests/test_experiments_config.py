"""Config validation, run folders and the CLI of graindem.experiments."""
import json
from pathlib import Path

import pytest

from graindem.cli import build_parser
from graindem.experiments import check_experiment, run_experiment
from graindem.experiments.config import Field, load_config, quick_scale, read_section
from graindem.experiments.runfolder import RunFolder

SPEED = {"speed": Field(dimension="speed", unit="mm/min", min=1e-6, max=1.0, default=2.5e-4)}


def test_units_are_read_in_si():
    assert read_section({"c": {"speed": "15 mm/min"}}, "c", SPEED)["speed"] == pytest.approx(2.5e-4)
    assert read_section({}, "c", SPEED)["speed"] == pytest.approx(2.5e-4)


@pytest.mark.parametrize("value, words", [("5 m/s", ["c.speed", "5 m/s", "allowed"]),
                                          ("15 mm", ["c.speed", "speed"]),
                                          ("fast", ["c.speed", "fast"])])
def test_bad_values_name_the_field_value_and_range(value, words):
    with pytest.raises(ValueError) as err:
        read_section({"c": {"speed": value}}, "c", SPEED)
    for w in words:
        assert w in str(err.value)


def test_unknown_fields_and_kinds_are_refused():
    with pytest.raises(ValueError, match="spede"):
        read_section({"c": {"spede": "1 mm/min"}}, "c", SPEED)
    with pytest.raises(ValueError, match="kind"):
        run_experiment("shear_cell", {})
    with pytest.raises(ValueError, match="repose.mass"):
        run_experiment("repose", {"repose": {"mass": "-3 g"}})


def test_quick_scale():
    assert quick_scale({}, 0.2) == 1.0
    assert quick_scale({"quick": True}, 0.2) == 0.2
    assert quick_scale({"quick": 0.5}, 0.2) == 0.5
    with pytest.raises(ValueError, match="quick"):
        quick_scale({"quick": 3}, 0.2)


def test_interrupted_run_folder_is_consistent_and_marked(tmp_path):
    saved = []
    with pytest.raises(KeyboardInterrupt):
        with RunFolder(tmp_path / "run", "repose", {"repose": {"mass": "5 g"}}, seed=7) as folder:
            folder.on_interrupt.append(lambda: (saved.append(1), folder.write_csv("t.csv", {"a": [1, 2]})))
            raise KeyboardInterrupt
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["state"] == "incomplete" and run["seed"] == 7 and len(run["input_hash"]) == 64
    assert saved and (tmp_path / "run" / "t.csv").read_text().startswith("a\n")
    assert not list((tmp_path / "run").glob(".*.tmp"))


def test_cli_has_run():
    args = build_parser().parse_args(["run", "drop-weight", "x.toml", "--seed", "3", "--quick"])
    assert args.kind == "drop-weight" and args.seed == 3 and args.quick


EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "zhoumai22" / "experiments"


@pytest.mark.parametrize("kind", ["repose", "compression", "drop_weight", "roller_mill"])
def test_check_takes_the_example_configs(kind):
    check_experiment(kind, EXAMPLES / f"{kind}.toml")


@pytest.mark.parametrize("kind, section, key, value, words", [
    ("repose", "repose", "mass", "-3 g", "repose.mass = '-3 g' is out of range"),
    ("repose", "repose", "opening", "60 mm", "repose.opening = 60 mm must be shorter than repose.upper_length"),
    ("repose", "grains", "spheres_per_grain", 30, "grains.spheres_per_grain = 30 is out of range"),
    ("compression", "compression", "speed", "0 mm/min", "compression.speed = '0 mm/min' is out of range"),
    ("compression", "compare", "grain", "C9-99", "compare.grain = 'C9-99' is not in"),
    ("compression", "output", "threads", -1, "output.threads = -1 is out of range"),
    ("drop_weight", "drop_weight", "grains", 0, "drop_weight.grains = 0 is out of range"),
    ("roller_mill", "mill", "feed_height", "130 mm", "mill.feed_height = 130 mm reaches above the rolls"),
    ("roller_mill", "mill", "roll_length", "3 mm", "mill.roll_length = 3 mm is shorter than the longest grain"),
    ("roller_mill", "wall", "poisson", 0.7, "wall.poisson = 0.7 is out of range"),
])
def test_check_refuses_what_the_run_refuses_with_its_message(kind, section, key, value, words):
    config = load_config(EXAMPLES / f"{kind}.toml")
    config.setdefault(section, {})[key] = value
    with pytest.raises(ValueError) as checked:
        check_experiment(kind, config)
    with pytest.raises(ValueError) as ran:
        run_experiment(kind, config)
    assert words in str(checked.value) and str(checked.value) == str(ran.value)
