# Nobody instructed: every agent's DC is the whole map (what a team plays before a manager gives
# areas, or when it gives none). Every ADC is then the whole map too.
name: uninstructed
cases:
  - name: uninstructed
    dcs: [entire, entire, entire, entire]
