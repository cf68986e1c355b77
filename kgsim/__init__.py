"""kgsim: a numba DEM (Hertz-Mindlin no-slip, rolling friction, multi-sphere stalks, walls).

Public API: Scene, SimulationError, materials (Material, Interaction, MaterialSet,
paper_materials), templates (Template, sphere_template, paper_templates, load_templates),
walls in kgsim.geometry, effects in kgsim.effects, insertion in kgsim.factory.
"""
from kgsim.materials import Interaction, Material, MaterialSet, paper_materials, STALK, STEEL, PAPER
from kgsim.shapes import Template, load_templates, make_template, paper_templates, sphere_template
from kgsim.scene import Recorder, Scene, SimulationError, rayleigh_time

__all__ = ["Scene", "Recorder", "SimulationError", "rayleigh_time", "Material", "Interaction", "MaterialSet",
           "paper_materials", "STALK", "STEEL", "PAPER", "Template", "load_templates", "make_template",
           "paper_templates", "sphere_template"]
