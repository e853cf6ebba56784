"""Link topologies, line of sight and ground-station visibility."""

from dyncrb.topology.links import (
    LinkConstraints,
    line_of_sight,
    line_of_sight_degree,
    link_mask,
    nearest_visible_links,
    plus_grid_links,
    plus_grid_links_from_assignment,
)
from dyncrb.topology.visibility import (
    GROUND_VISIBILITY_MODES,
    coverage_half_angle_rad,
    ground_visibility,
    max_ground_range_m,
    max_isl_range_m,
)

__all__ = [
    "GROUND_VISIBILITY_MODES",
    "LinkConstraints",
    "coverage_half_angle_rad",
    "ground_visibility",
    "line_of_sight",
    "line_of_sight_degree",
    "link_mask",
    "max_ground_range_m",
    "max_isl_range_m",
    "nearest_visible_links",
    "plus_grid_links",
    "plus_grid_links_from_assignment",
]
