# A short mixed show for 25 drones set to a 120 bpm track: the swarm takes off from a ground
# grid, plays a rolling wave, turns into a spinning tilted disc, a rippling radial wave and a
# ring with a travelling bob, with planned transitions between them, then lands.
version: 1
name: mixed-show
drones: 25
tempo: 120                                   # beats per minute: 2 beats per second
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35, max_thrust: 0.40}   # 1.2 g: every drone of a +-10 % fleet flies it
home: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 0]}
takeoff: {duration: 4}
landing: {duration: 4}
sequence:
  - wave:
      name: rolling-wave
      duration_beats: 16                     # 8 s
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.2]}
      modes:
        - {mu: [1, 2], sin: [0, 0, 0.4], frequency: {beats: 8}}      # one cycle per two bars: 0.25 Hz
  - transition: {name: to-disc, duration: 4}
  - rotation:
      name: spinning-disc
      duration: 8
      layout: {type: disc, radius: 1.6, center: [0, 0, 0]}
      origin: [0, 0, 1.3]
      rate: {beats: -12}                     # clockwise, one turn per 12 beats (6 s)
      tilt_deg: 15
  - transition: {name: to-ripple, duration: 4}
  - wave:
      name: ripple
      duration: 8
      layout: {type: radial, rings: 3, per_ring: 8, radius: 1.8, center: [0, 0, 1.2]}
      surface: {size: [4, 4]}                # centred on the layout
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.3], frequency: {beats: 8}}
        - {mu: [3, 3], cos: [0, 0, 0.05], frequency: {beats: 4}}
  - transition: {name: to-ring, duration: 4}
  - fourier:
      name: ring-bob
      duration: 8
      layout: {type: ring, radius: 2.0, center: [0, 0, 1.3]}
      modes:
        - {frequency: {beats: 8}, sin: [0, 0, 0.35], phase_step_deg: 28.8}   # 360 / 25 * 2: two crests
