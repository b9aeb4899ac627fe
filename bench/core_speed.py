"""
Offline core speed: closed-loop steps per second, and the cost per control step of each part.

Run: .venv/bin/python bench/core_speed.py  (prints a Markdown table)
"""

import platform
import sys
import time

import numpy as np

sys.path.insert(0, str(__import__('pathlib').Path(__file__).resolve().parents[1]))
from btsmc_ros.core import factory  # noqa: E402, I100
from btsmc_ros.core.horizon_share import HorizonShare  # noqa: E402
from btsmc_ros.core.model import Plant  # noqa: E402
from btsmc_ros.core.params import load_preset  # noqa: E402
from btsmc_ros.core.simulation import simulate  # noqa: E402


def per_call(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main():
    p = load_preset('recommended')
    rows = []
    for rate in (100.0, 1000.0):
        q = dict(p, **{'sim.rate': rate})
        t0 = time.perf_counter()
        r = simulate(q)
        wall = time.perf_counter() - t0
        rows.append((f'closed loop, paper scenario at {rate:g} Hz',
                     f'{r.t.size / wall:,.0f} steps/s', f'{60.0 / wall:,.0f}x real time'))
    obs = factory.make_observer(p)
    ctl = factory.make_controller(p)
    ref = factory.make_reference(p)
    dist = factory.make_disturbance(p)
    plant = Plant([-2.0, 2.0, 0.0], dist, 1e-3)
    qv = np.array([0.1, 1.2, 0.3])
    obs.update(qv, (1.0, 0.1), 0.01)
    sample = ref.sample(1.0)
    n = 20000
    share, clock = HorizonShare(), [0.0]

    def share_step():  # one sample's check and the two predictions it keeps (0.1 s ahead)
        clock[0] += 0.02
        share.check(clock[0], qv)
        share.add(clock[0], 0.1, qv, qv)
    parts = [
        ('observer.update', per_call(lambda: obs.update(qv, (1.0, 0.1), 0.01), n)),
        ('reference.sample', per_call(lambda: ref.sample(1.0), n)),
        ('controller.compute', per_call(lambda: ctl.compute(qv, sample, np.zeros(3), 0.01), n)),
        ('horizon_share.check + add (compensation.predict auto)', per_call(share_step, n)),
        ('plant.advance 10 ms (10 RK4 sub-steps)', per_call(
            lambda: plant.advance(31.0, (1.0, 0.1), 0.01), n // 4)),
        ('plant.advance 1 ms (1 RK4 sub-step)', per_call(
            lambda: plant.advance(31.0, (1.0, 0.1), 0.001), n // 4)),
    ]
    print(f'Machine: {platform.machine()}, Python {platform.python_version()}, '
          f'numpy {np.__version__}\n')
    print('| what | figure | |\n|---|---|---|')
    for a, b, c in rows:
        print(f'| {a} | {b} | {c} |')
    for name, dt in parts:
        print(f'| {name} | {dt * 1e6:.1f} us per call | |')


if __name__ == '__main__':
    main()
