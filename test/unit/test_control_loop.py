"""The pump-command loop (control/loop.py) with real laws -- the backstepping controller, the PID
and the relay sweep -- and real samples: what it answers, and when 0 V with a fault."""
import dataclasses
import math

import pytest

from hyd_backstepping.control.backstepping import BacksteppingController
from hyd_backstepping.control.defaults import default_settings
from hyd_backstepping.control.loop import (REFERENCE_WAIT_WALL_NS, Answer, LoopEvents,
                                           LoopSettings, PumpCommandLoop)
from hyd_backstepping.control.loop_sweep import CLOCK_RESTART, SweepLaw
from hyd_backstepping.control.pid import PidController, PidSettings
from hyd_backstepping.identification.relay import PidGains
from hyd_backstepping.identification.sweep import ABORTED, IdentificationSettings, MOVE
from hyd_backstepping.reference.generator import RUNNING, Status
from hyd_msgs_util.sample import MeasuredSample
from hyd_plant_sim.rig_params import default_rig_params

MS = 1_000_000
T0 = 5_000 * MS                     # the first sample's stamp [ns]
SETTINGS = LoopSettings(stale_after_ns=100 * MS, reference_timeout_ns=2 * MS,
                        reference_max_age_ns=20 * MS)
REST = (0.25, 0.0, 0.0, 0.0)        # reference point at rest at 250 mm


def sample(stamp_ns: int, x: float = 0.25, p_a: float = 52.2e5) -> MeasuredSample:
    """The rig at rest near 250 mm under 50 bar load (the readings of a resting piston)."""
    return MeasuredSample(stamp_ns, x, p_a, 1.98e5, 50e5, 0.0, False, False, x)


def backstepping() -> BacksteppingController:
    gains, obs = default_settings()
    return BacksteppingController(default_rig_params(), gains, 1e-3, obs)


def pid() -> PidController:
    return PidController(PidSettings(PidGains("PID", 2000.0, 0.5, 0.01)), 1e-3)


class Told(LoopEvents):
    def __init__(self):
        self.faults, self.restarts, self.unanswered = [], 0, []

    def fault(self, reason):
        self.faults.append(reason)

    def clock_restarted(self):
        self.restarts += 1

    def resent_unanswered(self, stamp_ns, pending):
        self.unanswered.append((stamp_ns, pending))


def tracking_loop(law, settings=SETTINGS):
    told = Told()
    return PumpCommandLoop(law, MS, settings, True, told), told


def feed(loop, stamp_ns, point=REST, s=None, wall_ns=0):
    """The reference point for `stamp_ns` (if any), then the sample; the answers."""
    if point is not None:
        assert loop.on_reference([(stamp_ns, point)]) == []
    return loop.on_sample(s or sample(stamp_ns), stamp_ns, wall_ns)


@pytest.mark.parametrize("make", [backstepping, pid])
def test_every_sample_is_answered_with_the_laws_command(make):
    loop, told = tracking_loop(make())
    twin = make()
    for k in range(50):
        s = sample(T0 + k * MS, x=0.25 + 1e-6 * k)
        (a,) = feed(loop, s.stamp_ns, s=s)
        assert a == Answer(s.stamp_ns, twin.update(s, REST).u, "", False)
    assert loop.commands == 50 and loop.faults == 0 and loop.fault == ""
    assert loop.stats.n == 50 and loop.stats.max_abs == pytest.approx(49e-6)


def test_a_resent_sample_is_answered_again_the_same_way_without_running_the_law():
    loop, told = tracking_loop(backstepping())
    twin = backstepping()
    for k in range(3):
        s = sample(T0 + k * MS, x=0.25 + 2e-5 * k)
        (first,) = feed(loop, s.stamp_ns, s=s)
        twin.update(s, REST)
        assert loop.on_sample(s, s.stamp_ns, 0) == [first._replace(resend=True)]
    assert loop.commands == 3 and loop.samples == 6
    # the law ran once per sample: the next answer is the twin's, which saw each sample once
    s = sample(T0 + 3 * MS, x=0.2501)
    assert feed(loop, s.stamp_ns, s=s)[0].u == twin.update(s, REST).u
    assert told.restarts == 0


