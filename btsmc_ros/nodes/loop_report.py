"""
What the tracking loop says, formatted for the controller's topics.

`state_row` is one controller_state row (core.controller.STATE_FIELDS), `diagnostic_values`
the controller's /diagnostics key-values; the loop's level and message are its own
(TrackingLoop.status, which the simulation reads too). Plain Python: no rclpy here.
"""

import math

from ..core.barrier_gain import PHASE_NAMES


def state_row(loop, t, step):
    """
    Return the controller_state row (controller.STATE_FIELDS) of a Step at time t (s).

    The law's fields are NaN where it did not run (turning to a new path). xd, yd are
    the reference at the sample's own time (not the predicted one the law tracked),
    in the odometry frame as it is now, so that a recording pairs odometry and
    reference at the same stamp.
    """
    out, r = step.out, step.now or step.ref
    if out is None:
        law = [math.nan] * 11
        clipped = math.nan
    else:
        law = [*out.s, out.theta_d, out.thetad_dot, *out.K, *out.phase]
        clipped = float(out.clipped)
    pos = loop.anchor.out_of(r.pos)
    return [t, *law, step.v, step.omega, *step.f_hat, pos[0], pos[1], clipped]


def diagnostic_values(loop, q=None, out=None):
    """
    Key-values for /diagnostics: counters, gains and phases, health, path progress.

    ``q`` (3,) the last odometry pose, for the path's cross-track error; ``out`` the
    last ControlOutput, for the per-channel phase, gain and |s|/eps.
    """
    ctl, h = loop.ctl, loop.health
    vals = {k: str(v) for k, v in loop.watch.counts.items()}
    vals.update({f'loop_{k}': str(v) for k, v in loop.counts.items()})
    vals.update(gain_caps=str(ctl.gain_caps), barrier_exits=str(ctl.barrier_exits),
                velocity_clips=str(ctl.clips), position_error_m=f'{h.position_error:.4f}',
                limited_share_1s=f'{h.share:.2f}', tracking=h.message)
    if hasattr(loop.ref, 'progress') and q is not None:
        t = 0.0 if loop.origin is None or loop.last_t is None else loop.elapsed(loop.last_t)
        along, to_go = loop.ref.progress(t)
        vals.update(path_along_m=f'{along:.3f}', path_to_go_m=f'{to_go:.3f}',
                    path_cross_track_m=f'{loop.ref.cross_track(q):.4f}',
                    goal_reached=str(loop.goal_reached))
    if loop.progress is not None:
        pg = loop.progress
        vals.update(progress_rate=f'{pg.r:.3f}', progress_lag_s=f'{pg.lag:.2f}',
                    progress_slowed_by=pg.why or 'nothing',
                    progress_can_catch_up=str(pg.able).lower(),
                    progress_released=str(pg.released).lower(),
                    progress_releases=str(pg.releases))
    # What the law takes the delay ahead (compensation.predict, 'auto' resolved).
    vals.update(delay_s=f'{loop.model.delay:.3f}', predicted=loop.predict_form,
                pose_share=f'{loop.predict_share:.2f}')
    if loop.model.fit is not None:
        vals.update(lag_v_s=f'{loop.model.lag[0]:.3f}', lag_omega_s=f'{loop.model.lag[1]:.3f}')
    if out is not None:
        for i, ch in enumerate(('x', 'y', 'theta')):
            vals[f'phase_{ch}'] = PHASE_NAMES[int(out.phase[i])]
            vals[f'K_{ch}'] = f'{out.K[i]:.4g}'
            vals[f's_over_eps_{ch}'] = f'{abs(out.s[i]) / loop.cfg.eps:.3f}'
    return vals
