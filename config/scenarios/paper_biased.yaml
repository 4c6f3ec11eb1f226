# The paper's biased execution cases (Fig. 9): combination k in 1..4 is
# {entire, half_{k-1}, half_{k-1}, half_{k-1}}, the entire DC given to each agent in turn.
name: paper_biased
cases:
  - name: k1_entire0
    dcs: [entire, half0, half0, half0]
  - name: k1_entire1
    dcs: [half0, entire, half0, half0]
  - name: k1_entire2
    dcs: [half0, half0, entire, half0]
  - name: k1_entire3
    dcs: [half0, half0, half0, entire]
  - name: k2_entire0
    dcs: [entire, half1, half1, half1]
  - name: k2_entire1
    dcs: [half1, entire, half1, half1]
  - name: k2_entire2
    dcs: [half1, half1, entire, half1]
  - name: k2_entire3
    dcs: [half1, half1, half1, entire]
  - name: k3_entire0
    dcs: [entire, half2, half2, half2]
  - name: k3_entire1
    dcs: [half2, entire, half2, half2]
  - name: k3_entire2
    dcs: [half2, half2, entire, half2]
  - name: k3_entire3
    dcs: [half2, half2, half2, entire]
  - name: k4_entire0
    dcs: [entire, half3, half3, half3]
  - name: k4_entire1
    dcs: [half3, entire, half3, half3]
  - name: k4_entire2
    dcs: [half3, half3, entire, half3]
  - name: k4_entire3
    dcs: [half3, half3, half3, entire]
