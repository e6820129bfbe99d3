"""The grid of a parameter sweep: --vary parsing, the cells and their order, every check before any work."""

from __future__ import annotations

import json

import pytest

import edrm
from edrm.errors import ConfigError
from edrm.studies._sweep_grid import Axis, SweepGrid, parse_vary, sweep_grid

PAPER = edrm.scenarios.paper()


def typed(values):
    """Values with their exact types: 1 == 1.0 == True in Python, so an equality alone would hide a wrong type."""
    return [(type(value), value) for value in values]


# -- parse_vary -------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "key", "values"),
    [
        ("simulation.control_rate=500,1000", "simulation.control_rate", [500, 1000]),  # ints stay ints
        ("simulation.duration=0.5,1e1,2.0", "simulation.duration", [0.5, 10.0, 2.0]),  # floats stay floats
        (
            "controller.kind=proposed,inverse-dynamics-pd,smc",
            "controller.kind",
            ["proposed", "inverse-dynamics-pd", "smc"],
        ),
        ("arm.urdf=robots/ur5.urdf", "arm.urdf", ["robots/ur5.urdf"]),  # a bare path is a string too
        ('name="a, b",\'c\',"true"', "name", ["a, b", "c", "true"]),  # quoted: commas and keywords are text
        ('name="say \\"a, b\\"",c', "name", ['say "a, b"', "c"]),  # an escaped quote does not end the string
        ("simulation.computation_delay=true,false", "simulation.computation_delay", [True, False]),
        ("controller.a0=[8000,9000]", "controller.a0", [8000, 9000]),  # one array: its elements are the values
        ("controller.a0=[8000.0, 9e3]", "controller.a0", [8000.0, 9000.0]),
        ("controller.alpha=[[0.5]]", "controller.alpha", [[0.5]]),  # a single list value
        (
            "controller.gains.mu=[[236.5,5.69,0.0245],[300,6,0.03]]",
            "controller.gains.mu",
            [[236.5, 5.69, 0.0245], [300, 6, 0.03]],
        ),
        ("controller.gains.mu=[1,2,3],[4,5,6]", "controller.gains.mu", [[1, 2, 3], [4, 5, 6]]),  # lists split at commas
        (
            "path={kind='point', target=[0.5, 0.3]},{kind='point', target=[0.4, 0.3]}",
            "path",
            [{"kind": "point", "target": [0.5, 0.3]}, {"kind": "point", "target": [0.4, 0.3]}],
        ),
        ("  simulation.control_rate  =  500 ,\t1000  ", "simulation.control_rate", [500, 1000]),
        ('name="a=b"', "name", ["a=b"]),  # split at the first "=" only
        ("x=1,true", "x", [1, True]),  # true is not the number 1
    ],
)
def test_parse_vary_reads_each_value_as_toml_or_a_bare_name(text, key, values):
    axis = parse_vary(text)
    assert axis.key == key
    assert isinstance(axis.values, tuple)
    assert typed(axis.values) == typed(values)
    for got, expected in zip(axis.values, values, strict=True):
        if isinstance(expected, list):
            assert typed(got) == typed(expected)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("simulation.control_rate", "no '='"),
        ("=500,1000", "key before '=' is empty"),
        ("  =1", "key before '=' is empty"),
        ("simulation.control_rate=", "no value"),
        ("simulation.control_rate=  ", "no value"),
        ("controller.a0=[]", "array of values is empty"),
        ("simulation.control_rate=500,,1000", "an empty value"),
        ("simulation.control_rate=500,", "an empty value"),
        ("simulation.control_rate=1.2.3", "'1.2.3' is not a value"),
        ("controller.a0=[1,2", "'[1,2' is not a value"),
        ("name=two words", "'two words' is not a value"),
        ('name="open', "is not a value"),
        ("controller.kind=[smc,tde]", "is not a value"),  # strings inside an array must be quoted
        ("x=1\ny=2", "is not a value"),  # one value, not a TOML document
        ("simulation.control_rate=500,1000,500", "500 is given twice"),
        ("simulation.control_rate=500,500.0", "given twice"),  # the same number once validated
        ("controller.kind=smc,'smc'", "'smc' is given twice"),
        ("controller.a0=[8000,8000]", "given twice"),
        ("controller.gains.mu=[[1,2,3],[1,2,3]]", "given twice"),
    ],
)
def test_parse_vary_refuses_bad_text_naming_the_option_and_the_text(text, message):
    with pytest.raises(ConfigError) as error:
        parse_vary(text)
    assert message in str(error.value)
    assert f"--vary {text!r}" in str(error.value)


