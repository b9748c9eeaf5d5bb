"""FMI 2.0 co-simulation: ehb's FMUs (pythonfmu), plant FMUs in ehb (fmpy).

References: fmpy's own validation of the model description (the FMI 2.0
schema, units, model structure); ``ehb simulate`` of the same maneuver on the
built-in plant (the FMUs run the same code, so the runs must agree exactly;
the issue allows 0.01 MPa RMS).
"""

from __future__ import annotations

import json
import re
import zipfile

import numpy as np
import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from fmpy import read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from ehb.cli import main  # noqa: E402
from ehb.fmi.cosim import cosimulate  # noqa: E402
from ehb.fmi.export import export_controller, export_plant  # noqa: E402
from ehb.fmi.plant_fmu import FmuPlant, parse_map  # noqa: E402
from ehb.params import PlantParams  # noqa: E402
from ehb.plant.contract import SensedPlant  # noqa: E402
from ehb.sim.controllers import make_controller  # noqa: E402
from ehb.sim.loop import simulate  # noqa: E402
from ehb.sim.maneuvers import make_maneuver  # noqa: E402


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("fmu")
    return {"plant": export_plant(d / "ehb_plant.fmu"),
            "ctrl": export_controller(d / "ehb_ctrl.fmu", "gpc-dz"),
            "pid": export_controller(d / "ehb_pid.fmu", "pid"), "dir": d}


def test_exported_fmus_pass_fmpys_validation(fmus) -> None:
    for key in ("plant", "ctrl"):
        assert validate_fmu(str(fmus[key])) == []
    md = read_model_description(str(fmus["plant"]))
    assert md.coSimulation is not None and md.fmiVersion == "2.0"
    by = {v.name: v for v in md.modelVariables}
    assert {by[n].causality for n in ("motor_pwm", "valve_pwm")} == {"input"}
    for name, unit in (("pressure_mpa", "MPa"), ("pressure_true_mpa", "MPa"),
                       ("motor_current_a", "A"), ("motor_speed_rad_s", "rad/s")):
        assert by[name].causality == "output" and by[name].unit == unit
    # every value of `ehb params`, with its unit and reason
    for name, value, unit, why in PlantParams().table():
        v = by[name]
        assert v.causality == "parameter" and float(v.start) == pytest.approx(value)
        assert why in v.description and unit in v.description


def test_cosimulation_of_both_fmus_matches_ehb_simulate(fmus) -> None:
    params = PlantParams()
    m = make_maneuver("step", duration_s=0.8)
    co = cosimulate(fmus["plant"], fmus["ctrl"], m, params)
    ref = simulate(m, make_controller("gpc-dz", params), params)
    rms = float(np.sqrt(np.mean((co.pressure - ref.pressure) ** 2)))
    assert rms < 0.01
    np.testing.assert_allclose(co.motor_pwm, ref.motor_pwm, atol=1e-12)


def test_controller_fmu_steps_at_its_own_interval(fmus) -> None:
    # a master stepping 1 ms or 5 ms sees the same commands at the 10 ms instants,
    # held in between (the PID on a ramp reference, measured pressure 0)
    from ehb.fmi.cosim import _Fmu

    outs = {}
    for h in (1e-3, 5e-3):
        c = _Fmu(fmus["pid"], "c")
        c.init({})
        n = round(0.1 / h)
        u = []
        for k in range(n):
            c.set(pressure_ref_mpa=20.0 * k * h, pressure_mpa=0.0)
            c.step(k * h, h)
            u.append(c.get("motor_pwm")[0])
        c.close()
        outs[h] = np.array(u)
    fine, coarse = outs[1e-3], outs[5e-3]
    np.testing.assert_array_equal(fine[::10], coarse[::2])
    assert np.all(fine.reshape(-1, 10) == fine[::10, None])       # held for 10 ticks
    assert len(set(fine.round(12))) > 3                            # and it does change


