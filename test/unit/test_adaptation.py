"""The adaptive backstepping law without ROS (issue 15): the identifier's convergence, projection
and freezing on its own, then closed on the simulator core with plants that differ from the
controller's model."""
import dataclasses
import math

import numpy as np
import pytest

from hyd_backstepping.control.adaptation import (FROZEN_AT_REST, FROZEN_BAD_INPUT, FROZEN_OFF,
                                                 FROZEN_SATURATED, Adaptation, AdaptationSettings,
                                                 Estimates, model_estimates)
from hyd_backstepping.control.backstepping import BacksteppingController
from hyd_backstepping.control.defaults import default_adaptation, default_settings
from hyd_backstepping.experiments.closed_loop import run
from hyd_backstepping.experiments.plant_variants import VARIANTS
from hyd_backstepping.experiments.robustness import RESOLUTION
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util.config_files import config_path, load_yaml
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig

PRM = default_rig_params()
GAINS, OBS = default_settings()
ADAPT = default_adaptation(enabled=True)
TRAJ = load_trajectory_file(config_path("trajectories.yaml"))
TEST_SET = load_yaml(config_path("trajectories.yaml"))["test_set"]
NOISY = SensorConfig(pressure_noise_std=0.1e5)
VARIANT = {v.name: v for v in VARIANTS}


def identifier(**kw) -> Adaptation:
    return Adaptation(PRM, model_estimates(PRM), dataclasses.replace(ADAPT, **kw))


def feed(a: Adaptation, truth: Estimates, seconds: float, dt: float = 1e-3, kq_true: float = 1.0,
         noise: float = 0.0, seed: int = 0) -> None:
    """Drive the identifier with the residuals a rig of `truth` gives along a sine motion."""
    rng = np.random.default_rng(seed)
    for k in range(int(seconds / dt)):
        t = k * dt
        v = 8e-3 * math.sin(2 * math.pi * 0.4 * t)
        vd = v
        sigma = math.tanh(vd / PRM.v_coulomb)
        force = truth.force(v, sigma) + noise * rng.standard_normal()
        alpha = PRM.A1 * v / (PRM.KQ * kq_true)
        a.update(v, sigma, force, alpha, PRM.A1 * v, 50e5, dt, False, 1e-4, vd)


def test_identifier_converges_to_the_rig_from_the_model_with_noise():
    truth = Estimates(PRM.Dv * 1.3, PRM.fc * 0.8, 1500.0)
    a = identifier(dead_zone=0.0)
    # slowest along Dv - fc: v and sign(v) are alike on a sine (time constant ~17 s here)
    feed(a, truth, 120.0, kq_true=0.9, noise=500.0)
    e = a.estimates
    assert e.dv == pytest.approx(truth.dv, rel=0.005)
    assert e.fc == pytest.approx(truth.fc, abs=60.0)
    assert e.f0 == pytest.approx(truth.f0, abs=60.0)
    assert e.kq == pytest.approx(0.9, abs=0.005)


def test_the_dead_zone_holds_the_estimates_on_noise_and_learns_beyond_it():
    """Residuals of pure noise (the model fits: 470 N per sample, 0.1 bar) barely move the
    estimates -- under a tenth of what they wander without the dead zone; a 1 kN force error still
    moves them, to within the dead zone."""
    moved = {}
    for dz in (0.0, ADAPT.dead_zone):
        a = identifier(dead_zone=dz)
        feed(a, model_estimates(PRM), 30.0, noise=470.0)
        moved[dz] = abs(a.estimates.f0 - PRM.fc) + abs(a.estimates.fc)
    assert moved[ADAPT.dead_zone] < 0.1 * moved[0.0] and moved[0.0] > 10.0, moved
    truth = dataclasses.replace(model_estimates(PRM), f0=PRM.fc + 1000.0)
    feed(a, truth, 30.0, noise=470.0)
    assert truth.f0 - ADAPT.dead_zone - 60.0 < a.estimates.f0 < truth.f0


def test_projection_keeps_the_estimates_in_their_bounds():
    a = identifier(fc_max=2000.0, f0_min=-100.0)
    feed(a, Estimates(PRM.Dv, 5000.0, -3000.0), 30.0)
    assert a.estimates.fc == 2000.0 and a.estimates.f0 == -100.0


@pytest.mark.parametrize("why", ["off", "hold", "saturated", "rest", "nan"])
def test_frozen_estimates_do_not_move(why):
    a = identifier(enabled=why != "off")
    if why == "hold":
        a.hold = "manual override"
    start = a.estimates
    for k in range(2000):
        v = 0.0 if why == "rest" else 5e-3
        force = math.nan if why == "nan" else 9e4
        a.update(v, 0.0, force, 0.0, 0.0, 50e5, 1e-3, why == "saturated", 10e-6, v)
    assert a.estimates == start
    assert a.frozen == {"off": FROZEN_OFF, "hold": "manual override", "saturated": FROZEN_SATURATED,
                        "rest": FROZEN_AT_REST, "nan": FROZEN_BAD_INPUT}[why]


def test_at_rest_outside_an_encoder_step_it_learns():
    a = identifier()
    for _ in range(2000):
        a.update(0.0, 0.0, PRM.fc + 1000.0, 0.0, 0.0, 50e5, 1e-3, False, 30e-6, 0.0)
    assert a.frozen == "" and a.estimates.f0 > PRM.fc + 1000.0 - ADAPT.dead_zone - 10.0


def runs(controller, plant, names, sensors=NOISY, passes=1):
    """Max |e| [m] of each named trajectory on the last pass (one controller: the estimates carry
    over from run to run, the observers restart)."""
    for _ in range(passes):
        out = [run(TRAJ[n], controller, PRM, sensors, plant_prm=plant) for n in names]
    return [r.max_error for r in out], out


