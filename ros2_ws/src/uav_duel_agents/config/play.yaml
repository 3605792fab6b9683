# Fly against the team yourself (docs/play.md): `make play` (python -m uav_duel_agents.play) runs this file.
# A person flies adv1 (policy human: Twist on /arena1/uav/adv1/cmd_vel, Bool on /arena1/uav/adv1/fire, from
# Foxglove through the viewer or from the keyboard), the shipped hunting team (hunter_red) flies adv2 and
# adv3, blue is the scripted pursuit pilot. The arena runs on the wall clock at half speed (one step per dt / realtime_speed
# = 0.2 s). `play` adds the recorder (runs/play-<timestamp>/bag) and its options (--speed, --blue, --alone,
# --episodes, --policy, --port); `python -m uav_duel_agents.swarm THIS` runs it without recording.
episodes: 5
on_failure: stop
grace_s: 5.0

arenas:
  - namespace: arena1
    seed: 2000
    n_red: 3
    n_blue: 3
    params:
      mode: realtime
      realtime_speed: 0.5
    red: {policy: actor, policy_file: ../policies/hunter_red.safetensors, live_weights: false}
    agents:
      # reanswer: a command that changes the open step's answer is sent again at once; the realtime arena takes
      # the newest answer before its tick (realtime_newest_wins), so a command counts at the next step.
      adv1: {policy: human, reanswer: true}
    blue: {policy: scripted}

# The Foxglove viewer (ws://127.0.0.1:8765): the scene, the score, and the person's commands from its clients.
viewer:
  params: {log_scores: true}
