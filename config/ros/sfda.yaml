# ROS parameters of the sfda_ros nodes (every value here is the node's own default; edit a copy
# and pass it with `--ros-args --params-file <file>` or `params_file:=<file>` to the launch file).
# Parameters given on the command line (-p name:=value) after the file override it.
sim:
  ros__parameters:
    map: central_room        # config/maps/<name>.yaml, an ASCII map path or a map_server YAML
    cell_size: 0.0           # map_server maps: m per game cell (0: one cell per pixel)
    n_agents: 4              # N: namespaces agent_0 .. agent_{N-1}
    n_objects: 80
    episode_steps: 200       # H
    seed: 0                  # same seed + same policy -> the same trajectory (lockstep)
    episodes: 0              # 0: play forever
    step_period: 0.1         # sim seconds per step on /clock
    mode: lockstep           # lockstep | realtime
    action_timeout: 0.5      # lockstep: wall s before a late agent holds still
    resend_period: 0.1       # lockstep: re-publish an unanswered state this often
    adc_settle: 1.0          # lockstep: after a DC change, hold the next state (<= this long)
                             # until the manager's ADCs match, so every agent steps with them
    episode_dcs: false       # lockstep: a manager re-assigns DCs after every episode
                             # (scenario random, cycle_cases): state 0 waits for them
    episode_dc_timeout: 1.0  # lockstep: at most this many wall s (episode_dcs)
    startup_timeout: 10.0    # wall s to wait for every policy and DC before state 0
    rate_hz: 10.0            # realtime: steps per wall second
    max_rate_hz: 0.0         # lockstep: at most this many steps per wall second (0: no limit)
    resolution: 0.0          # ASCII maps: m per cell of /map (0: 1.0); map_server: the cell size
    origin_x: 0.0
    origin_y: 0.0
    frame_id: map
    publish_odom: true
    record_trajectory: false
    record_latency: false    # lockstep: every decision latency (ms) in /sim/episode
    wait_for_recorder: false # state 0 also waits for /record/ready (bringup --record)
    markers: false           # the team as MarkerArray on /sim/markers from the sim itself
    markers_rate_hz: 10.0    # with markers: at most this many MarkerArrays per wall second
    markers_trail_steps: 10  # with markers: collections stay visible for this many states
    exit_when_done: false    # with episodes > 0: exit 1 s after the last episode (the launch file
                             # sets it, so `ros2 launch ... episodes:=3` ends)
manager:
  ros__parameters:
    scenario: exp2           # paper_biased | pattern1 | pattern2 | exp2 | random | a path
    case: '0'                # index or name (paper_biased: k1_entire0 .. k4_entire3)
    n_agents: 4
    seed: 0                  # random scenario draws
    cycle_cases: false       # next case after every episode
    step_period: 0.1         # = the sim's step_period (scheduled DCs count steps on /clock)
    state_file: ''           # '': $ROS_HOME/sfda_ros/manager_state_d<domain>_<node>.npz
                             # (ROS_HOME: ~/.ros; one file per domain id and node name)
    restore_within: 120.0    # s: a restart within this takes up the saved assignment (0: never)
/**/policy:
  ros__parameters:
    agent_id: -1             # -1: from the namespace agent_<i>
    policy: checkpoint       # checkpoint | greedy | adc_greedy | local_greedy | local_adc_greedy
                             # | local_scout | local_adc_scout | random | untrained_sfda7
                             # | untrained_sfda6
    checkpoint: ''           # for policy: checkpoint; '': the shipped models/sfda7_teacher.pt
                             # (else models/sfda7_rich.pt, models/sfda7_iqn.pt); on another map
                             # than the paper's: the map-independent models/sfda7_anymap.pt
    n_agents: 0              # untrained models: N (0: 4)
    seed: 0
    device: cpu
    threads: 1
    dc_wait: 5.0             # s after /map to wait for the latched DC / ADC (DDS discovery of
                             # a late joiner can take ~3 s) before using entire / zeros
    loop_guard: true         # model policies: break greedy loops (no repeated blocked move, no
                             # step back in a 2-cycle, no move onto the last loop_memory cells);
                             # false: the paper's pure greedy
    loop_memory: -1          # -1: 8, for a network with a seen memory only after a loop
    dc_guard: true           # model policies: keep an instructed agent in its DC, a shield
                             # like nav2's keepout filter (beyond the paper; false: the
                             # network's own choice)
    gap_guard: true          # model policies: hold an uninstructed agent to the area no
                             # other agent's DC covers, when there is one (beyond the paper)
    yield_steps: 4           # model policies, area guards on: lift the area rule for this
                             # many decisions after a move blocked by another robot, so two
                             # robots head on in a one-cell passage get past (0: never)
    publish_saliency: false  # model policies: /agent_i/saliency/<stream> after every decision
viz:
  ros__parameters:
    n_agents: 4              # its /agent_i/dc and /agent_i/goal_pose are read
    trail_steps: 10          # collections stay visible (fading) for this many states
    max_rate_hz: 10.0        # markers of at most this many states per second (0: every one)