def test_exported_plant_back_through_the_plant_contract(fmus) -> None:
    params = PlantParams()
    m = make_maneuver("staircase", duration_s=1.0)
    with FmuPlant(fmus["plant"], start_values={"seed": 2}) as plant:
        via_fmu = simulate(m, make_controller("pid", params), params, seed=2, plant=plant)
    sensed = simulate(m, make_controller("pid", params), params, seed=2,
                      plant=SensedPlant(params, seed=2))
    builtin = simulate(m, make_controller("pid", params), params, seed=2)
    np.testing.assert_array_equal(via_fmu.pressure, sensed.pressure)
    np.testing.assert_array_equal(via_fmu.pressure_measured, sensed.pressure_measured)
    np.testing.assert_allclose(via_fmu.pressure, builtin.pressure, atol=1e-12)


def test_simulate_plant_fmu_gives_the_builtin_run(fmus, capsys) -> None:
    args = ["simulate", "--maneuver", "step", "--controller", "pid", "--duration", "1",
            "--json"]
    assert main([*args, "--plant-fmu", str(fmus["plant"])]) == 0
    via_fmu = json.loads(capsys.readouterr().out)
    assert main(args) == 0
    builtin = json.loads(capsys.readouterr().out)
    for key in ("overshoot_mpa", "rise_time_s", "t90_s", "rms_error_mpa", "motor_starts"):
        assert via_fmu[key] == pytest.approx(builtin[key], abs=1e-12)


def test_plant_fmu_errors_name_the_problem(fmus, tmp_path, capsys) -> None:
    # a model-exchange-only FMU: the exported one with its co-simulation entry renamed
    me = tmp_path / "me.fmu"
    with zipfile.ZipFile(fmus["plant"]) as src, zipfile.ZipFile(me, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb"<CoSimulation[^>]*/>",
                              b'<ModelExchange modelIdentifier="EhbPlant"/>', data)
            dst.writestr(item, data)
    with pytest.raises(ValueError, match="model-exchange FMU only; ehb needs an FMI 2.0 "
                                         "co-simulation FMU"):
        FmuPlant(me)
    with pytest.raises(ValueError, match=r"has no variable 'p_wheel' for pressure_mpa .*"
                                         r"--map pressure_mpa=VARIABLE"):
        FmuPlant(fmus["plant"], {"pressure_mpa": "p_wheel"})
    with pytest.raises(ValueError, match="write NAME=VARIABLE"):
        parse_map(["pressure_mpa"])
    with pytest.raises(ValueError, match="'speed' is not one of motor_pwm"):
        parse_map(["speed=x"])
    assert main(["simulate", "--plant-fmu", str(me)]) == 2
    assert "co-simulation" in capsys.readouterr().err
    assert main(["simulate", "--plant-fmu", str(fmus["plant"]), "--map", "valve_pwm=nope"]) == 2
    assert "--map valve_pwm=VARIABLE" in capsys.readouterr().err
    assert main(["fmu", "export", "plant", "--out", str(tmp_path / "x.zip")]) == 2
    assert "ends in .fmu" in capsys.readouterr().err


