"""The sub-commands hyd_backstepping adds to `hyd_bag` (hyd_msgs_util.bag_cli), as entry points of
the group `hyd_rig.bag_commands` (setup.py): tracking, friction and relay, the analyses of
experiments recorded in a bag. Each `add_*(sub, read_bag)` adds one sub-parser."""
from __future__ import annotations

from pathlib import Path

from hyd_msgs_util import contract
from hyd_msgs_util.bag_reader import BagError

from hyd_backstepping.control.model_file import model_file_text, write_model_file
from hyd_backstepping.experiments.bag_tracking import tracking_segments
from hyd_backstepping.experiments.plots import plot_result
from hyd_backstepping.identification.friction import friction_fit
from hyd_backstepping.identification.relay_offline import relay_offline


def add_tracking(sub, read_bag) -> None:
    def run(opts) -> None:
        data = read_bag(opts.bag, [contract.SAMPLE.name, contract.REFERENCE.name,
                                   contract.GROUND_TRUTH.name, contract.PUMP_VOLTAGE.name,
                                   contract.REFERENCE_STATUS.name])
        segs = tracking_segments(data)
        if not segs:
            raise BagError("no trajectory run in the bag (no 'running' status on "
                           f"{contract.REFERENCE_STATUS.name} with samples after it)")
        plots = Path(opts.plots) if opts.plots else None
        for seg in segs:
            print(seg.line())
            if plots is not None:
                plots.mkdir(parents=True, exist_ok=True)
                plot_result(seg, plots / f"{seg.name}-{seg.start_ns}.png")
        if plots is not None:
            print(f"plots: {plots}/")
    p = sub.add_parser("tracking", help="per trajectory run: max/RMS error, max |u|, plot")
    p.add_argument("bag")
    p.add_argument("--plots", help="directory for the PNG plots")
    p.set_defaults(fn=run)


def add_friction(sub, read_bag) -> None:
    def run(opts) -> None:
        fit = friction_fit(read_bag(opts.bag, [contract.SAMPLE.name]), min_duration=opts.min_duration)
        print(fit.text())
        if opts.plot:
            fit.plot(Path(opts.plot))
            print(f"plot: {opts.plot}")
        if opts.write:
            # task 5 in the loop: the identified Dv and fc become the controller's model (eq. 21's
            # form, fc as the model's friction_model takes it; the adaptation starts from them)
            text = model_file_text({"Dv": fit.dv, "fc": fit.fc},
                                   f"hyd_bag friction {opts.bag}: {fit.text()}")
            path = write_model_file(opts.write, text)
            print(f"controller model: {path} (ros2 run hyd_backstepping controller --ros-args "
                  f"--params-file {path})")
    p = sub.add_parser("friction", help="Dv and fc from constant-velocity segments (task 5)")
    p.add_argument("bag")
    p.add_argument("--plot", help="PNG of friction force vs velocity with the fit")
    p.add_argument("--min-duration", type=float, default=0.3,
                   help="s, shortest constant-velocity segment used")
    p.add_argument("--write", metavar="FILE",
                   help="write Dv and fc as a parameter file the controller loads (--params-file)")
    p.set_defaults(fn=run)


def add_relay(sub, read_bag) -> None:
    def run(opts) -> None:
        data = read_bag(opts.bag, [contract.SAMPLE.name, contract.CONTROL_COMMAND.name,
                                   contract.IDENTIFICATION_PROGRESS.name,
                                   contract.IDENTIFICATION_RESULT.name])
        for line in relay_offline(data):
            print(line)
    p = sub.add_parser("relay", help="the relay identification, offline, on recorded relay segments")
    p.add_argument("bag")
    p.set_defaults(fn=run)
