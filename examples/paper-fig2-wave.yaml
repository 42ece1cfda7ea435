# The wave of the paper's Fig. 2: 49 drones on a 7 x 7 grid carrying a standing wave on a
# 4 m x 4 m elastic surface. Mode (mu1, mu2) = (8, 4) moves the drones in x with the amplitude
# a sin(2 pi r1) sin(pi r2) of Fig. 2b (surface coordinates r in metres); a slow (1, 1) mode lifts
# the middle of the surface up and down at the same time.
version: 1
name: paper-fig2-wave
drones: 49
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}     # Crazyflie radii used in the paper's simulations
limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35}
sequence:
  - wave:
      name: fig2-wave
      duration: 12
      layout: {type: grid, rows: 7, cols: 7, size: [4, 4], center: [0, 0, 1.2]}
      surface: {size: [4, 4], origin: [-2, -2]}
      modes:
        - {mu: [8, 4], sin: [0.3, 0, 0], frequency: {hz: 0.75}}
        - {mu: [1, 1], sin: [0, 0, 0.4], frequency: {hz: 0.25}}
