# @package _global_
# The paper's reproduction profile (the default): every switch at predrl's value, i.e. the
# schema defaults of predrl/experiment/config.py (README, "Reproduction choices").
profile: paper
