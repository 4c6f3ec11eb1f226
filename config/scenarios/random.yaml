# Training-like: every episode, each agent draws one DC from the paper's training set.
name: random
random_dcs: [entire, half0, half1, half2, half3]
