"""Physical constants shared by the plant and the controller."""

GRAVITY = 9.81  # m/s^2, the plant's (sim/plant.py) and every controller model's
