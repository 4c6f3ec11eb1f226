# A manager re-directing a team during the episode: Pattern 1 (agent 0 entire, agents 1-3 the
# lower half), then from step 100 on agents 1-3 work the upper half. The uninstructed agent 0
# should follow the area they leave open (the ADC tells it where that is).
name: shift
cases:
  - name: pattern1_then_upper
    dcs: [entire, half2, half2, half2]
    schedule:
      - step: 100
        dcs: [entire, half3, half3, half3]
