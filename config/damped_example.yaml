# damped_example: the paper's Table 2 blade and spherical pendulum with typical damping.
# Not a paper case (the paper is undamped; its configs stay so and reproduce its tables).
#   blade.loss_factor 0.02: structural damping of a rotor blade, g = 0.01-0.04 typical
#     (zeta about 1 % of each mode's elastic share; the project's damping notes, after
#     Johnson, Rotorcraft Aeromechanics, 2013, and comprehensive-code practice);
#   absorbers.pendulum.hinge_damping 1.4 N m s/rad: about 5 % of critical for the
#     pendulum's own swing at 360 rpm, c = 2 zeta M l^2 omega_p1 with M l^2 = 0.110 kg m^2
#     and omega_p1 = 124 rad/s (a design value, not a measured one).
# With damping the response crossing a resonance in a run-up is finite and does not
# depend on how finely the run-up is sampled.
/**:
  ros__parameters:
    rotor_speed: 37.69911184307752
    max_frequency: 450.0
    blade:
      span: 6.604
      hub_offset: 0.0
      collective_deg: 12.0
      stations: [0.0, 6.604]
      mass: [10.342135939752541, 10.342135939752541]
      ei_flap: [86094.43971904392, 86094.43971904392]
      ei_chord: [2869814.657301464, 2869814.657301464]
      gj: [57396.293146029275, 57396.293146029275]
      mk1_sq: [0.0040291862457069744, 0.0040291862457069744]
      mk2_sq: [0.17792886461041998, 0.17792886461041998]
      cg_offset: [-0.015239999999999998, -0.015239999999999998]
      pretwist_deg: [0.0, -10.0]
      loss_factor: 0.02
    absorbers:
      names: [pendulum]
      pendulum: {type: spherical, station: 1.397, mass: 6.798401989381847, eta: 0.0,
        zeta: 0.2032, length: 0.127,
        hinge_damping: 1.4}
    excitation: {harmonic: 4, frequency: 0.0}
    loads:
      names: [tip]
      tip: {station: 6.604, q: 0.0, l_y: 0.0, l_z: 2224.11080763025}