def test_an_axis_made_directly_is_checked_too():
    assert Axis("x", [1, 2]).values == (1, 2)  # a list becomes the tuple the field says
    with pytest.raises(ConfigError, match="no value"):
        Axis("x", ())
    with pytest.raises(ConfigError, match="given twice"):
        Axis("x", (1, 1))
    with pytest.raises(ConfigError, match="dotted config key"):
        Axis(" ", (1,))


# -- sweep_grid -------------------------------------------------------------------------------------------------------


def test_two_axes_give_every_cell_in_row_major_order_with_its_values_set():
    grid = sweep_grid(PAPER, ["simulation.control_rate=500,1000", "controller.kind=proposed,smc"])
    assert isinstance(grid, SweepGrid)
    assert [axis.key for axis in grid.axes] == ["simulation.control_rate", "controller.kind"]
    expected = [(500, "proposed"), (500, "smc"), (1000, "proposed"), (1000, "smc")]  # the last axis fastest
    assert [cell.values for cell in grid.cells] == expected
    assert [cell.index for cell in grid.cells] == [0, 1, 2, 3]
    for cell, (rate, kind) in zip(grid.cells, expected, strict=True):
        assert cell.scenario.simulation.control_rate == rate
        assert cell.scenario.controller.kind == kind
        assert cell.scenario.simulation.duration == PAPER.simulation.duration  # the rest is the base's
    assert grid.labels() == [{"simulation.control_rate": r, "controller.kind": k} for r, k in expected]
    description = json.loads(json.dumps(grid.to_json()))
    assert description == {
        "base": "paper",
        "keys": ["simulation.control_rate", "controller.kind"],
        "values": [[500, 1000], ["proposed", "smc"]],
        "cells": 4,
    }
    assert grid.base is PAPER
    assert PAPER == edrm.scenarios.paper()  # the base is unchanged
    assert PAPER.simulation.control_rate == 1000.0 and PAPER.controller.kind == "proposed"


def test_three_axes_and_axis_objects():
    grid = sweep_grid(
        PAPER,
        [
            Axis("simulation.duration", (0.5, 1.0)),
            "controller.a0=[8000,9000,10000]",
            "controller.corrective=true,false",
        ],
    )
    assert len(grid.cells) == 12
    assert grid.cells[5].values == (0.5, 10000, False)  # 5 = 0*6 + 2*2 + 1
    assert grid.cells[5].scenario.controller.a0 == 10000.0
    assert grid.cells[5].scenario.controller.corrective is False
    assert grid.cells[6].values == (1.0, 8000, True)


def test_a_list_valued_key_takes_one_list_per_cell():
    grid = sweep_grid(PAPER, ["controller.gains.mu=[[236.5,5.69,0.0245],[300,6,0.03]]"])
    assert [list(cell.scenario.controller.gains.mu) for cell in grid.cells] == [[236.5, 5.69, 0.0245], [300, 6, 0.03]]


def test_an_unknown_key_is_refused_with_the_documented_keys_closest_to_it():
    with pytest.raises(ConfigError) as error:
        sweep_grid(PAPER, ["simulation.control_rte=500,1000"])
    message = str(error.value)
    assert "--vary simulation.control_rte" in message and "unknown key" in message
    assert "did you mean 'simulation.control_rate'" in message
    with pytest.raises(ConfigError, match=r"unknown key; the keys are listed in the config reference"):
        sweep_grid(PAPER, ["zzzz=1"])


def test_table_entries_and_whole_sections_are_known_keys():
    grid = sweep_grid(PAPER, ["nominal.factors.m1=0.9,1.1", "uncertainty.parameters.R.spread=0.1,0.2"])
    assert grid.cells[1].scenario.uncertainty.parameters["R"].spread == 0.2
    assert grid.cells[2].scenario.nominal.factors["m1"] == 1.1
    grid = sweep_grid(PAPER, ["path={kind='point', target=[0.5, 0.3]},{kind='point', target=[0.4, 0.3]}"])
    assert [list(cell.scenario.path.target) for cell in grid.cells] == [[0.5, 0.3], [0.4, 0.3]]


