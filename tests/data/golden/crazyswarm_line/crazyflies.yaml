fileversion: 3
robots:
  cf01:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E701
    initial_position: [0.0, 0.0, 1.0]
    type: cf21
  cf02:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E702
    initial_position: [1.0, 0.0, 1.0]
    type: cf21
