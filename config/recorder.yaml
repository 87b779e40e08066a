# Bag recording (hyd_msgs_util recorder). All read-only at run time: a recording is one set-up.
recorder:
  ros__parameters:
    topics: ""              # comma-separated; "" = every topic of the contract (README table)
    storage: mcap           # mcap (as Jazzy's ros2 bag record) or sqlite3
    output_dir: log/bags
    prefix: hyd
    split:
      max_bytes: 0          # bytes, start a new part beyond this size (0: never)
      max_duration_s: 30.0  # s, start a new part after this long (0: never); also bounds what a
                            # killed recorder loses (rosbags writes a part when it is closed)
    sample_period_s: 0.001  # s, the rig's sample period: stamps further apart count as drops
