# Operator control desk (hyd_io_bridge control_desk): a web page served by the node, live over a
# websocket. All read-only at run time. Open http://127.0.0.1:8090/ on the rig PC.
control_desk:
  ros__parameters:
    desk:
      host: 127.0.0.1          # this machine only; another address needs desk.token (>= 16 chars)
      port: 8090               # TCP port (0: any free port, the URL is logged)
      token: ""                # secret every page must present (?token=...) off loopback
      frame_rate_hz: 25.0      # Hz, plot frames per page (a browser draws 20+ smoothly)
      hold_timeout_s: 0.12     # s of wall time: a jog the page stops repeating falls to 0 V
                               # (the page repeats it every 0.05 s; 0 V within 0.2 s of a dead page)
      manual_period_s: 0.05    # s, the manual command's repeat while manual is on (the selector's
                               # dead-man, safety.manual_timeout_s 0.3 s, needs it)
