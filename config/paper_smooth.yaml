# The paper's law with the desired heading formed from the smooth part only
# (docs/method.md, "control-law forms"): the paper's gains and sgn switching with no cap,
# theta_d = atan2(yd_dot - f2_hat - k_p s2, xd_dot - f1_hat - k_p s1), and v the
# projection of the full (u1, u2), switching terms included, on the heading. The literal
# form (config/paper.yaml) forms theta_d from the switching terms too and diverges at every
# rate; this one converges at 500 Hz to 2 kHz (docs/results.md). The observer is the
# recommended, unbiased one (k1 = 1); everything not set here comes from recommended.yaml.
/**:
  ros__parameters:
    gain:
      adaptation_rate: 1000.0
      K_a0: 10.0
      F: 0.05
      eps: 0.05
      K_max: 1.0e9          # the paper sets no cap
    switching:
      mode: sign
    control:
      theta_d: smooth
      k_p: 5.0              # 1/s
      reverse: false        # turn round, as the paper's robot does
    sim:
      rate: 1000.0