@pytest.mark.parametrize("variant", ["Dv, fc +30 %", "tanh Coulomb"])
def test_adaptation_brings_a_mismatched_plant_back_to_the_nominal_figures(variant):
    """The issue's two cases (59 and 70 um on this sine without adaptation): on the second run
    (the estimates learnt on the first) within 20 um, and the estimates near the plant's. The
    whole table: the robustness job (README)."""
    plant = VARIANT[variant].plant_params(PRM)
    names = ["sine-2mm-0.5Hz"]
    fixed, _ = runs(BacksteppingController(PRM, GAINS, 1e-3, OBS), plant, names)
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS, adaptation=ADAPT)
    learnt, out = runs(c, plant, names, passes=2)
    assert fixed[0] > 50e-6, fixed
    assert learnt[0] < 20e-6, learnt
    assert out[0].faults == 0
    e = c.adapt.estimates
    if variant.startswith("Dv"):
        assert e.dv == pytest.approx(plant.Dv, rel=0.1)
        assert e.f0 == pytest.approx(plant.fc, rel=0.15)
    else:
        # on its way from (fc 0, f0 3596) to the plant's (3596, 0) after 20 s of motion
        assert e.fc > 0.7 * PRM.fc and abs(e.f0) < 0.3 * PRM.fc, e


def test_nominal_plant_with_adaptation_keeps_the_nominal_figures():
    """On the plant the model describes the estimates stay put (the dead zone) and the figures are
    the nominal ones, within the resolution of a max |e| figure (robustness.RESOLUTION)."""
    names = ["sine-2mm-0.5Hz", "poly-10mm-2s"]
    fixed, _ = runs(BacksteppingController(PRM, GAINS, 1e-3, OBS), PRM, names, SensorConfig())
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS, adaptation=ADAPT)
    learnt, _ = runs(c, PRM, names, SensorConfig())
    assert max(learnt) <= 11e-6, learnt
    assert all(b <= a + RESOLUTION for a, b in zip(fixed, learnt)), (fixed, learnt)
    e, m = c.adapt.estimates, model_estimates(PRM)
    assert abs(e.dv - m.dv) < 1e-3 * m.dv and abs(e.f0 - m.f0) < 20.0 and abs(e.fc) < 20.0


def test_estimates_survive_a_restart_of_the_observers():
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS, adaptation=ADAPT)
    plant = dataclasses.replace(PRM, Dv=PRM.Dv * 1.3)
    run(TRAJ["sine-2mm-0.5Hz"], c, PRM, NOISY, plant_prm=plant)
    learnt = c.adapt.estimates
    assert learnt.dv > PRM.Dv * 1.1  # on its way to the plant's 1.3 (10 s: not there yet)
    c.reset()
    assert c.adapt.estimates == learnt


def test_switching_adaptation_on_mid_run_gives_no_jump_in_u():
    traj = TRAJ["sine-2mm-0.5Hz"]
    plant = dataclasses.replace(PRM, Dv=PRM.Dv * 1.3, fc=PRM.fc * 1.3)
    c = BacksteppingController(PRM, GAINS, 1e-3, OBS, adaptation=dataclasses.replace(ADAPT, enabled=False))

    def switch(k, sim):
        if k == 5000:
            c.adapt.configure(ADAPT)
    r = run(traj, c, PRM, NOISY, plant_prm=plant, on_step=switch)
    du = np.abs(np.diff(r.u))
    around = du[4990:5250].max()
    elsewhere = np.percentile(du[1000:4900], 99.9)
    assert around < 2.0 * elsewhere, (around, elsewhere)
    assert c.adapt.updates > 0
    late = np.abs(r.x_true[8000:] - r.x_ref[8000:]).max()
    early = np.abs(r.x_true[3000:5000] - r.x_ref[3000:5000]).max()
    assert late < 0.5 * early, (early, late)


@pytest.mark.parametrize("source", ["reference", "estimate"])
def test_the_friction_follows_the_velocitys_sign_from_the_reference_or_the_estimate(source):
    """The controller's model with the sign-following (tanh) friction on such a plant: the nominal
    figure, with the sign taken from x_d' or from the estimated velocity (70 um with the
    constant friction of eq. 21, test above)."""
    coulomb = dataclasses.replace(PRM, friction_model="coulomb")
    c = BacksteppingController(coulomb, GAINS, 1e-3, OBS, friction_sign=source)
    r = run(TRAJ["sine-2mm-0.5Hz"], c, coulomb, NOISY)
    assert r.max_error < 12e-6 and r.faults == 0, r.summary()


def test_the_adaptation_learns_only_while_the_pump_follows_this_controller():
    from hyd_msgs_util.selector_state import UNHEARD, SelectorState, controller_drives_pump, state_from_values
    ok = SelectorState(stopped=False, mode=1, returning=False, manual=False)
    assert controller_drives_pump(ok, 1) == ""
    assert "no selector state" in controller_drives_pump(UNHEARD, 1)
    assert controller_drives_pump(dataclasses.replace(ok, stopped=True), 1) == "all-stop latched"
    assert controller_drives_pump(dataclasses.replace(ok, manual=True), 1) == "manual override"
    assert "not mode 1" in controller_drives_pump(dataclasses.replace(ok, mode=2), 1)
    assert "not mode 1" in controller_drives_pump(dataclasses.replace(ok, returning=True), 1)
    # a state without the manual flag counts as manual: fail closed
    base = {"stopped": "False", "mode": "1", "returning": "False"}
    assert state_from_values(base).manual
    assert not state_from_values({**base, "manual": "False"}).manual
