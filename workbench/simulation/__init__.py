"""The simulated cell: a PyBullet stand-in for the cameras and robots of a real workbench.

`simulate_scene` renders a scene folder from a recipe; `build_cell` builds the same cell into
any PyBullet client (the physics executor replays robot programs in it).
"""

from workbench.simulation.camera import PIXEL_CONVENTION, Camera, pixels_from_points
from workbench.simulation.cell import (
    Cell,
    CellConfig,
    CellRobot,
    Kinematics,
    UnreachableError,
    build_cell,
)
from workbench.simulation.recipe import Recipe, RecipeError, load_recipe
from workbench.simulation.simulate import simulate_scene

__all__ = [
    "PIXEL_CONVENTION",
    "Camera",
    "Cell",
    "CellConfig",
    "CellRobot",
    "Kinematics",
    "Recipe",
    "RecipeError",
    "UnreachableError",
    "build_cell",
    "load_recipe",
    "pixels_from_points",
    "simulate_scene",
]
