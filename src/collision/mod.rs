//! Collision geometry: the arm's bodies (capsules on its links), the obstacles around it, and
//! their signed distances. The distance *tasks* built on it are in [`crate::task::distance`].
//!
//! - [`Body`]: a capsule or sphere fixed to a chain link, radius padded (the YAML `collision:`
//!   section).
//! - [`Obstacle`]: a sphere, capsule, cylinder (as the capsule that encloses it), box or
//!   half-space in the base frame. The YAML `obstacles:` are part of the configuration; live
//!   ones (`~/obstacles`) are an [`ObstacleSet`] of preallocated slots in the solver's
//!   [`crate::task::Shared`], replaced between steps without allocating ([`ObstacleSet::swap`]).
//! - [`ObstacleTable`]: the live set keyed by (namespace, id) as visualization_msgs markers
//!   address them: ADD/MODIFY, DELETE, DELETEALL, applied all-or-nothing off the control thread.

pub mod geometry;

pub use geometry::{Capsule, Contact, Cuboid, HalfSpace};

use nalgebra::Vector3;

use crate::model::{Data, Model};

/// A body of the arm: a capsule (or sphere) in the frame of a chain link, radius padded.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// The link's name (for reports).
    pub link: String,
    /// The moving frame the link sits on ([`crate::model::ChainLink::frame`]).
    pub frame: usize,
    /// The capsule in that moving frame (the link placement folded in), padded.
    pub local: Capsule,
}

impl Body {
    /// A body on the chain link `link` of `model`: `capsule` in the link's frame, with `padding`
    /// added to its radius.
    ///
    /// # Errors
    /// [`crate::ModelError::NotOnChain`] if the link is not on the chain.
    pub fn on_link(
        model: &Model,
        link: &str,
        capsule: Capsule,
        padding: f64,
    ) -> Result<Self, crate::ModelError> {
        let l = model.chain_link(link)?;
        let mut local = capsule.transformed(&l.frame_from_link);
        local.radius += padding;
        Ok(Self {
            link: link.to_string(),
            frame: l.frame,
            local,
        })
    }

    /// The body in the base frame for the kinematics in `data`.
    pub fn world(&self, data: &Data) -> Capsule {
        self.local.transformed(&data.frames[self.frame])
    }
}

/// The sphere that holds a capsule: on its axis's middle, half its axis plus its radius.
pub fn capsule_bound(c: &Capsule) -> (Vector3<f64>, f64) {
    ((c.a + c.b) * 0.5, 0.5 * (c.b - c.a).norm() + c.radius)
}

/// A sphere of `radius` at a distance drawn uniformly in [`near`, `far`) from the base origin,
/// in a direction drawn from `rng`: the scenes of `setik bench` and of the broad phase's tests.
pub fn random_sphere(
    rng: &mut crate::numeric::SplitMix64,
    (near, far): (f64, f64),
    radius: f64,
) -> Obstacle {
    let d = Vector3::new(
        rng.next_f64() - 0.5,
        rng.next_f64() - 0.5,
        rng.next_f64() - 0.5,
    );
    let r = near + (far - near) * rng.next_f64();
    Obstacle::Capsule(Capsule::sphere(d.normalize() * r, radius))
}

/// An obstacle, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Obstacle {
    /// A sphere or capsule (a cylinder is given as the capsule that encloses it).
    Capsule(Capsule),
    /// A box.
    Cuboid(Cuboid),
    /// What is below a plane.
    HalfSpace(HalfSpace),
}

impl Obstacle {
    /// The body's closest approach to the obstacle.
    pub fn contact(&self, body: &Capsule) -> Contact {
        match self {
            Obstacle::Capsule(c) => geometry::capsule_capsule(body, c),
            Obstacle::Cuboid(b) => geometry::capsule_cuboid(body, b),
            Obstacle::HalfSpace(h) => geometry::capsule_half_space(body, h),
        }
    }

    /// A sphere that holds the obstacle (its centre and radius), for the distance tasks' broad
    /// phase; `None` for a half-space, which no sphere holds.
    pub fn bounding_sphere(&self) -> Option<(Vector3<f64>, f64)> {
        match self {
            Obstacle::Capsule(c) => Some(capsule_bound(c)),
            Obstacle::Cuboid(b) => Some((b.pose.translation.vector, b.half.norm())),
            Obstacle::HalfSpace(_) => None,
        }
    }

    /// The shape's name, for reports.
    pub fn shape_name(&self) -> &'static str {
        match self {
            Obstacle::Capsule(c) if c.a == c.b => "sphere",
            Obstacle::Capsule(_) => "capsule",
            Obstacle::Cuboid(_) => "box",
            Obstacle::HalfSpace(_) => "plane",
        }
    }

    /// Whether every number is finite and every size positive (a half-space's normal is a unit
    /// vector by its type).
    pub fn is_valid(&self) -> bool {
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        match self {
            Obstacle::Capsule(c) => {
                finite(&c.a) && finite(&c.b) && c.radius.is_finite() && c.radius > 0.0
            }
            Obstacle::Cuboid(b) => {
                finite(&b.pose.translation.vector)
                    && b.pose.rotation.coords.iter().all(|x| x.is_finite())
                    && finite(&b.half)
                    && b.half.iter().all(|h| *h > 0.0)
            }
            Obstacle::HalfSpace(h) => finite(&h.normal) && h.offset.is_finite(),
        }
    }
}

