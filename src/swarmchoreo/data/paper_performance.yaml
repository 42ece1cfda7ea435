# The built-in show: the one-minute, 25-drone performance of "Fast and In Sync" (Du et al.):
# five surface waves and one rigid-body rotation, seamlessly concatenated, with takeoff and landing,
# flown with the experiment's collision ellipsoid in a 5 x 5 x 2.5 m space.
version: 1
name: fast-and-in-sync
drones: 25
tempo: 120
# sync: full (the default): the whole show is compensated for the drones' lag, transitions included
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.28, 0.28, 0.85]}
# max_thrust 0.40 N is 1.2 g for the 34 g vehicle: every drone of a fleet whose mass and thrust vary by
# +-10 % (1.25 g for the weakest) can fly the show with room for its controller
limits: {max_velocity: 3.0, max_acceleration: 9.0, max_tilt_deg: 40, max_thrust: 0.40}
home: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 0]}
takeoff: {duration: 4}
landing: {duration: 4}
sequence:
  - wave:
      name: swell
      duration: 7
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.25]}
      surface: {size: [5, 5], origin: [-2.5, -2.5]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.4], frequency: {beats: 6}}
  - transition: {duration: 3}
  - wave:
      name: ripple
      duration: 7
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.25]}
      surface: {size: [5, 5], origin: [-2.5, -2.5]}
      modes:
        - {mu: [2, 2], sin: [0, 0, 0.4], frequency: {beats: 6}}
        - {mu: [1, 2], cos: [0.25, 0, 0], frequency: {beats: 6}}
  - transition: {duration: 3}
  - wave:
      name: sway
      duration: 7
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.25]}
      surface: {size: [5, 5], origin: [-2.5, -2.5]}
      modes:
        - {mu: [1, 1], sin: [0.95, 0, 0], frequency: {beats: 6}}
        - {mu: [1, 1], cos: [0, 0, 0.3], frequency: {beats: 6}}
  - transition: {duration: 3}
  - rotation:
      name: carousel
      duration: 7
      layout: {type: radial, rings: 2, per_ring: 12, radius: 1.8, center: [0, 0, 0], twist_deg: 15}
      origin: [0, 0, 1.25]
      rate: {beats: 9}
      tilt_deg: 20
  - transition: {duration: 3}
  - wave:
      name: cross
      duration: 7
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.25]}
      surface: {size: [5, 5], origin: [-2.5, -2.5]}
      modes:
        - {mu: [3, 1], sin: [0, 0, 0.35], frequency: {beats: 6}}
        - {mu: [1, 1], sin: [0, 0.5, 0], frequency: {beats: 6}}
  - transition: {duration: 3}
  - wave:
      name: finale
      duration: 7
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.25]}
      surface: {size: [5, 5], origin: [-2.5, -2.5]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.4], frequency: {beats: 6}}
        - {mu: [2, 1], cos: [0.35, 0.35, 0], frequency: {beats: 8}}
