# Default parameters of the arena node: `ros2 run uav_duel_sim arena --ros-args --params-file FILE`.
# Installed to share/uav_duel_sim/config/arena.yaml. "/**" applies to an arena in any namespace
# (`-r __ns:=/arena1`). docs/arena-node.md describes each parameter; all are read once at start.
/**:
  ros__parameters:
    seed: 0  # seed of the spawn generator (and of the internal pilots)
    n_envs: 1  # arenas stepped together (1: ArenaState/UavAction/...; N > 1: the batched messages)
    episodes: 0  # episodes to play before exiting 0 (0 = forever); n_envs = N: whole rounds of N
    opponent_schedule: ""  # n_envs > 1: YAML list of {episodes|until_red_hits, opponents} phases ("" = none)
    first_episode: 0  # id of the first episode (-1 = wall clock in ms: a restarted arena gets new ids)
    mode: "lockstep"  # lockstep: step when all actions are in; realtime: one step per dt
    realtime_speed: 1.0  # realtime: sim seconds per wall second (one step per dt / realtime_speed; 0.5 = half speed)
    realtime_newest_wins: true  # realtime: a UAV's newer valid action for the step replaces its earlier one until the tick
    action_timeout_s: 0.5  # lockstep: a missing action is replaced by HOLD after this (0 = wait forever)
    state_resend_s: 0.1  # lockstep: re-send the state while actions are missing, this often (0 = never)
    start_wait_s: 30.0  # wait up to this long for every agent to be matched before the first step (0 = no wait)
    start_min_subscribers: -1  # before the first step, wait (up to start_wait_s) for this many arena/state subscribers (-1 = one per agent-flown UAV)
    start_min_transition_subscribers: 0  # before the first step, also wait for this many transitions subscribers (e.g. 1: the learner)
    max_learner_backlog: 0  # back-pressure: hold the next episode while the learner's update_backlog is above this (0 = off)
    keyring: ""  # this run's keyring file (else $UAV_DUEL_KEYRING; none: actions are not authenticated)
    require_auth: true  # fail closed: no start without this run's keys ($UAV_DUEL_INSECURE=1, the runner's --insecure: off)
    wait_for_weights: false  # on-policy back-pressure: each episode waits for weights newer than the last one's
    learner_prefix: /learner  # the learner's topic prefix (its training_status)
    learner_status_timeout_s: 5.0  # back-pressure: a learner silent this long is not waited for
    transition_batch_steps: 0  # steps per TransitionBatch (0 = the whole episode, capped at 65535)
    exit_ack_wait_s: 1.0  # at exit, wait up to this long in all for the readers' acknowledgements
    publish_uav_topics: true  # also publish each UAV's UavState on uav/<name>/state
    uav_topic_envs: [0]  # n_envs > 1: arenas with UavState topics (0: uav/<name>/state, k: env<k>/uav/...)
    publish_clock: true  # publish sim time on clock (rosgraph_msgs/Clock)
    markers_rate_hz: 10.0  # MarkerArray publications per second of wall time at most (0 = off)
    status_period_s: 1.0  # seconds between NodeStatus publications (also at every episode end)
    red_pilot: "agent"  # who flies the red UAVs: agent (agent nodes) or a core pilot
    blue_pilot: "agent"  # who flies the blue UAVs: agent (agent nodes) or a core pilot
    # Per-UAV pilot, overriding red_pilot / blue_pilot ("" = the team's), e.g. a 3-agent training setup
    # with red from agent nodes and the blue team flown by the arena: blue_pilot: random. Or per UAV:
    # pilot:
    #   agt1: random

    # --- the arena itself: every field of core.params.ArenaParams is a parameter of the same name.
    # Their defaults are the core's (paper §1.2, Table 1, docs/arena-spec.md); uncomment to override.
    # half_size: 1.0  # S: the domain is [-S, S]^2
    # dt: 0.1  # Δt, seconds per step
    # t_max: 100  # steps per episode
    # v_min: 0.0
    # v_max: 1.0
    # omega_max: 2.0  # rad/s when omega_mode == "rate" (turn per step = omega_max*dt), else rad/step
    # a_max: 0.2  # speed change per step
    # r_hit: 0.15  # hit distance threshold
    # c_min: 0.75  # alignment threshold for a valid shot
    # s_safe: 0.92  # boundary safety factor: penalty when max(|x|,|y|) > s_safe * half_size
    # d_team: 0.25  # formation penalty when a teammate is closer than this
    # t_cool: 5  # steps after a shot during which FIRE is refused
    # n_red: 3
    # n_blue: 3
    # reward_base: -0.003
    # reward_chase_gain: 0.015  # times dmin(t-1) - dmin(t)
    # reward_align_gain: 0.008  # times a_i(t)
    # reward_boundary: -0.012
    # reward_formation: -0.012
    # reward_hit: 10.0  # to the shooter, per hit
    # reward_victim: -10.0  # to the victim, per hit received
    # reward_miss: -0.12  # a shot taken (FIRE while ready) that hits nobody
    # reward_cooldown_fire: -0.012  # FIRE pressed while cooling: 0.1 x reward_miss in the paper
    # omega_mode: "rate"  # "rate": turn step = omega_max*dt (0.2 rad); "per_step": omega_max rad
    # fire_timing: "after_move"  # judge shots on the state after the move ("before_move": before)
    # cooldown_starts_on: "shot"  # cooldown starts on every shot taken ("hit": only on a hit)
    # draw_tol: 1.0e-9  # |R_red - R_blue| <= draw_tol is a draw (0 = the paper's strict comparison)
    # spawn_x_near: 0.5
    # spawn_x_far: 0.85
    # spawn_y_span: 0.7  # a team's UAVs sit at y evenly spaced in [-span, span]
    # spawn_y_jitter: 0.05  # plus uniform noise in [-jitter, jitter]
    # spawn_yaw_jitter: 0.3  # rad, around facing the other side (red 0, blue pi)
    # spawn_speed: 0.5
