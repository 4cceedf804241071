//! Neighbor search: a cell grid ([`cell_list`]) and a Verlet list with a skin ([`verlet_list`]).
//!
//! The Verlet list stores each candidate pair once (i < j by index) with the periodic image
//! shift that was the minimum image when the list was built. Positions are wrapped only at a
//! rebuild, so the stored shift stays valid until the next one. With Lees–Edwards the pairs
//! that cross the sheared z boundary also store their z image, and their x shift follows the
//! moving offset (see [`verlet_list`]).

pub mod cell_list;
pub mod verlet_list;

pub use cell_list::CellGrid;
pub use verlet_list::VerletList;
