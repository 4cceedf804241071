//! Electrostatics of point charges in slab (2D-periodic) and fully periodic geometries.