def test_the_same_key_twice_overlapping_keys_and_no_axis_are_refused():
    with pytest.raises(ConfigError, match=r"--vary simulation\.control_rate is given twice"):
        sweep_grid(PAPER, ["simulation.control_rate=500", "controller.kind=smc", " simulation.control_rate = 1000"])
    with pytest.raises(ConfigError, match=r"--vary path and --vary path\.radius overlap"):
        sweep_grid(PAPER, ["path={kind='point', target=[0.5, 0.3]}", "path.radius=0.1"])
    with pytest.raises(ConfigError, match="no axis"):
        sweep_grid(PAPER, [])


def test_a_value_of_the_wrong_type_names_the_key_and_the_value():
    with pytest.raises(ConfigError) as error:
        sweep_grid(PAPER, ["controller.kind=proposed", "simulation.control_rate=500,fast,-1"])
    message = str(error.value)
    assert "2 values are not allowed" in message  # every bad value at once
    assert "--vary simulation.control_rate='fast'" in message and "valid number" in message
    assert "--vary simulation.control_rate=-1" in message and "greater than 0" in message
    with pytest.raises(ConfigError, match=r"controller\.kind: 'pid' is not allowed"):
        sweep_grid(PAPER, ["controller.kind=proposed,pid"])


def test_an_invalid_combination_is_reported_before_any_work_naming_the_cell():
    with pytest.raises(ConfigError) as error:
        sweep_grid(PAPER, ["simulation.control_mode=sampled,continuous", "simulation.computation_delay=true"])
    message = str(error.value)
    assert "1 of 2 cells is invalid" in message
    assert "cell 1 (simulation.control_mode='continuous', simulation.computation_delay=True): " in message
    assert "computation delay" in message
    assert "cell 0" not in message


def test_every_invalid_cell_is_reported_together():
    with pytest.raises(ConfigError) as error:
        sweep_grid(
            PAPER,
            [
                "simulation.control_mode=sampled,continuous",
                "simulation.computation_delay=false,true",
                "controller.kind=proposed,tde",
            ],
        )
    message = str(error.value)
    assert "3 of 8 cells are invalid" in message
    bad = [line.split(" (")[0].removeprefix("  - ") for line in message.splitlines()[1:]]
    assert bad == ["cell 5", "cell 6", "cell 7"]
    assert (
        "cell 5 (simulation.control_mode='continuous', simulation.computation_delay=False, controller.kind='tde')"
        in (message)
    )
    assert "needs simulation.control_mode = 'sampled'" in message


def test_a_value_at_odds_with_the_base_is_judged_in_its_cells_where_another_axis_may_fix_it():
    continuous = PAPER.with_({"simulation.control_mode": "continuous"})
    with pytest.raises(ConfigError) as error:  # tde needs sampled: wrong with the base, right with sampled
        sweep_grid(continuous, ["controller.kind=proposed,tde", "simulation.control_mode=sampled,continuous"])
    message = str(error.value)
    assert "1 of 4 cells is invalid" in message
    assert "cell 3 (controller.kind='tde', simulation.control_mode='continuous')" in message


def test_the_plant_engine_is_a_valid_axis():
    grid = sweep_grid(PAPER, ["simulation.plant_engine=edrm,mujoco"])
    assert [cell.scenario.simulation.plant_engine for cell in grid.cells] == ["edrm", "mujoco"]
    assert grid.common_parameters()


def test_common_parameters_says_whether_every_cell_samples_the_same_labels():
    assert sweep_grid(PAPER, ["uncertainty.parameters.R.spread=0.1,0.2"]).common_parameters()
    grid = sweep_grid(PAPER, ["uncertainty.parameters={m1={}},{m1={spread=0.1}}"])
    assert grid.common_parameters()  # another spread, the same labels
    grid = sweep_grid(PAPER, ["simulation.control_rate=500,1000", "uncertainty.parameters={m1={}},{R={}}"])
    assert not grid.common_parameters()  # m1 against R_1, R_2
    tied = PAPER.with_({"uncertainty.parameters": {"Km": {}}})
    grid = sweep_grid(tied, ["uncertainty.tie_kb_to_km=false,true"])
    assert not grid.common_parameters()  # the tied Kb_1, Kb_2 are labels of their own
