# The loop timing and safe states every tracking controller shares (the backstepping controller
# and the PID baseline read this file): one period per sample, what counts as stale or missing.
/**:
  ros__parameters:
    rate_hz: 1000.0           # Hz, control rate = sample rate (read-only)
    stale_after_s: 0.1        # s, a sample older than this, or none for this long: 0 V + fault
    reference_timeout_s: 0.005    # s, a sample waits this long for its reference
    reference_max_age_s: 0.05     # s, then the nearest reference may be carried this far by its derivatives
                                  # (3rd-order Taylor: < 0.2 um over 50 ms on the test set)