/// The live obstacles: up to a fixed number of slots, allocated once, each with its bounding
/// sphere (computed when the set is filled, off the control thread, so that the distance tasks'
/// broad phase reads it instead of computing it every step).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ObstacleSet {
    shapes: Vec<Obstacle>,
    /// [`Obstacle::bounding_sphere`] of each shape.
    bounds: Vec<Option<(Vector3<f64>, f64)>>,
}

impl ObstacleSet {
    /// An empty set with room for `capacity` obstacles.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            shapes: Vec::with_capacity(capacity),
            bounds: Vec::with_capacity(capacity),
        }
    }

    /// Room for at least `capacity` obstacles (setup time).
    pub fn reserve(&mut self, capacity: usize) {
        self.shapes
            .reserve(capacity.saturating_sub(self.shapes.len()));
        self.bounds
            .reserve(capacity.saturating_sub(self.bounds.len()));
    }

    /// How many obstacles fit without allocating.
    pub fn capacity(&self) -> usize {
        self.shapes.capacity().min(self.bounds.capacity())
    }

    /// The obstacles.
    pub fn shapes(&self) -> &[Obstacle] {
        &self.shapes
    }

    /// Each obstacle's bounding sphere (centre, radius), `None` for a half-space.
    pub fn bounds(&self) -> &[Option<(Vector3<f64>, f64)>] {
        &self.bounds
    }

    /// Number of obstacles.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// No obstacle.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// Replace the contents by `shapes`, without allocating.
    ///
    /// # Errors
    /// More shapes than the capacity: the set is unchanged, and the error gives both numbers.
    pub fn copy_from(&mut self, shapes: &[Obstacle]) -> Result<(), (usize, usize)> {
        if shapes.len() > self.capacity() {
            return Err((shapes.len(), self.capacity()));
        }
        self.shapes.clear();
        self.shapes.extend_from_slice(shapes);
        self.bounds.clear();
        self.bounds
            .extend(shapes.iter().map(Obstacle::bounding_sphere));
        Ok(())
    }

    /// Exchange contents with `other` (no copy, no allocation): how the control loop takes a set
    /// prepared off its thread, handing back the old one.
    pub fn swap(&mut self, other: &mut ObstacleSet) {
        std::mem::swap(self, other);
    }
}

/// A marker-style update of [`ObstacleTable`].
#[derive(Debug, Clone, PartialEq)]
pub enum Update {
    /// Add the obstacle under (namespace, id), or replace the one there (ADD and MODIFY).
    Put {
        /// The marker's namespace.
        ns: String,
        /// The marker's id.
        id: i32,
        /// The shape.
        obstacle: Obstacle,
    },
    /// Remove (namespace, id); absent is not an error (as rviz).
    Delete {
        /// The marker's namespace.
        ns: String,
        /// The marker's id.
        id: i32,
    },
    /// Remove every obstacle (DELETEALL; the YAML obstacles stay, they are configuration).
    DeleteAll,
}

/// The live obstacles keyed as markers key them. Kept by the node off the control thread; its
/// [`ObstacleTable::set`] is what the control loop swaps in.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleTable {
    max: usize,
    entries: Vec<(String, i32, Obstacle)>,
}

/// A batch of updates refused as a whole: the table is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TableError {
    /// The batch would hold more obstacles than there are slots.
    #[error("{wanted} obstacles after this update; max_obstacles = {max}: delete some first, or raise max_obstacles in the configuration")]
    Full {
        /// How many the batch would leave.
        wanted: usize,
        /// The slots.
        max: usize,
    },
}

impl ObstacleTable {
    /// An empty table of at most `max` obstacles.
    pub fn new(max: usize) -> Self {
        Self {
            max,
            entries: Vec::with_capacity(max),
        }
    }

    /// Number of obstacles.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// No obstacle.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The (namespace, id, obstacle) entries, in the order they were added.
    pub fn entries(&self) -> &[(String, i32, Obstacle)] {
        &self.entries
    }

    /// Apply `updates` in order, all or nothing.
    ///
    /// # Errors
    /// [`TableError::Full`] if the result has more than `max` obstacles; the table is then
    /// unchanged.
    pub fn apply(&mut self, updates: Vec<Update>) -> Result<(), TableError> {
        let mut next = self.entries.clone();
        for u in updates {
            match u {
                Update::Put { ns, id, obstacle } => {
                    match next.iter_mut().find(|(n, i, _)| *n == ns && *i == id) {
                        Some(e) => e.2 = obstacle,
                        None => next.push((ns, id, obstacle)),
                    }
                }
                Update::Delete { ns, id } => next.retain(|(n, i, _)| !(*n == ns && *i == id)),
                Update::DeleteAll => next.clear(),
            }
        }
        if next.len() > self.max {
            return Err(TableError::Full {
                wanted: next.len(),
                max: self.max,
            });
        }
        self.entries = next;
        Ok(())
    }

    /// The obstacles as a set with `max` slots, for the control loop.
    pub fn set(&self) -> ObstacleSet {
        let mut s = ObstacleSet::with_capacity(self.max);
        s.shapes.extend(self.entries.iter().map(|e| e.2));
        s.bounds
            .extend(s.shapes.iter().map(Obstacle::bounding_sphere));
        s
    }
}
