# The closed attitude loop's first-order fit (sightline_identify_attitude); the reference's
# model is tau 0.15 s, k 1.1.
controller:
  attitude_model: {tau_roll: 0.1599, tau_pitch: 0.1639, k_roll: 1.1225, k_pitch: 1.1245}
