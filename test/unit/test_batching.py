"""The batches of the loop topics (batching.Batcher) and the one clock-restart rule (sample_clock)."""
from hyd_msgs_util.batching import Batcher, batch_size
from hyd_msgs_util.sample_clock import clock_restarted

MS = 1_000_000


def test_clock_restart_rule():
    assert clock_restarted(None, None, 5 * MS, (1.0,), MS)            # the first sample
    assert not clock_restarted(5 * MS, (1.0,), 6 * MS, (2.0,), MS)    # the next period
    assert not clock_restarted(5 * MS, (1.0,), 9 * MS, (2.0,), MS)    # a gap on the grid
    assert not clock_restarted(5 * MS, (1.0,), 5 * MS, (1.0,), MS)    # a re-sent sample
    assert clock_restarted(5 * MS, (1.0,), 5 * MS, (1.5,), MS)        # same stamp, other readings
    assert clock_restarted(5 * MS, (1.0,), 4 * MS, (1.0,), MS)        # back (lockstep reset)
    assert clock_restarted(5 * MS, (1.0,), 6 * MS + 250_000, (1.0,), MS)  # off the grid (real time)
    assert not clock_restarted(5 * MS, None, 5 * MS, (1.5,), MS)      # values unknown: stamps only


def test_batches_of_twenty_rows_and_nothing_lost():
    b = Batcher(MS, batch_size(1000.0, 0.02))
    assert b.size == 20
    out = []
    for k in range(1, 101):
        out += b.add(k * MS, (float(k),), wall=0.0)
    # the very first row goes out alone (an observer must see a new clock at once), then 20 each
    assert [len(x) for x in out] == [1, 20, 20, 20, 20]
    assert b.rows == [(k * MS, (float(k),)) for k in range(82, 101)]
    rows = [r for x in out for r in x] + b.flush()
    assert rows == [(k * MS, (float(k),)) for k in range(1, 101)]
    assert b.flush() is None


def test_a_restart_closes_the_batch_and_sends_the_new_clocks_first_row_at_once():
    b = Batcher(MS, 20)
    b.add(0, (0.0,), wall=0.0)
    for k in range(1, 8):
        assert b.add(k * MS, (1.0,), wall=0.0) == []
    out = b.add(3 * MS, (9.0,), wall=0.0)   # back to 3 ms: a reset
    assert out == [[(k * MS, (1.0,)) for k in range(1, 8)], [(3 * MS, (9.0,))]]
    out = b.add(3 * MS + 400_000, (9.0,), wall=0.0)   # off the grid: a real-time reset
    assert out == [[(3 * MS + 400_000, (9.0,))]]
    assert b.add(4 * MS + 400_000, (9.0,), wall=0.0) == []
    assert b.add(4 * MS + 400_000, (9.0,), wall=0.0) == []   # a re-sent row stays in its batch
    assert len(b.rows) == 2


def test_a_waiting_batch_goes_out_after_its_age():
    b = Batcher(MS, 20, max_age_s=0.1)
    b.add(0, (0.0,), wall=10.0)
    b.add(MS, (0.0,), wall=10.0)
    assert b.due(10.05) is None
    assert b.due(10.11) == [(MS, (0.0,))]
    assert b.due(20.0) is None