def test_a_resent_sample_that_still_waits_for_its_reference_gets_no_second_answer():
    loop, told = tracking_loop(backstepping())
    s = sample(T0)
    assert loop.on_sample(s, T0, 0) == [] and loop.pending
    assert loop.on_sample(s, T0, 0) == []
    assert told.unanswered == [(T0, True)]
    (a,) = loop.on_reference([(T0, REST)])
    assert a.stamp_ns == T0 and a.fault == "" and not loop.pending


def restarted_output(loop, twin_factory, stamp_ns):
    """After a restart the first answer equals a fresh law's answer to the same sample."""
    (a,) = feed(loop, stamp_ns)
    assert a.u == twin_factory().update(sample(stamp_ns), REST).u
    return a


def run_30_samples(loop):
    for k in range(30):
        feed(loop, T0 + k * MS, s=sample(T0 + k * MS, x=0.25 - 1e-5 * k))
    loop.on_reference([(T0 + k * MS, REST) for k in range(30, 60)])   # sent ahead, as the node does


@pytest.mark.parametrize("make", [backstepping, pid])
def test_a_clock_restart_resets_the_law_and_drops_the_old_clocks_references(make):
    loop, told = tracking_loop(make())
    run_30_samples(loop)
    # the simulator resets: stamps start again at 0; the old points are worthless
    assert loop.on_sample(sample(0), 0, 0) == []   # it waits for a point of its own
    assert told.restarts == 1 and loop.pending
    # a point the reference node sent for the old clock, arriving late, is ignored
    assert loop.on_reference([(T0 + 60 * MS, REST)]) == [] and loop.refs.ignored == 1
    # the reference node restarts its stream with the new clock: the waiting sample's point
    (a,) = loop.on_reference([(0, REST), (MS, REST)])
    assert a.u == make().update(sample(0), REST).u          # the law started again
    twin = make()
    twin.update(sample(0), REST)
    (b,) = loop.on_sample(sample(MS), MS, 0)
    assert b.u == twin.update(sample(MS), REST).u


@pytest.mark.parametrize("make", [backstepping, pid])
def test_the_sample_that_restarts_the_clock_is_not_judged_by_the_old_one(make):
    """Lockstep: the node clock is the old simulated time until the new /clock comes, and that
    may come after the reset's first sample -- which then looked seconds old."""
    loop, told = tracking_loop(make(), dataclasses.replace(SETTINGS, simulated_clock=True))
    run_30_samples(loop)
    loop.on_reference([(0, REST), (MS, REST)])              # the new stream, sent ahead
    (a,) = loop.on_sample(sample(0), T0 + 5_000 * MS, 0)    # the node clock not back yet
    assert a.fault == "" and a.u == make().update(sample(0), REST).u and told.faults == []
    # the next sample is judged again (the clock has had every chance to follow)
    (b,) = loop.on_sample(sample(MS), T0 + 5_000 * MS, 0)
    assert b.u == 0.0 and b.fault.startswith("stale sample")


@pytest.mark.parametrize("make", [backstepping, pid])
def test_in_real_time_a_sample_stamped_back_in_time_is_judged_stale(make):
    """The lockstep exemption above is for a simulated clock only: in real time the node clock
    is the wall's, and a sample that looks like a restart but is seconds old is old."""
    loop, told = tracking_loop(make())
    run_30_samples(loop)
    loop.on_reference([(0, REST), (MS, REST)])
    (a,) = loop.on_sample(sample(0), T0 + 5_000 * MS, 0)
    assert a.u == 0.0 and a.fault.startswith("stale sample")


def test_after_a_clock_restart_a_stream_begun_before_it_counts():
    loop, told = tracking_loop(pid())
    run_30_samples(loop)
    # the reference node saw the new clock first: its new stream came before the first sample
    loop.on_reference([(k * MS, (0.2505, 0.0, 0.0, 0.0)) for k in range(5)])
    (a,) = loop.on_sample(sample(0), 0, 0)
    assert told.restarts == 1 and a.u == pid().update(sample(0), (0.2505, 0.0, 0.0, 0.0)).u


