"""The batched simulation (issue 15) against the one-by-one code it mirrors: the plant step, the
sensors and whole closed-loop sessions, column by column."""
import dataclasses

import numpy as np
import pytest

from hyd_backstepping.control.backstepping import BacksteppingController
from hyd_backstepping.control.defaults import default_adaptation, default_settings
from hyd_backstepping.experiments.batched_loop import Column, run_batched
from hyd_backstepping.experiments.closed_loop import run
from hyd_backstepping.experiments.plant_variants import VARIANTS
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util.config_files import config_path
from hyd_msgs_util.valve_modes import LoadSide, Port
from hyd_plant_sim.batched_plant import BatchedPlant, BatchState
from hyd_plant_sim.batched_sensors import BatchedSensors
from hyd_plant_sim.plant_model import PlantModel, PlantState, Ports
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig, SensorModel

PRM = default_rig_params()
GAINS, OBS = default_settings()
ADAPT = default_adaptation(enabled=True)
TRAJ = load_trajectory_file(config_path("trajectories.yaml"))
MODE1 = Ports(Port.PUMP, Port.TANK, LoadSide.A)
VARIANT = {v.name: v for v in VARIANTS}


def random_states(rng, n, near_limits):
    """Plant states in mode 1; `near_limits`: also at the end stops, the alpha limit, the
    pressure floor, below tank pressure and above the relief."""
    x = rng.uniform(0.01, 0.49, n)
    v = rng.normal(0.0, 5e-3, n)
    p_a = rng.uniform(20e5, 120e5, n)
    p_b = rng.uniform(2.1e5, 8e5, n)
    p_l = rng.uniform(20e5, 150e5, n)
    al = rng.uniform(-0.8, 0.8, n) * PRM.alpha_max
    va = rng.normal(0.0, 0.05, n)
    if near_limits:
        x[0], v[0] = 0.0, -1e-3
        x[1], v[1] = PRM.stroke, 2e-3
        al[2], va[2] = PRM.alpha_max, 0.1
        p_a[3] = PRM.p_floor
        p_b[4] = 0.5e5
        p_a[5] = PRM.p_relief + 2e5
        p_b[6] = 1.5e5                       # below the valve's cracking pressure
    return [PlantState(*vals) for vals in zip(x, v, p_a, p_b, p_l, al, va)]


@pytest.mark.parametrize("near_limits", [False, True], ids=["free path", "general path"])
def test_a_batched_plant_step_is_the_one_by_one_step(near_limits):
    rng = np.random.default_rng(7)
    prms = [VARIANT[name].plant_params(PRM) for name in ("nominal", "tanh Coulomb", "Eo -50 %",
                                                         "air x3", "Dv +30 %", "K_Q -10 %", "nominal",
                                                         "nominal")]
    states = random_states(rng, len(prms), near_limits)
    u = rng.uniform(-10.0, 10.0, len(prms))
    p_set = rng.uniform(20e5, 150e5, len(prms))
    batch = BatchedPlant(prms)
    batch.y = np.array([[getattr(s, f) for s in states] for f in
                        ("x", "v", "p_a", "p_b", "p_l", "alpha", "alpha_dot")])
    batch.p_l_setpoint = p_set.copy()
    assert batch._rare(batch.y) == near_limits
    for _ in range(3):
        batch.step(u, 1e-3)
    for j, (prm, st) in enumerate(zip(prms, states)):
        one = PlantModel(prm, st, MODE1, p_l_setpoint=p_set[j])
        for _ in range(3):
            one.step(float(u[j]), 1e-3)
        want = np.array(one.state_tuple())
        got = batch.y[:, j]
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_batched_sensors_read_what_the_sensor_model_reads():
    configs = [SensorConfig(seed=3, pressure_noise_std=0.1e5),
               SensorConfig(seed=4, encoder_step=40e-6, encoder_raw_offset=0.1234,
                            encoder_offset=0.1234),
               SensorConfig(seed=3, adc_quantisation=False)]
    sensors = BatchedSensors(configs)
    rng = np.random.default_rng(1)
    noise = sensors.noise(5000)
    models = [SensorModel(c) for c in configs]
    for k in range(5000):
        st = [PlantState(*row) for row in zip(rng.uniform(0.0, 0.5, 3), np.zeros(3),
                                              rng.uniform(1e5, 2e7, 3), rng.uniform(1e5, 1e6, 3),
                                              rng.uniform(1e5, 2e7, 3), rng.uniform(-0.017, 0.017, 3),
                                              np.zeros(3))]
        b = sensors.measure(BatchState(*[np.array([getattr(s, f) for s in st]) for f in
                                         ("x", "v", "p_a", "p_b", "p_l", "alpha", "alpha_dot")]),
                            noise[k])
        for j, m in enumerate(models):
            s = m.measure(st[j], 0)
            assert (b.x[j], b.p_a[j], b.p_b[j], b.p_l[j], b.alpha[j]) == pytest.approx(
                (s.x, s.p_a, s.p_b, s.p_l, s.alpha), rel=1e-12, abs=1e-15)


def test_batched_sessions_equal_the_one_by_one_runs():
    """Four columns -- off and on, a plant off the model, the coarse encoder, another load -- two
    passes of a short session: the same max |e| to 0.1 um and the same estimates."""
    names = ["poly-10mm-2s"]
    off = dataclasses.replace(ADAPT, enabled=False)
    specs = [("nominal", off, 1), ("Dv, fc +30 %", ADAPT, 2), ("encoder 40 um", ADAPT, 3),
             ("load 150 bar", off, 1)]
    cols = [Column(tuple(TRAJ[n] for n in names), VARIANT[v].plant_params(PRM),
                   VARIANT[v].sensors(SensorConfig(), seed), VARIANT[v].load_pressure, a)
            for v, a, seed in specs]
    res = run_batched(cols, PRM, GAINS, OBS, passes=2)
    assert res.faults.sum() == 0
    for j, c in enumerate(cols):
        ctl = BacksteppingController(PRM, GAINS, 1e-3, OBS, adaptation=c.adaptation)
        for p in range(2):
            for i, t in enumerate(c.trajectories):
                r = run(t, ctl, PRM, c.sensors, load_pressure=c.load_pressure, plant_prm=c.plant)
                assert r.max_error == pytest.approx(res.max_error[p, i, j], abs=0.1e-6)
        got, want = res.controller.estimates(j), ctl.adapt.estimates
        for name in ("dv", "fc", "f0", "kq"):
            assert getattr(got, name) == pytest.approx(getattr(want, name), rel=1e-9, abs=1e-6)
    assert res.controller.estimates(1).dv > PRM.Dv * 1.1    # the adapting column did learn
