//! Signed distances between the arm's capsules and the obstacle shapes, with their witness
//! points and the separating normal.
//!
//! Every body of the arm is a [`Capsule`] (a segment swept by a sphere; a sphere is a capsule
//! whose segment is a point). An obstacle is a capsule, a [`Cuboid`] or a [`HalfSpace`]. The
//! distance is **signed**: negative by the penetration depth when the shapes overlap, so a body
//! that starts inside is pushed out along the normal instead of seeing a flat zero.
//!
//! The normal n̂ of a [`Contact`] points from the obstacle (or the second body) towards the
//! body, so d(distance)/dt = n̂ · (v_body − v_other) at the witness points: the row of a
//! distance task (`crate::task::distance`).
//!
//! Where the normal is undefined (two segments that intersect, a segment through a box's
//! centre) a fixed fallback is used, so the output is always finite: the distance is exact, and
//! the direction is one that separates, not necessarily the shortest.

use nalgebra::{Isometry3, Point3, Unit, Vector3};

/// Below this, two points are the same and a direction through them is undefined [m].
const TINY: f64 = 1e-12;

/// A capsule: the points within `radius` of the segment `a`–`b` (a sphere when `a == b`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the axis [m].
    pub a: Vector3<f64>,
    /// The other end [m].
    pub b: Vector3<f64>,
    /// Radius [m], ≥ 0.
    pub radius: f64,
}

impl Capsule {
    /// A sphere.
    pub fn sphere(center: Vector3<f64>, radius: f64) -> Self {
        Self {
            a: center,
            b: center,
            radius,
        }
    }

    /// The capsule moved by `iso`.
    pub fn transformed(&self, iso: &Isometry3<f64>) -> Self {
        Self {
            a: iso.transform_point(&Point3::from(self.a)).coords,
            b: iso.transform_point(&Point3::from(self.b)).coords,
            radius: self.radius,
        }
    }

    /// The point of the axis at parameter t ∈ [0, 1].
    pub fn axis_point(&self, t: f64) -> Vector3<f64> {
        self.a + (self.b - self.a) * t
    }
}

/// A box: half-extents along the axes of `pose` (its centre and orientation in the base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cuboid {
    /// `base_from_box`.
    pub pose: Isometry3<f64>,
    /// Half the sizes [m], each > 0.
    pub half: Vector3<f64>,
}

/// The half-space {x : n̂ · x ≤ offset}: what is below a plane (a table, a wall).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfSpace {
    /// Outward unit normal (from the obstacle into free space).
    pub normal: Unit<Vector3<f64>>,
    /// n̂ · x of the plane's points [m].
    pub offset: f64,
}

/// The closest approach of a body to an obstacle (or to another body).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Signed distance [m]: > 0 apart, < 0 overlapping by that depth.
    pub distance: f64,
    /// Unit normal from the obstacle towards the body.
    pub normal: Vector3<f64>,
    /// Witness point on the body's surface.
    pub on_body: Vector3<f64>,
    /// Witness point on the obstacle's surface.
    pub on_other: Vector3<f64>,
}

/// A unit vector orthogonal to `d` (any, deterministic), +z when `d` is zero.
fn orthogonal(d: Vector3<f64>) -> Vector3<f64> {
    if d.norm() <= TINY {
        return Vector3::z();
    }
    let pick = if d.x.abs() < 0.9 * d.norm() {
        Vector3::x()
    } else {
        Vector3::y()
    };
    d.cross(&pick).normalize()
}

