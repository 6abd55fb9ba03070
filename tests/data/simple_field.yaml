# A 200 x 200 field with one obstacle between the start (0, 0) and the target (150, 150).
width: 200
height: 200
obstacles:
  - [60, 60, 40, 40]
