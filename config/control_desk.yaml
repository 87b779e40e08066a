# Operator control desk (hyd_io_bridge control_desk): a web page served by the node, live over a
# websocket. All read-only at run time. Open http://127.0.0.1:8090/ on the rig PC.
control_desk:
  ros__parameters:
    nice: -10                  # where SCHED_FIFO is refused: ahead of a browser on a contested CPU
    desk:
      host: 127.0.0.1          # this machine only; another address needs desk.token (>= 16 chars)
      priority: 10             # SCHED_FIFO, below the loop's 50: the jog's dead-man and the all-stop
                               # path run here (a browser beside it starved it for 0.1-0.5 s)
      port: 8090               # TCP port (0: any free port, the URL is logged)
      token: ""                # secret every page must present (?token=...) off loopback
      frame_rate_hz: 25.0      # Hz, plot frames per page (a 10 s window costs the desk ~5 ms each)
      hold_timeout_s: 0.12     # s of wall time: a jog the page stops repeating falls to 0 V and
                               # trips until released (the page repeats it every 0.05 s; the
                               # timer checks every 0.02 s: 0 V within 0.2 s of a dead page)
      manual_period_s: 0.05    # s, the manual command's repeat while manual is on (the selector's
                               # dead-man, safety.manual_timeout_s 0.3 s, needs it)
