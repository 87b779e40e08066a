"""The relay identification re-run offline on a recorded bag, against the online result in it
(`hyd_bag relay`), on the arrays and event messages of one pass over it (bag_reader.read). No
rclpy import; SI units."""
from __future__ import annotations

import numpy as np
import yaml

from hyd_msgs_util import contract
from hyd_msgs_util.bag_reader import BagData
from hyd_msgs_util.bag_summary import sample_arrays
from hyd_msgs_util.text_topics import RELAY, IdentificationProgress, TextTopicError
from hyd_msgs_util.units import NS_PER_S, S_PER_NS

from hyd_backstepping.identification.limit_cycle import DetectorSettings, OnlineDetector
from hyd_backstepping.identification.relay import RelayFeedback, critical_gain


def _phase(text: str) -> str:
    """The phase a progress message reports ('' if it is not in the topic's format)."""
    try:
        return IdentificationProgress.parse(text).phase
    except TextTopicError:
        return ""


def relay_offline(data: BagData) -> list[str]:
    """The relay identification of each recorded relay phase, re-run offline with the same
    detector on the recorded samples and commands, against the online result in the bag."""
    data.need(contract.SAMPLE.name, contract.CONTROL_COMMAND.name,
              contract.IDENTIFICATION_PROGRESS.name, contract.IDENTIFICATION_RESULT.name)
    result = yaml.safe_load(data.decoded_of(contract.IDENTIFICATION_RESULT.name)[-1][1].data)
    settings = result["settings"]
    m_amp = settings["relay_amplitude_v"]
    s = sample_arrays(data)
    commands = data.rows_of(contract.CONTROL_COMMAND.name)
    # stamp -> command (a later one wins), from the rows' arrays
    cmd = dict(zip(commands.stamp.tolist(), commands.first_value().tolist()))
    phases = [t for t, m in data.decoded_of(contract.IDENTIFICATION_PROGRESS.name)
              if _phase(m.data) == RELAY]
    lines = []
    for i, (t_relay, online) in enumerate(zip(phases, result["positions"])):
        bias = online["bias_v"]
        idx = np.nonzero(s.recv >= t_relay - NS_PER_S)[0]
        d = settings["detector"]
        det = OnlineDetector(DetectorSettings(
            settle_cycles=d["settle_cycles"], stable_cycles=d["stable_cycles"],
            period_tolerance=d["period_tolerance"], amplitude_tolerance=d["amplitude_tolerance"],
            max_cycles=d["max_cycles"], max_time=d["max_time_s"], harmonics=d["harmonics"],
            encoder_step=d["encoder_step_m"]))
        relay = None
        previous = None
        x_set = online["position_m"]
        for k in idx:
            if s.stamp[k] == previous:
                continue  # a re-sent sample (the node answers it again, the same way)
            previous = s.stamp[k]
            x = float(s.x[k])
            u = cmd.get(int(s.stamp[k]))
            if relay is None:
                if u is None:
                    continue
                # the first relay command: as online, the relay starts on this sample and the
                # detector with the next one; the relay's state is recomputed from the recorded
                # positions by the same RelayFeedback (the command on the deciding sample is
                # already the next move's, not the relay's)
                if abs(abs(u - bias) - m_amp) < 1e-9 and abs(x - x_set) < 1e-3:
                    relay = RelayFeedback(m_amp, settings["relay_hysteresis_m"], bias)
                    relay.update(x_set - x)
                continue
            relay.update(x_set - x)
            if det.update(s.stamp[k] * S_PER_NS, x, relay.high) != "running":
                break
        if det.state != "converged":
            lines.append(f"position {online['position_m'] * 1e3:.1f} mm: offline detector "
                         f"{det.state} ({det.reason})")
            continue
        lc = det.result
        r = critical_gain(m_amp, lc.amplitude, settings["relay_hysteresis_m"])
        lines.append(
            f"position {online['position_m'] * 1e3:5.1f} mm: T_crit {lc.period * 1e3:8.3f} ms "
            f"(online {online['t_crit_s'] * 1e3:8.3f}), A_osc {lc.amplitude * 1e6:7.2f} um "
            f"(online {online['a_osc_m'] * 1e6:7.2f}), R_crit {r:.5g} V/m "
            f"(online {online['r_crit_v_per_m']:.5g}), {det.cycles} cycles")
    return lines
