//! Numerics shared by the hierarchy, the tasks and the solver, and depending on none of them: a
//! leaf module, so that `task` (manipulability's determinant) and `hierarchy` (a level's own
//! damping) need not import the solver they feed.

pub mod dls;
