# The rigid-body rotation of the paper's Fig. 3: the drones' characteristic vectors form a helix
# on the surface of a cone (body frame), and the cone, tilted by 20 degrees about the world x axis,
# spins about its own axis at a quarter turn per second.
version: 1
name: paper-fig3-helix
drones: 12
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35}
sequence:
  - rotation:
      name: tilted-cone
      duration: 12
      # base circle 0.8 m below the body origin, apex 0.8 m above it
      layout: {type: helix_on_cone, base_radius: 1.4, height: 1.6, turns: 3, center: [0, 0, -0.8]}
      origin: [0, 0, 1.4]
      rate: {hz: 0.25}
      tilt_deg: 20
