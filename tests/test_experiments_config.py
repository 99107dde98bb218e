"""Config validation, run folders and the CLI of graindem.experiments."""
import json

import pytest

from graindem.cli import build_parser
from graindem.experiments import run_experiment
from graindem.experiments.config import Field, quick_scale, read_section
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