def test_controller_fmu_on_a_model_file_and_its_design(fmus, tmp_path, capsys) -> None:
    """``ehb fmu export controller --models m.toml --design c.toml``: both files travel in the
    FMU, and the co-simulation gives the commands of the same controller in ehb simulate
    (settings other than the shipped ones, so an FMU that ignored the design would differ)."""
    from dataclasses import replace

    from ehb.design import design, design_of, write_design
    from ehb.ident.modelfile import sha256_of
    from ehb.sim.controllers import MOTOR_GPC, VALVE_GPC, identified_models
    from ehb.sim.model_file import controller_from_models, load_plant_models

    m_toml, c_toml, fmu = tmp_path / "m.toml", tmp_path / "c.toml", tmp_path / "c.fmu"
    assert main(["identify", "--bench", "--out", str(m_toml)]) == 0
    models = load_plant_models(m_toml)
    res = design(models, motor_grid=[replace(MOTOR_GPC, Np=20, gamma=0.1)],
                 valve_grid=[replace(VALVE_GPC, Np=5)])
    write_design(c_toml, design_of(res, m_toml.name, sha256_of(m_toml)))
    assert main(["fmu", "export", "controller", "--out", str(fmu), "--models", str(m_toml),
                 "--design", str(c_toml)]) == 0
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        assert {"resources/ehb_models.toml", "resources/ehb_design.toml"} <= names
        assert z.read("resources/ehb_models.toml") == m_toml.read_bytes()
    params = PlantParams()
    m = make_maneuver("step", duration_s=0.8)
    co = cosimulate(fmus["plant"], fmu, m, params)
    ctrl = controller_from_models("gpc-dz", models, motor_gpc=res.motor, valve_gpc=res.valve)
    ref = simulate(m, ctrl, params)
    np.testing.assert_allclose(co.motor_pwm, ref.motor_pwm, atol=1e-12)
    shipped = simulate(m, make_controller("gpc-dz", params), params)
    assert not np.allclose(shipped.motor_pwm, ref.motor_pwm)
    assert identified_models(params).motor_model.delay_samples == models.motor_model.delay_samples
    capsys.readouterr()
    assert main(["fmu", "export", "controller", "--out", str(tmp_path / "x.fmu"),
                 "--design", str(c_toml)]) == 2
    assert "needs --models" in capsys.readouterr().err


def test_controller_fmu_keeps_a_designs_prediction_and_tracking_mode(fmus, tmp_path) -> None:
    """A controller file of ``ehb design --predict --track`` (reference prediction, the
    motor channel's tracking mode on) exported with its model file: on the built-in
    ``sine`` the co-simulation gives the commands of ``controller_from_models`` on that
    model file with the controller file's settings as read back, and they differ from
    the same settings with the mode off (an FMU that dropped the mode, or the
    prediction, would give those)."""
    from dataclasses import replace

    from ehb.control.prediction import PredictionSettings
    from ehb.design import design, design_of, load_design, write_design
    from ehb.ident.modelfile import sha256_of
    from ehb.sim.controllers import MOTOR_GPC, VALVE_GPC
    from ehb.sim.model_file import controller_from_models, load_plant_models

    m_toml, c_toml, fmu = tmp_path / "m.toml", tmp_path / "c.toml", tmp_path / "c.fmu"
    assert main(["identify", "--bench", "--out", str(m_toml)]) == 0
    models = load_plant_models(m_toml)
    res = design(models, motor_grid=[MOTOR_GPC], valve_grid=[VALVE_GPC],
                 prediction=PredictionSettings())
    d = design_of(res, m_toml.name, sha256_of(m_toml))
    d = replace(d, motor=replace(d.motor, track_ramp_steps=10))
    write_design(c_toml, d)
    d = load_design(c_toml)
    assert d.prediction is not None and d.motor.track_ramp_steps == 10
    assert main(["fmu", "export", "controller", "--out", str(fmu), "--models", str(m_toml),
                 "--design", str(c_toml)]) == 0
    params = PlantParams()
    m = make_maneuver("sine", duration_s=1.5)
    co = cosimulate(fmus["plant"], fmu, m, params)

    def run(motor):
        ctrl = controller_from_models("gpc-dz", models, motor_gpc=motor, valve_gpc=d.valve,
                                      prediction=d.prediction)
        return ctrl.name, simulate(m, ctrl, params)

    name, ref = run(d.motor)
    assert "+track" in name
    np.testing.assert_allclose(co.motor_pwm, ref.motor_pwm, atol=1e-12)
    np.testing.assert_allclose(co.valve_pwm, ref.valve_pwm, atol=1e-12)
    _, off = run(replace(d.motor, track_ramp_steps=0))
    assert not np.allclose(off.motor_pwm, ref.motor_pwm)
