version: 1
name: bad
drones: 4
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 5.0e-324, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
sequence:
  - wave:
      duration: 10
      layout: {type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 1.2]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.3], frequency: {hz: 0.5}}
  - transition: {duration: 4}
  - rotation:
      duration: 8
      layout: {type: ring, radius: 1.0}
      origin: [0, 0, 1.2]
      rate: {hz: 0.25}
