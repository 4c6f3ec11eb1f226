# What each shipped policy guarantees; test/core/test_shipped_models.py checks every entry
# (and that every models/*.pt has one) on fixed seeded episodes, so a change to the model,
# the observations or the loader cannot silently break a shipped policy.
#   kind:            the model kind the file must hold
#   min_compliance:  lowest share of an instructed (non-entire) agent's collections inside its
#                    DC, pooled over the checked cases (loop guard on, as the policy node runs)
#   min_vs_random:   team objects at least this many times the random policy's on the same
#                    episodes, and the team reward above zero
#   team_sizes:      (N-independent policies) other team sizes it must drive, each at
#                    min_vs_random times the random policy's objects
#   maps:            (map-independent policies) the maps every check plays instead of the
#                    checkpoint's own: held-out procedural maps it never trained on
#   min_vs_local_adc_greedy: the network alone (loop guard, no area guard) earns at least this
#                    share of the reward of local_adc_greedy, the script with its information
#   min_uninstructed_vs_local_adc_greedy: the same with every DC `entire` (nobody instructed)
sfda7_iqn.pt:
  kind: sfda7
  min_compliance: 0.9
  min_vs_random: 5.0
sfda7_iqn_cont.pt:
  kind: sfda7
  min_compliance: 0.9
  min_vs_random: 5.0
sfda6_iqn.pt:
  kind: sfda6
  min_compliance: 0.65
  min_vs_random: 5.0
sfda7_rich.pt:
  kind: sfda7
  min_compliance: 0.8
  min_vs_random: 5.0
sfda7_fleet.pt:
  kind: sfda7
  min_compliance: 0.9
  min_vs_random: 5.0
  team_sizes: [2, 6]
sfda6_iqn_cont.pt:
  kind: sfda6
  min_compliance: 0.65
  min_vs_random: 5.0
sfda7_teacher.pt:
  kind: sfda7
  min_compliance: 0.95
  min_vs_random: 5.0
  team_sizes: [2, 6]
  min_vs_local_adc_greedy: 0.95     # it has 1.00 on the check (178.0 vs 177.9)
  min_uninstructed_vs_local_adc_greedy: 0.85   # it has 0.91 (196.1 vs 216.4, eight episodes)
sfda7_anymap.pt:
  kind: sfda7
  maps: [procedural/1001, procedural/rooms/60x36/1002, procedural/aisles/36x20/1003]
  min_compliance: 0.85              # the shipped round 24 had 0.889 on aisles/36x20/1003
  min_uninstructed_vs_local_adc_greedy: 0.8   # 0.84-1.00 on these maps (eight episodes)
  min_vs_random: 5.0
  team_sizes: [3, 6]