def test_the_same_stamp_with_other_readings_is_a_restart_not_a_resend():
    loop, told = tracking_loop(backstepping())
    for k in range(10):
        feed(loop, T0 + k * MS)
    last = T0 + 9 * MS
    other = sample(last, x=0.2, p_a=60e5)
    loop.on_reference([(last + MS, REST)])            # a point of the old stream, after it
    assert loop.on_sample(other, last, 0) == []       # the restart dropped the old clock's points
    assert told.restarts == 1


@pytest.mark.parametrize("make", [backstepping, pid])
def test_a_stale_sample_gets_zero_volts_and_a_fault(make):
    loop, told = tracking_loop(make())
    feed(loop, T0, s=sample(T0, x=0.2499))
    assert loop.law.u != 0.0
    loop.on_reference([(T0 + MS, REST)])
    (a,) = loop.on_sample(sample(T0 + MS), T0 + MS + 150 * MS, 0)
    assert a.u == 0.0 and a.stamp_ns == T0 + MS and a.fault.startswith("stale sample (150.0 ms")
    assert loop.law.u == 0.0 and loop.faults == 1 and loop.run_faults == 1
    assert told.faults == [a.fault]
    (b,) = feed(loop, T0 + 2 * MS)
    assert b.fault == "" and loop.fault == ""


def test_a_missing_reference_waits_then_gets_zero_volts_and_a_fault():
    loop, told = tracking_loop(backstepping())
    assert loop.on_sample(sample(T0), T0, 0) == []
    assert loop.on_timer(T0 + MS, 0) == []                  # within reference_timeout_ns
    (a,) = loop.on_timer(T0 + 3 * MS, 0)
    assert (a.stamp_ns, a.u) == (T0, 0.0)
    assert a.fault == "no reference for the sample (no points)"
    assert loop.law.u == 0.0 and loop.faults == 1 and not loop.pending


def test_a_missing_reference_ends_its_wait_by_wall_time_in_lockstep():
    loop, _ = tracking_loop(backstepping())
    assert loop.on_sample(sample(T0), T0, wall_ns=0) == []
    assert loop.on_timer(T0, REFERENCE_WAIT_WALL_NS) == []  # the node clock stands still
    (a,) = loop.on_timer(T0, REFERENCE_WAIT_WALL_NS + 1)
    assert a.fault.startswith("no reference for the sample")


def test_a_near_reference_is_carried_forward_and_later_points_end_the_wait_at_once():
    loop, _ = tracking_loop(pid())
    feed(loop, T0, point=(0.25, 0.01, 0.0, 0.0))
    # points for later stamps came, not the one for this sample: it does not wait
    loop.on_reference([(T0 + 5 * MS, (0.25, 0.01, 0.0, 0.0))])
    (a,) = loop.on_sample(sample(T0 + 4 * MS), T0 + 4 * MS, 0)
    assert a.fault == "" and loop.extrapolated == 1
    assert loop.stats.max_abs == pytest.approx(0.01 * 1e-3)   # x_d carried by v_d 1 ms back
    # too far from every point: 0 V
    loop.on_reference([(T0 + 200 * MS, REST)])
    (b,) = loop.on_sample(sample(T0 + 100 * MS), T0 + 100 * MS, 0)
    assert b.u == 0.0 and b.fault.startswith("no reference for the sample (newest point +100 ms")


def test_a_waiting_sample_is_answered_before_the_next_one():
    loop, _ = tracking_loop(backstepping())
    assert loop.on_sample(sample(T0), T0, 0) == []
    answers = feed(loop, T0 + MS)
    assert [a.stamp_ns for a in answers] == [T0, T0 + MS]
    assert [a.fault for a in answers] == ["", ""] and loop.extrapolated == 1  # 1 ms back


@pytest.mark.parametrize("make", [backstepping, pid])
def test_a_non_finite_input_gets_zero_volts_and_a_fault(make):
    loop, told = tracking_loop(make())
    feed(loop, T0)
    (a,) = feed(loop, T0 + MS, s=sample(T0 + MS, x=math.nan))
    assert a.u == 0.0 and a.fault and loop.faults == 1 and loop.law.u == 0.0
    (b,) = feed(loop, T0 + 2 * MS, point=(math.inf, 0.0, 0.0, 0.0))
    assert b.u == 0.0 and b.fault and loop.faults == 2
    (c,) = feed(loop, T0 + 3 * MS)
    assert c.fault == "" and math.isfinite(c.u)


