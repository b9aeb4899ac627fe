# The paper's numbers exactly (its simulation section's parameter table). Everything not set here
# comes from recommended.yaml. Known consequences, measured in docs/results.md:
# - k1 = 0.75 leaves the observer biased: f_hat -> 0.62 f for a slow f (docs/method.md, section 2);
# - switching 'sign' with adaptation_rate 1000 needs about 1 kHz; at 100 Hz it diverges;
# - the paper gives no sampling rate; this preset runs at 1 kHz (the bench varies it).
/**:
  ros__parameters:
    observer:
      L: [3.0, 3.0, 3.0]
      K2: [0.75, 0.75, 0.75]
      K3: [0.48, 0.48, 0.48]
      k1: 0.75
    gain:
      adaptation_rate: 1000.0
      K_a0: 10.0
      F: 0.05
      eps: 0.05
      K_max: 1.0e9          # the paper sets no cap
    switching:
      mode: sign
    sim:
      rate: 1000.0
