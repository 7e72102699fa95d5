# The robot on flat ground: what `diagrams/simulation.py` loads before adding the
# scenario's obstacles. The ground model is static (welded to the world). Paths are package://wheeled_mini_cheetah/...
directives:
- add_model:
    name: wheeled_mini_cheetah
    file: package://wheeled_mini_cheetah/wheeled_mini_cheetah.urdf
- add_model:
    name: ground
    file: package://wheeled_mini_cheetah/ground.sdf
