"""The MuJoCo plant engine: edrm's controllers against the same arm built and stepped by MuJoCo.

The model itself (mass matrix, bias forces, actuators, kinematics, energy) is tested in test_mujoco_model.py;
here whole closed-loop runs on the two engines are held to each other, and the options MuJoCo does not model
are refused.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

import edrm
from edrm.cli import app
from edrm.errors import ConfigError
from edrm.plants import PLANT_ENGINES
from edrm.scenarios import paper, paper_urdf, ur5
from edrm.simulation import simulate_closed_loop
from edrm.studies import monte_carlo

pytest.importorskip("mujoco")

runner = CliRunner()


def _on(scenario, engine: str):
    return scenario.with_({"simulation.plant_engine": engine})


def _relative_metric_differences(a, b) -> dict[str, float]:
    """|a - b| / |b| for every metric that is not zero on both (the orientation ones are NaN for position tasks)."""
    first, second = a.metrics().as_dict(), b.metrics().as_dict()
    differences = {}
    for key, value in second.items():
        if isinstance(value, float) and np.isfinite(value) and value != 0.0:
            differences[key] = abs(first[key] - value) / abs(value)
    return differences


@pytest.mark.slow
@pytest.mark.parametrize("make", [paper, paper_urdf], ids=["paper", "paper-urdf"])
def test_the_paper_on_mujoco_follows_the_edrm_plant(make):
    on_edrm = edrm.simulate(_on(make(), "edrm"))
    on_mujoco = edrm.simulate(_on(make(), "mujoco"))
    assert on_mujoco.t.size == on_edrm.t.size == 10_001
    gap = float(np.max(np.linalg.norm(on_mujoco.h - on_edrm.h, axis=1)))
    assert gap <= 1e-5, gap
    differences = _relative_metric_differences(on_mujoco, on_edrm)
    assert differences and max(differences.values()) <= 0.01, differences
    # the runs are not trivially equal: the engines differ in the last bits, which the loop carries on
    assert not np.array_equal(on_mujoco.q, on_edrm.q)


@pytest.mark.slow
def test_ur5_on_mujoco_follows_the_edrm_plant():
    on_edrm = edrm.simulate(_on(ur5(), "edrm"))
    on_mujoco = edrm.simulate(_on(ur5(), "mujoco"))
    position_gap = float(np.max(np.linalg.norm(on_mujoco.h[:, :3] - on_edrm.h[:, :3], axis=1)))
    assert position_gap <= 1e-5, position_gap
    # the angle between the two tip orientations (R_ref cancels in exp(phi_1)^T exp(phi_2))
    relative = Rotation.from_rotvec(on_edrm.h[:, 3:]).inv() * Rotation.from_rotvec(on_mujoco.h[:, 3:])
    angle_gap = float(np.max(relative.magnitude()))
    assert angle_gap <= 1e-5, angle_gap
    differences = _relative_metric_differences(on_mujoco, on_edrm)
    assert differences and max(differences.values()) <= 0.02, differences


def _inductive_paper(substeps: int):
    """The paper with L = 2 mH on both motors (Km = Kb, as MuJoCo's dcmotor needs), 1 s."""
    return paper().with_({"motors.L": 2e-3, "simulation.substeps": substeps, "simulation.duration": 1.0})


@pytest.mark.slow
def test_mujoco_current_state_converges_at_first_order():
    """MuJoCo's dcmotor current is integrated to first order (docs/design.md section 6): halving its step halves
    the gap to edrm's plant, whose own RK4 error at these steps is far smaller.
    """
    reference = edrm.simulate(_on(_inductive_paper(40), "edrm"))
    reference_fine = edrm.simulate(_on(_inductive_paper(80), "edrm"))
    gaps = []
    for substeps in (20, 40):
        result = edrm.simulate(_on(_inductive_paper(substeps), "mujoco"))
        assert result.currents is not None
        gaps.append(float(np.max(np.abs(result.q - reference_fine.q))))
    own_error = float(np.max(np.abs(reference.q - reference_fine.q)))
    assert own_error < 1e-3 * gaps[1], (own_error, gaps)
    ratio = gaps[0] / gaps[1]
    assert 1.7 < ratio < 2.3, (gaps, ratio)  # first order: the gap shrinks in proportion to the step


def test_the_mujoco_plant_refuses_what_it_does_not_model():
    with pytest.raises(ConfigError, match=r"friction\.coulomb"):
        _on(paper().with_({"friction.coulomb": 0.1}), "mujoco").build()
    with pytest.raises(ConfigError, match=r"load"):
        _on(paper().with_({"load": {"kind": "step", "level": [0.1, 0.0]}}), "mujoco").build()
    with pytest.raises(ConfigError, match=r"Km"):
        _on(paper().with_({"motors.L": 1e-3, "motors.Kb": 0.02}), "mujoco").build()
    with pytest.raises(ConfigError, match=r"control_mode"):
        _on(paper().with_({"simulation.control_mode": "continuous"}), "mujoco").build()
    with pytest.raises(ConfigError, match=r"plant_engine.*'edrm', 'mujoco'"):
        _on(paper(), "bullet")
    # edrm's own plant models them all
    _on(paper().with_({"friction.coulomb": 0.1}), "edrm").build()


def test_the_compiled_engine_is_refused_for_the_mujoco_plant():
    built = _on(paper(), "mujoco").build()
    with pytest.raises(ConfigError, match="plant_engine = 'mujoco'"):
        simulate_closed_loop(
            plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options, engine="compiled",
        )  # fmt: skip


def test_a_missing_mujoco_install_says_how_to_install_it(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    result = runner.invoke(app, ["run", "paper", "--plant", "mujoco", "-o", str(tmp_path / "run")])
    assert result.exit_code == 2, result.output
    assert "pip install" in result.output and "edrm[mujoco]" in result.output
    assert "Traceback" not in result.output


def test_cli_run_on_the_mujoco_plant_writes_the_usual_files(tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(paper().with_({"simulation.duration": 0.5}).to_toml(), encoding="utf-8")
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(scenario), "--plant", "mujoco", "-o", str(out)])
    assert result.exit_code == 0, result.output
    for name in ("metrics.json", "timeseries.csv", "scenario.toml", "fig1_path.png"):
        assert (out / name).is_file(), name
    assert 'plant_engine = "mujoco"' in (out / "scenario.toml").read_text(encoding="utf-8")
    bad = runner.invoke(app, ["run", str(scenario), "--plant", "bullet", "-o", str(tmp_path / "bad")])
    engines = ", ".join(f"'{name}'" for name in PLANT_ENGINES)  # --plant names the option, not the scenario's key
    assert bad.exit_code == 2 and "Traceback" not in bad.output, bad.output
    text = " ".join(bad.output.split())  # the message may wrap
    assert f"--plant: 'bullet' is not allowed; one of {engines} is required" in text, bad.output
    coulomb = tmp_path / "coulomb.toml"
    coulomb.write_text(paper().with_({"friction.coulomb": 0.1}).to_toml(), encoding="utf-8")
    refused = runner.invoke(app, ["run", str(coulomb), "--plant", "mujoco", "-o", str(tmp_path / "refused")])
    assert refused.exit_code == 2 and "friction.coulomb" in refused.output, refused.output


def test_monte_carlo_trials_on_mujoco_match_those_on_the_edrm_plant():
    short = paper().with_({"simulation.duration": 1.0})
    on_edrm = monte_carlo(_on(short, "edrm"), trials=3, seed=5, workers=1)
    on_mujoco = monte_carlo(_on(short, "mujoco"), trials=3, seed=5, workers=1)
    np.testing.assert_array_equal(on_mujoco.parameters, on_edrm.parameters)  # the same sampled plants
    assert list(on_mujoco.status) == ["ok"] * 3
    columns = [i for i in range(on_edrm.metrics.shape[1]) if np.all(np.isfinite(on_edrm.metrics[:, i]))]
    np.testing.assert_allclose(on_mujoco.metrics[:, columns], on_edrm.metrics[:, columns], rtol=0.01, atol=1e-9)


def test_cli_compare_and_montecarlo_take_the_plant_option(tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(paper().with_({"simulation.duration": 0.3}).to_toml(), encoding="utf-8")
    compared = runner.invoke(
        app,
        ["compare", str(scenario), "--controllers", "proposed,inverse-dynamics-pd", "--plant", "mujoco", "-o",
         str(tmp_path / "compare")],
    )  # fmt: skip
    assert compared.exit_code == 0, compared.output
    assert (tmp_path / "compare" / "comparison.csv").is_file()
    studied = runner.invoke(
        app, ["montecarlo", str(scenario), "-n", "2", "-j", "1", "--plant", "mujoco", "-o", str(tmp_path / "mc")]
    )
    assert studied.exit_code == 0, studied.output
    assert (tmp_path / "mc" / "trials.csv").is_file()


def test_a_urdf_mujoco_cannot_import_is_refused_with_exit_code_2(monkeypatch, tmp_path):
    import mujoco

    def refuse(text, *args, **kwargs):
        raise ValueError("XML Error: Schema violation: unrecognized element\nElement 'bogus', line 3")

    monkeypatch.setattr(mujoco.MjSpec, "from_string", staticmethod(refuse))
    with pytest.raises(ConfigError, match=r"arm\.robot: MuJoCo cannot import .*unrecognized element"):
        _on(ur5().with_({"simulation.duration": 0.1}), "mujoco").build()
    scenario = tmp_path / "short.toml"
    scenario.write_text(paper_urdf().with_({"simulation.duration": 0.1}).to_toml(), encoding="utf-8")
    result = runner.invoke(app, ["run", str(scenario), "--plant", "mujoco", "-o", str(tmp_path / "run")])
    assert result.exit_code == 2, result.output
    assert "MuJoCo cannot import" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "run").exists()  # refused before any work: no folder written