/// Closest points of the segments p1–q1 and p2–q2: the parameters (s, t) ∈ [0, 1]² of
/// p1 + s(q1 − p1) and p2 + t(q2 − p2). Ericson, *Real-Time Collision Detection*, §5.1.9,
/// with the degenerate (point) segments handled.
pub fn segment_segment(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> (f64, f64) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    if a <= TINY && e <= TINY {
        return (0.0, 0.0);
    }
    if a <= TINY {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= TINY {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    // Parallel segments (denom ≈ 0): any s; take s = 0 and let t follow.
    let mut s = if denom > TINY * a * e {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// Capsule `body` against capsule `other` (a sphere, a capsule or an enclosed cylinder, or
/// another body of the arm).
pub fn capsule_capsule(body: &Capsule, other: &Capsule) -> Contact {
    let (s, t) = segment_segment(&body.a, &body.b, &other.a, &other.b);
    let pa = body.axis_point(s);
    let pb = other.axis_point(t);
    let gap_v = pa - pb;
    let gap = gap_v.norm();
    let n = if gap > TINY {
        gap_v / gap
    } else {
        // Axes that meet: push apart across both axes (their common normal), else along one.
        // Only here, as it costs two roots.
        let c = (body.b - body.a).cross(&(other.b - other.a));
        if c.norm() > TINY {
            c.normalize()
        } else {
            orthogonal(body.b - body.a + (other.b - other.a))
        }
    };
    Contact {
        distance: gap - body.radius - other.radius,
        normal: n,
        on_body: pa - n * body.radius,
        on_other: pb + n * other.radius,
    }
}

/// Signed distance from the point `p` (base frame) to the box, with the unit normal of the
/// box's surface there (outward) and the closest surface point.
pub fn point_cuboid(p: &Vector3<f64>, cuboid: &Cuboid) -> (f64, Vector3<f64>, Vector3<f64>) {
    point_cuboid_towards(p, cuboid, p)
}

/// [`point_cuboid`], with the side of a point inside the box that sits on a mid-plane (where
/// two opposite faces are equally near) taken from `towards` instead.
fn point_cuboid_towards(
    p: &Vector3<f64>,
    cuboid: &Cuboid,
    towards: &Vector3<f64>,
) -> (f64, Vector3<f64>, Vector3<f64>) {
    let to_local = |v: &Vector3<f64>| {
        cuboid
            .pose
            .inverse_transform_point(&Point3::from(*v))
            .coords
    };
    let local = to_local(p);
    let h = cuboid.half;
    let clamped = Vector3::new(
        local.x.clamp(-h.x, h.x),
        local.y.clamp(-h.y, h.y),
        local.z.clamp(-h.z, h.z),
    );
    let out = local - clamped;
    let (distance, n_local, surface) = if out.norm() > TINY {
        let d = out.norm();
        (d, out / d, clamped)
    } else {
        // Inside (or on the surface): the nearest face, whose depth is the largest
        // (least negative) of |p_i| − h_i.
        let mut axis = 0;
        let mut best = f64::NEG_INFINITY;
        for i in 0..3 {
            let depth = local[i].abs() - h[i];
            if depth > best {
                best = depth;
                axis = i;
            }
        }
        let mut n = Vector3::zeros();
        let side = if local[axis].abs() > 1e-9 {
            local[axis]
        } else {
            to_local(towards)[axis]
        };
        n[axis] = if side >= 0.0 { 1.0 } else { -1.0 };
        let mut surface = local;
        surface[axis] = n[axis] * h[axis];
        (best, n, surface)
    };
    (
        distance,
        cuboid.pose.rotation * n_local,
        cuboid.pose.transform_point(&Point3::from(surface)).coords,
    )
}

/// Capsule `body` against a box. The box's signed distance function is convex, so along the
/// axis it is a convex function of the parameter t and a golden-section search finds its
/// minimum; 60 iterations bring the bracket below 1e-12 of the axis length.
pub fn capsule_cuboid(body: &Capsule, cuboid: &Cuboid) -> Contact {
    let f = |t: f64| point_cuboid(&body.axis_point(t), cuboid).0;
    let t = if (body.b - body.a).norm() <= TINY {
        0.0
    } else {
        const INV_PHI: f64 = 0.618_033_988_749_894_9;
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        let mut x1 = hi - INV_PHI * (hi - lo);
        let mut x2 = lo + INV_PHI * (hi - lo);
        let (mut f1, mut f2) = (f(x1), f(x2));
        for _ in 0..60 {
            if f1 <= f2 {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - INV_PHI * (hi - lo);
                f1 = f(x1);
            } else {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + INV_PHI * (hi - lo);
                f2 = f(x2);
            }
        }
        // The ends themselves: the minimum of a convex function on [0, 1] may sit on one.
        let mid = 0.5 * (lo + hi);
        let (t, d) = [(0.0, f(0.0)), (1.0, f(1.0)), (mid, f(mid))]
            .into_iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((mid, f(mid)));
        if d < 0.0 {
            // The axis is inside the box, where the depth along it can be flat (an axis
            // through a slab is as deep wherever it crosses the mid-plane): take the middle of
            // the deepest stretch, which moves continuously with the capsule, rather than
            // wherever the search stopped, whose side of the mid-plane (and so the sign of the
            // normal) would flip from step to step.
            let deepest = |x: f64| f(x) <= d + 1e-9;
            let edge = |mut inside: f64, mut outside: f64| {
                if deepest(outside) {
                    return outside;
                }
                for _ in 0..50 {
                    let m = 0.5 * (inside + outside);
                    if deepest(m) {
                        inside = m;
                    } else {
                        outside = m;
                    }
                }
                inside
            };
            0.5 * (edge(t, 0.0) + edge(t, 1.0))
        } else {
            t
        }
    };
    let p = body.axis_point(t);
    // An axis through the box's mid-plane: pushed out on the side where most of it is.
    let (d, n, surface) = point_cuboid_towards(&p, cuboid, &body.axis_point(0.5));
    Contact {
        distance: d - body.radius,
        normal: n,
        on_body: p - n * body.radius,
        on_other: surface,
    }
}

/// One end of capsule `body` (the axis point at `t`, 0 or 1) against a half-space: a capsule
/// has two, and a task takes both into its soft minimum, so a link lying parallel to a table
/// does not switch between its ends.
pub fn capsule_end_half_space(body: &Capsule, t: f64, half_space: &HalfSpace) -> Contact {
    let n = half_space.normal.into_inner();
    let p = body.axis_point(t);
    let height = n.dot(&p) - half_space.offset;
    Contact {
        distance: height - body.radius,
        normal: n,
        on_body: p - n * body.radius,
        on_other: p - n * height,
    }
}

/// Capsule `body` against a half-space: the lower of its two ends.
pub fn capsule_half_space(body: &Capsule, half_space: &HalfSpace) -> Contact {
    let a = capsule_end_half_space(body, 0.0, half_space);
    let b = capsule_end_half_space(body, 1.0, half_space);
    if b.distance < a.distance {
        b
    } else {
        a
    }
}
