"""The seed paper's numbers (Tables 1-7), shipped with the package. The paper: *The Intelligent Path Planning
System of Agricultural Robot via Reinforcement Learning* (MDPI, 2022; not in this repository).

These are data, not results of this project: the report prints them beside our measurements.
"""

from __future__ import annotations

FIELD_SIZE: tuple[float, float] = (600.0, 600.0)
START: tuple[float, float] = (0.0, 0.0)
#: Table 2: lower-left corner x, y, width, height.
OBSTACLES: tuple[tuple[float, float, float, float], ...] = (
    (50, 50, 100, 30),
    (150, 300, 30, 120),
    (100, 500, 100, 30),
    (450, 350, 100, 30),
    (250, 150, 50, 50),
    (400, 50, 100, 30),
    (300, 300, 30, 100),
    (450, 200, 50, 50),
)
#: Table 3 target points.
TARGETS: tuple[tuple[float, float], ...] = (
    (500, 500),
    (600, 600),
    (400, 400),
    (600, 100),
    (200, 400),
    (300, 500),
    (600, 300),
)
#: Visibility-graph optimum for a point robot from (0, 0), touching edges allowed.
OPTIMAL_LENGTH: dict[str, float] = {
    "500,500": 712.92,
    "600,600": 854.04,
    "400,400": 572.5,
    "600,100": 608.92,
    "200,400": 451.84,
    "300,500": 583.1,
    "600,300": 676.78,
}
#: Table 1.
TABLE1 = {
    "batch_size": 128,
    "buffer_size": 20000,
    "max_training_episodes": 20000,
    "max_time_steps": 1000,
    "discount": 0.99,
    "hidden_size": 256,
    "learning_rate": 0.0005,
}
#: Table 3 (static) and Table 5 (dynamic): R-SAC steps and path length per target.
RSAC_STATIC = {
    "500,500": (171, 860.87),
    "600,600": (198, 996.94),
    "400,400": (142, 715.78),
    "600,100": (149, 754.39),
    "200,400": (128, 643.94),
    "300,500": (148, 748.44),
    "600,300": (167, 842.05),
}
RSAC_DYNAMIC = {
    "500,500": (159, 800.17),
    "600,600": (192, 967.26),
    "400,400": (145, 732.95),
    "600,100": (155, 780.65),
    "200,400": (132, 665.36),
    "300,500": (150, 758.34),
    "600,300": (172, 873.45),
}
#: Tables 4 and 6: (steps, path length) at target (500, 500).
COMPARE_STATIC = {"DQN": (195, 981.34), "D3QN": (176, 887.28), "R-SAC": (171, 860.87)}
COMPARE_DYNAMIC = {"DQN": (218, 1097.56), "D3QN": (172, 866.15), "R-SAC": (159, 800.17)}
#: Table 7: ablation, static, target (500, 500).
ABLATION = {
    "w/o Expert Experience": (192, 967.56),
    "w/o Residual-like Network": (177, 893.81),
    "w/o Multi-step TD-error": (174, 876.42),
    "Full": (171, 860.87),
}


def target_key(target: tuple[float, float] | list[float]) -> str:
    """``(500, 500) -> "500,500"``, the key used by the tables above and by ``eval.json``."""
    return ",".join(f"{float(v):g}" for v in target)
