# @package eval
# The paper's 7 targets (Table 3) from (0, 0) and 500 random start/target pairs: the generalists' evaluation
targets: [[500, 500], [600, 600], [400, 400], [600, 100], [200, 400], [300, 500], [600, 300], random]
start: [0, 0]
random_episodes: 500
