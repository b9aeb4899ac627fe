"""A simulated run's own settings, apart from the robot's and the loop's. No ROS."""

from dataclasses import dataclass


@dataclass(frozen=True)
class RunSettings:
    """A simulated run's own settings (factory.make_run_settings builds them)."""

    rate: float             # Hz: odometry and control rate
    duration: float         # s
    noise_std: tuple        # (3,) odometry noise std, m, m, rad
    seed: int               # of the noise (the lossy link draws from [seed, 1])
    onset: float            # s: where the disturbance's metrics start
    eps: float              # m: the band the metrics count against
    path_errors: bool       # judge the heading against the path's (Kanayama laws)
