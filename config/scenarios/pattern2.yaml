# Paper Pattern 2: half1 (right) for agents 0-2, entire for agent 3.
name: pattern2
cases:
  - name: pattern2
    dcs: [half1, half1, half1, entire]
