"""
Switching functions sw(s), returned already multiplied by the gain: K sw(s).

- 'sign': the paper's explicit K sgn(s). At a sample interval tau it overshoots by up to
  K tau each sample, so it needs K tau well below the band (about 1 kHz for the paper).
- 'implicit' (default): backward-Euler discretisation of the set-valued sign (Acary and
  Brogliato 2010; Huber, Acary, Brogliato 2016): K clip(s / (K tau), -1, 1). Inside
  |s| < K tau it removes the error in one sample; outside it applies the full gain; it
  never carries s across zero, at any K.
- 'sat': boundary layer of width phi: K clip(s / phi, -1, 1).
"""

MODES = ('sign', 'implicit', 'sat')


def switching_term(mode, K, s, tau, phi):
    """Return K sw(s) for one channel (same unit as s per second when K is a rate)."""
    if mode == 'implicit':
        denom = K * tau
        if denom <= 0.0:
            return 0.0
        r = s / denom
        return K * (1.0 if r > 1.0 else -1.0 if r < -1.0 else r)
    if mode == 'sign':
        return K if s > 0.0 else -K if s < 0.0 else 0.0
    if mode == 'sat':
        r = s / phi
        return K * (1.0 if r > 1.0 else -1.0 if r < -1.0 else r)
    raise ValueError(f'switching mode must be one of {MODES}, got {mode!r}')