def test_samples_that_stop_get_one_zero_volt_answer_stamped_with_the_last_sample():
    loop, told = tracking_loop(backstepping())
    feed(loop, T0)
    assert loop.on_timer(T0 + 100 * MS, 0) == []
    (a,) = loop.on_timer(T0 + 101 * MS, 0)
    assert (a.stamp_ns, a.u, a.fault) == (T0, 0.0, "no sample for 101 ms")
    assert loop.on_timer(T0 + 150 * MS, 0) == []           # said once, until samples come
    assert loop.law.u == 0.0
    quiet = PumpCommandLoop(backstepping(), MS, dataclasses.replace(SETTINGS, answer_silence=False))
    feed(quiet, T0)
    assert quiet.on_timer(T0 + 500 * MS, 0) == []


def test_a_new_run_restarts_the_tracking_statistics():
    loop, _ = tracking_loop(pid())
    feed(loop, T0, s=sample(T0, x=0.2501))
    loop.on_sample(sample(T0 + MS), T0 + 500 * MS, 0)       # stale: a fault
    assert loop.stats.n == 1 and loop.run_faults == 1
    loop.on_status(Status("poly-10mm-2s", RUNNING, T0 + 2 * MS))
    assert (loop.stats.n, loop.run_faults, loop.faults) == (0, 0, 1)
    assert loop.trajectory == "poly-10mm-2s" and loop.run == ("poly-10mm-2s", T0 + 2 * MS)


# ---------------------------------------------------------------------- the relay sweep
def sweep_loop():
    law = SweepLaw()
    return PumpCommandLoop(law, MS, LoopSettings(100 * MS, answer_silence=False), False), law


def test_the_sweep_follows_no_reference_and_is_answered_at_once():
    loop, law = sweep_loop()
    assert loop.refs is None
    assert loop.on_sample(sample(T0), T0, 0) == [Answer(T0, 0.0)]     # idle: 0 V
    law.start(IdentificationSettings(positions=(0.26,)))
    (a,) = loop.on_sample(sample(T0 + MS), T0 + MS, 0)
    assert a.u == 10.0 and law.sweep.state == MOVE                    # P control towards 260 mm
    assert loop.on_sample(sample(T0 + MS), T0 + MS, 0) == [a._replace(resend=True)]
    assert loop.stats.n == 0 and loop.commands == 2


def test_a_clock_restart_aborts_a_running_sweep():
    loop, law = sweep_loop()
    heard = []
    law.on_progress = heard.append
    law.start(IdentificationSettings(positions=(0.26,)))
    loop.on_sample(sample(T0), T0, 0)
    (a,) = loop.on_sample(sample(0), 0, 0)
    assert a == Answer(0, 0.0)
    assert law.sweep.state == ABORTED and law.sweep.reason == CLOCK_RESTART


def test_a_stale_sample_answers_the_sweep_with_zero_volts_and_its_fault():
    loop, law = sweep_loop()
    law.start(IdentificationSettings(positions=(0.26,)))
    loop.on_sample(sample(T0), T0, 0)
    (a,) = loop.on_sample(sample(T0 + MS), T0 + 200 * MS, 0)
    assert a.u == 0.0 and a.fault.startswith("stale sample")
    law.interrupt(a.fault)     # what the identification node does with a fault answer
    assert law.sweep.state == ABORTED and law.sweep.reason == a.fault
    assert loop.on_sample(sample(T0 + 2 * MS), T0 + 2 * MS, 0) == [Answer(T0 + 2 * MS, 0.0)]


def test_an_all_stop_aborts_the_sweep_and_holds_it_off():
    loop, law = sweep_loop()
    law.start(IdentificationSettings(positions=(0.26,)))
    loop.on_sample(sample(T0), T0, 0)
    law.all_stop(True, "REQUEST")
    assert law.sweep.state == ABORTED and law.sweep.reason == "all-stop: REQUEST"
    assert loop.on_sample(sample(T0 + MS), T0 + MS, 0) == [Answer(T0 + MS, 0.0)]
    assert law.stopped and not law.running
