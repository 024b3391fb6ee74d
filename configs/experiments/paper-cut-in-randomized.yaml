name: paper-cut-in-randomized
description: >
  The paper's four controllers on the randomized cut-in (cut-in vehicle position, lane-change
  time, deceleration and stop point drawn per seed from configs/scenarios/cut-in.yaml).
scenarios: [cut-in]
randomized: true
agents: [pd, mpc-no-penalty, speed-shaping-mpc-constant-slack, speed-shaping-mpc]
episodes: 200
seed: 100
