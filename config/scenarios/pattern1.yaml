# Paper Pattern 1: entire for agent 0, half2 (lower) for agents 1-3.
name: pattern1
cases:
  - name: pattern1
    dcs: [entire, half2, half2, half2]
