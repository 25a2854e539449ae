//! The smallest capsule (of a few candidate axes) that encloses a point set: how `setik init`
//! turns a box or a mesh into a body. A capsule is convex, so one that holds every vertex of a
//! mesh holds its every triangle too: the fit is exact for the geometry, not sampled.

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::collision::Capsule;
use crate::numeric::SplitMix64;

/// Relative steps of radius tried above the tightest one: a thicker capsule can be shorter,
/// and the volume decides.
const RADIUS_STEPS: usize = 24;
/// The largest radius tried, as a multiple of the tightest.
const RADIUS_SPAN: f64 = 1.8;

/// The enclosing capsule of least volume among the axes tried: the point set's three principal
/// axes and the three axes of its frame. `None` for an empty or non-finite set.
pub(crate) fn enclosing_capsule(points: &[Vector3<f64>]) -> Option<Capsule> {
    if points.is_empty() || points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return None;
    }
    let mean = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let cov = points
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<Matrix3<f64>>();
    let eigen = cov.symmetric_eigen();
    let mut axes: Vec<Vector3<f64>> = (0..3)
        .map(|k| eigen.eigenvectors.column(k).into())
        .collect();
    axes.extend([Vector3::x(), Vector3::y(), Vector3::z()]);
    axes.into_iter()
        .filter_map(|d| d.try_normalize(1e-12))
        .map(|d| along(points, d))
        .min_by(|a, b| volume(a).total_cmp(&volume(b)))
}

/// The capsule's volume [m³].
pub(crate) fn volume(c: &Capsule) -> f64 {
    let r = c.radius;
    std::f64::consts::PI * r * r * ((c.b - c.a).norm() + 4.0 / 3.0 * r)
}

/// The least-volume enclosing capsule with its axis along `d`: the axis goes through the centre
/// of the smallest circle holding the points projected across `d`; for each radius R from that
/// circle's up, the ends are as close as every point allows. A point at axial t, at r from the
/// axis, is inside when an end is within √(R² − r²) of t, so the ends are
/// a = minᵢ (tᵢ + √(R² − rᵢ²)) and b = maxᵢ (tᵢ − √(R² − rᵢ²)); where a > b a sphere holds
/// them all.
fn along(points: &[Vector3<f64>], d: Vector3<f64>) -> Capsule {
    let u = d
        .cross(&if d.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        })
        .normalize();
    let v = d.cross(&u);
    let across: Vec<Vector2<f64>> = points
        .iter()
        .map(|p| Vector2::new(p.dot(&u), p.dot(&v)))
        .collect();
    let (centre, r0) = smallest_circle(&across);
    let r2: Vec<f64> = across.iter().map(|c| (c - centre).norm_squared()).collect();
    let t: Vec<f64> = points.iter().map(|p| p.dot(&d)).collect();
    let axis_point = |s: f64| u * centre.x + v * centre.y + d * s;
    let mut best: Option<Capsule> = None;
    for k in 0..=RADIUS_STEPS {
        // A hair over the circle, for the rounding of √ at the points that define it.
        let radius = r0 * (1.0 + (RADIUS_SPAN - 1.0) * k as f64 / RADIUS_STEPS as f64) + 1e-9;
        let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
        for (ti, ri2) in t.iter().zip(&r2) {
            let s = (radius * radius - ri2).max(0.0).sqrt();
            a = a.min(ti + s);
            b = b.max(ti - s);
        }
        let c = if a <= b {
            Capsule {
                a: axis_point(a),
                b: axis_point(b),
                radius,
            }
        } else {
            Capsule::sphere(axis_point(0.5 * (a + b)), radius)
        };
        if best.as_ref().is_none_or(|old| volume(&c) < volume(old)) {
            best = Some(c);
        }
    }
    best.expect("RADIUS_STEPS ≥ 0 tries one radius")
}

