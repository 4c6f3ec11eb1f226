# Paper Exp 2 (unbiased, Fig. 14): agent 0 entire, agents 1, 2, 3 half0, half1, half2.
# Agent 0's ADC is then 2 on the lower half and 1 on the upper half.
name: exp2
cases:
  - name: exp2
    dcs: [entire, half0, half1, half2]
