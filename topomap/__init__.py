"""topomap: semantic topological maps from occupancy grids.

The method is Martínez Mozos et al., *Using AdaBoost for Place Labeling and
Topological Map Building*; ``../shared/DESIGN.md`` restates every stage.
"""

__version__ = "0.1.0"
