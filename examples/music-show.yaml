# A 25-drone show set to a song: examples/drums-120.ogg, a generated 40 s drum track at 120 bpm.
# The beats come from the audio; every segment boundary falls on one of them, and the wave and
# the spin keep time with the song (`beats:` frequencies follow its tempo).
#   swarmchoreo beats examples/drums-120.ogg --show examples/music-show.yaml -o beats.png
version: 1
name: music-show
drones: 25
music: {file: drums-120.ogg, offset: 0.0, meter: 4}    # relative to this file
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35, max_thrust: 0.40}   # 1.2 g: every drone of a +-10 % fleet flies it
home: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 0]}
takeoff: {duration: 4}                                 # ends on the beat nearest 4 s
landing: {duration: 4}
sequence:
  - wave:
      name: rolling-wave
      duration_bars: 4                                 # 16 beats
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.2]}
      modes:
        - {mu: [1, 2], sin: [0, 0, 0.4], frequency: {beats: 8}}   # one cycle per two bars
  - transition: {name: to-disc, duration_beats: 8}
  - rotation:
      name: spinning-disc
      duration_bars: 4
      layout: {type: disc, radius: 1.6, center: [0, 0, 0]}
      origin: [0, 0, 1.3]
      rate: {beats: -16}                               # clockwise, one turn per 4 bars
      tilt_deg: 15
  - transition: {name: to-ripple, duration_beats: 8}
  - wave:
      name: ripple
      duration_bars: 2
      layout: {type: radial, rings: 3, per_ring: 8, radius: 1.8, center: [0, 0, 1.2]}
      surface: {size: [4, 4]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.3], frequency: {beats: 8}}