/// The smallest circle enclosing `points` (Welzl's algorithm, iterative, on a seeded shuffle:
/// expected linear time). Returns its centre and radius.
fn smallest_circle(points: &[Vector2<f64>]) -> (Vector2<f64>, f64) {
    let mut p = points.to_vec();
    let mut rng = SplitMix64(0x00c1_c1e5);
    for i in (1..p.len()).rev() {
        p.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
    }
    let inside =
        |c: &(Vector2<f64>, f64), q: &Vector2<f64>| (q - c.0).norm() <= c.1 * (1.0 + 1e-12) + 1e-12;
    let mut c = (p[0], 0.0);
    for i in 1..p.len() {
        if inside(&c, &p[i]) {
            continue;
        }
        c = (p[i], 0.0);
        for j in 0..i {
            if inside(&c, &p[j]) {
                continue;
            }
            c = ((p[i] + p[j]) * 0.5, (p[i] - p[j]).norm() * 0.5);
            for k in 0..j {
                if !inside(&c, &p[k]) {
                    c = circumcircle(p[i], p[j], p[k]);
                }
            }
        }
    }
    c
}

/// The circle through three points; for (nearly) collinear ones, the circle on the farthest
/// two as diameter.
fn circumcircle(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>) -> (Vector2<f64>, f64) {
    let (ab, ac) = (b - a, c - a);
    let det = 2.0 * (ab.x * ac.y - ab.y * ac.x);
    if det.abs() < 1e-18 {
        let pairs = [(a, b), (a, c), (b, c)];
        let (p, q) = pairs
            .into_iter()
            .max_by(|x, y| (x.0 - x.1).norm().total_cmp(&(y.0 - y.1).norm()))
            .expect("three pairs");
        return ((p + q) * 0.5, (p - q).norm() * 0.5);
    }
    let (ab2, ac2) = (ab.norm_squared(), ac.norm_squared());
    let centre = a + Vector2::new(ac.y * ab2 - ab.y * ac2, ab.x * ac2 - ac.x * ab2) / det;
    (
        centre,
        (centre - a)
            .norm()
            .max((centre - b).norm())
            .max((centre - c).norm()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dist_to_capsule(p: &Vector3<f64>, c: &Capsule) -> f64 {
        let ab = c.b - c.a;
        let t = if ab.norm_squared() > 0.0 {
            ((p - c.a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (p - c.axis_point(t)).norm() - c.radius
    }

    #[test]
    fn a_box_is_enclosed_by_a_capsule_along_its_long_side() {
        let mut pts = Vec::new();
        for x in [-0.3, 0.3] {
            for y in [-0.05, 0.05] {
                for z in [-0.04, 0.04] {
                    pts.push(Vector3::new(x, y, z));
                }
            }
        }
        let c = enclosing_capsule(&pts).unwrap();
        assert!(pts.iter().all(|p| dist_to_capsule(p, &c) <= 1e-9));
        let axis = (c.b - c.a).normalize();
        assert!(axis.x.abs() > 0.999, "axis {axis:?}");
        // The cross-section's circle holds the 0.1 × 0.08 rectangle: r = √(0.05² + 0.04²).
        assert!((c.radius - 0.0640).abs() < 0.02, "radius {}", c.radius);
    }

    #[test]
    fn points_on_a_sphere_give_a_sphere_of_that_radius() {
        let mut rng = SplitMix64(7);
        let pts: Vec<_> = (0..500)
            .map(|_| {
                let v = Vector3::new(
                    rng.next_f64() - 0.5,
                    rng.next_f64() - 0.5,
                    rng.next_f64() - 0.5,
                );
                Vector3::new(1.0, 2.0, 3.0) + v.normalize() * 0.1
            })
            .collect();
        let c = enclosing_capsule(&pts).unwrap();
        assert!(pts.iter().all(|p| dist_to_capsule(p, &c) <= 1e-9));
        assert!(c.radius < 0.11 && (c.b - c.a).norm() < 0.05, "{c:?}");
    }

    #[test]
    fn the_smallest_circle_of_a_square_is_its_circumcircle() {
        let sq = [
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(1.0, 1.0),
            Vector2::new(0.0, 1.0),
            Vector2::new(0.5, 0.5),
        ];
        let (c, r) = smallest_circle(&sq);
        assert!((c - Vector2::new(0.5, 0.5)).norm() < 1e-12 && (r - 0.5f64.sqrt()).abs() < 1e-12);
    }
}
