//! A URDF element's geometry as a point set or a body: meshes read with mesh-loader (STL,
//! COLLADA, OBJ), `package://` resolved without ROS.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Vector3};

use super::InitError;
use crate::collision::Capsule;
use crate::model::{UrdfElement, UrdfShape};

/// Where `package://NAME/…` URIs point: `--package NAME=DIR` first, then the ament index of
/// `AMENT_PREFIX_PATH` (a sourced ROS 2 workspace), as `ament_index_python` looks them up.
#[derive(Debug, Clone, Default)]
pub struct Packages {
    /// NAME → its share directory, from the command line.
    pub given: Vec<(String, PathBuf)>,
    /// The prefixes of `AMENT_PREFIX_PATH`, in order.
    pub ament_prefixes: Vec<PathBuf>,
}

impl Packages {
    /// `given`, and the ament prefixes of the environment.
    pub fn from_env(given: Vec<(String, PathBuf)>) -> Self {
        let ament_prefixes = std::env::var_os("AMENT_PREFIX_PATH")
            .map(|v| std::env::split_paths(&v).collect())
            .unwrap_or_default();
        Self {
            given,
            ament_prefixes,
        }
    }

    /// The share directory of package `name`.
    fn share(&self, name: &str) -> Option<PathBuf> {
        if let Some((_, dir)) = self.given.iter().find(|(n, _)| n == name) {
            return Some(dir.clone());
        }
        self.ament_prefixes.iter().find_map(|prefix| {
            let marker = prefix
                .join("share/ament_index/resource_index/packages")
                .join(name);
            marker.is_file().then(|| prefix.join("share").join(name))
        })
    }

    /// The file a URDF `filename` names: `package://NAME/rest`, `file://PATH`, or a path relative
    /// to the URDF's directory.
    pub(crate) fn resolve(
        &self,
        filename: &str,
        urdf_dir: &Path,
        link: &str,
    ) -> Result<PathBuf, InitError> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (name, inside) = rest.split_once('/').unwrap_or((rest, ""));
            let Some(share) = self.share(name) else {
                return Err(InitError::Package {
                    link: link.to_string(),
                    filename: filename.to_string(),
                    package: name.to_string(),
                });
            };
            return Ok(share.join(inside));
        }
        if let Some(path) = filename.strip_prefix("file://") {
            return Ok(PathBuf::from(path));
        }
        Ok(urdf_dir.join(filename))
    }
}

/// The vertices of the mesh at `path`, scaled, in the frame the element places it.
pub(crate) fn mesh_points(
    path: &Path,
    scale: [f64; 3],
    place: &Isometry3<f64>,
    link: &str,
) -> Result<Vec<Vector3<f64>>, InitError> {
    let unreadable = |why: String| InitError::Mesh {
        link: link.to_string(),
        path: path.to_path_buf(),
        why,
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if !matches!(ext.as_str(), "stl" | "dae" | "obj") {
        return Err(unreadable(format!(
            "the format {ext:?} is not read: STL, DAE (COLLADA) and OBJ are"
        )));
    }
    let bytes = std::fs::read(path).map_err(|e| unreadable(e.to_string()))?;
    let loader = mesh_loader::Loader::default();
    // mesh-loader takes the format from the name, and reads an OBJ's material file from disk.
    let scene = loader
        .load_from_slice(&bytes, path)
        .map_err(|e| unreadable(e.to_string()))?;
    let points: Vec<Vector3<f64>> = scene
        .meshes
        .iter()
        .flat_map(|m| m.vertices.iter())
        .map(|v| {
            let p = Point3::new(
                f64::from(v[0]) * scale[0],
                f64::from(v[1]) * scale[1],
                f64::from(v[2]) * scale[2],
            );
            place.transform_point(&p).coords
        })
        .collect();
    if points.is_empty() {
        return Err(unreadable("it has no vertices".into()));
    }
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(unreadable(
            "it has a vertex that is not a finite number".into(),
        ));
    }
    Ok(points)
}

/// What one element becomes, in its chain link's frame.
#[derive(Debug, Clone)]
pub(crate) struct Fitted {
    /// The body (unpadded).
    pub(crate) capsule: Capsule,
    /// Where it came from, for the comment beside it.
    pub(crate) source: String,
    /// The vertices it encloses (a mesh's or a box's corners); empty for a sphere, a capsule or
    /// a cylinder, which are their own bodies.
    pub(crate) points: Vec<Vector3<f64>>,
}

/// The body of one URDF element: spheres and capsules as they are, a cylinder as the capsule
/// that encloses it (the same axis and radius), a box and a mesh as their fitted capsule
/// ([`super::fit::enclosing_capsule`]). An element off the chain (a finger) is fitted over all
/// its sampled poses, its radius grown by what the motion between samples can add
/// ([`crate::model::Sweep::sagitta`]).
pub(crate) fn fit_element(
    e: &UrdfElement,
    packages: &Packages,
    urdf_dir: &Path,
) -> Result<Fitted, InitError> {
    let core = core(e, packages, urdf_dir)?;
    let tag = if e.visual { "<visual>" } else { "<collision>" };
    let Some(sweep) = &e.sweep else {
        let place = e.link_from_shape;
        let points: Vec<Vector3<f64>> = core
            .points
            .iter()
            .map(|p| place.transform_point(&Point3::from(*p)).coords)
            .collect();
        let on = if e.link == e.chain_link {
            String::new()
        } else {
            format!(" of {} (fixed to it)", e.link)
        };
        let capsule = if core.vertices {
            super::fit::enclosing_capsule(&points).ok_or_else(|| core.unfitted(e))?
        } else {
            // A sphere's centre, or a capsule's or cylinder's two ends.
            Capsule {
                a: points[0],
                b: points[points.len() - 1],
                radius: core.radius,
            }
        };
        return Ok(Fitted {
            capsule,
            source: format!("{tag} {}{on}", core.what),
            points: if core.vertices { points } else { vec![] },
        });
    };
    let mut points = Vec::with_capacity(core.points.len() * sweep.poses.len());
    for place in &sweep.poses {
        points.extend(
            core.points
                .iter()
                .map(|p| place.transform_point(&Point3::from(*p)).coords),
        );
    }
    let mut capsule = super::fit::enclosing_capsule(&points).ok_or_else(|| core.unfitted(e))?;
    let lever = points
        .iter()
        .map(|p| (p - sweep.pivots.0).norm())
        .fold(0.0, f64::max)
        + core.radius;
    capsule.radius += core.radius + sweep.sagitta(lever);
    let joints: Vec<String> = sweep
        .joints
        .iter()
        .map(|(j, lo, hi)| format!("{j} [{lo:.3}, {hi:.3}]"))
        .collect();
    Ok(Fitted {
        capsule,
        source: format!(
            "{tag} {} of {} (off the chain: over {} every {} rad, {} poses, +{:.1e} m between them)",
            core.what,
            e.link,
            joints.join(", "),
            sweep.step,
            sweep.poses.len(),
            sweep.sagitta(lever)
        ),
        points: if core.vertices { points } else { vec![] },
    })
}

/// An element's geometry in its own frame: the points a body must enclose, grown by `radius`.
struct Core {
    /// A sphere's centre, a capsule's or cylinder's two ends, a box's corners, a mesh's
    /// vertices.
    points: Vec<Vector3<f64>>,
    radius: f64,
    /// `points` are a box's or a mesh's vertices, to be fitted.
    vertices: bool,
    /// For the comment beside the body.
    what: String,
    /// The mesh file, for an error.
    path: Option<PathBuf>,
}

impl Core {
    fn unfitted(&self, e: &UrdfElement) -> InitError {
        match &self.path {
            Some(path) => InitError::Mesh {
                link: e.link.clone(),
                path: path.clone(),
                why: "no capsule fits its vertices".into(),
            },
            None => InitError::Shape {
                link: e.link.clone(),
                why: format!("no capsule fits its {}", self.what),
            },
        }
    }
}

/// Validate `e`'s shape and give its [`Core`].
fn core(e: &UrdfElement, packages: &Packages, urdf_dir: &Path) -> Result<Core, InitError> {
    let tag = if e.visual { "<visual>" } else { "<collision>" };
    let bad = |what: &str, v: f64| InitError::Shape {
        link: e.link.clone(),
        why: format!("{tag} {what} {v}: must be a finite number > 0"),
    };
    let positive = |what: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(bad(what, v))
        }
    };
    let primitive = |points, radius, what| Core {
        points,
        radius,
        vertices: false,
        what,
        path: None,
    };
    Ok(match &e.shape {
        UrdfShape::Sphere { radius } => {
            let r = positive("sphere radius", *radius)?;
            primitive(vec![Vector3::zeros()], r, format!("sphere r {r}"))
        }
        UrdfShape::Capsule { radius, length } | UrdfShape::Cylinder { radius, length } => {
            let (r, l) = (positive("radius", *radius)?, positive("length", *length)?);
            let kind = if matches!(e.shape, UrdfShape::Capsule { .. }) {
                "capsule"
            } else {
                "cylinder (its enclosing capsule)"
            };
            let ends = vec![
                Vector3::new(0.0, 0.0, -0.5 * l),
                Vector3::new(0.0, 0.0, 0.5 * l),
            ];
            primitive(ends, r, format!("{kind} r {r} length {l}"))
        }
        UrdfShape::Box { size } => {
            for v in size {
                positive("box size", *v)?;
            }
            let h = size.map(|s| 0.5 * s);
            let mut corners = Vec::with_capacity(8);
            for sx in [-1.0, 1.0] {
                for sy in [-1.0, 1.0] {
                    for sz in [-1.0, 1.0] {
                        corners.push(Vector3::new(sx * h[0], sy * h[1], sz * h[2]));
                    }
                }
            }
            Core {
                points: corners,
                radius: 0.0,
                vertices: true,
                what: format!("box {size:?} (fitted capsule)"),
                path: None,
            }
        }
        UrdfShape::Mesh { filename, scale } => {
            for v in scale {
                if !(v.is_finite() && *v != 0.0) {
                    return Err(bad("mesh scale", *v));
                }
            }
            let path = packages.resolve(filename, urdf_dir, &e.link)?;
            let points = mesh_points(&path, *scale, &Isometry3::identity(), &e.link)?;
            let scaled = if *scale == [1.0; 3] {
                String::new()
            } else {
                format!(" scale {scale:?}")
            };
            Core {
                what: format!(
                    "mesh {filename}{scaled}, {} vertices (fitted capsule)",
                    points.len()
                ),
                points,
                radius: 0.0,
                vertices: true,
                path: Some(path),
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-joint chain (base → l1 about z) whose l1 carries a finger off the chain: a
    /// revolute joint about z at (0.1, 0, 0), range `finger`, and a box 4 × 1 × 1 cm centred
    /// 5 cm out along the finger's x; a second, mimic joint bends a tip box at the finger's end
    /// by `mimic` times the finger's angle; and a floating joint carries a link no sweep
    /// bounds.
    fn finger_urdf(finger: &str, mimic: f64) -> String {
        format!(
            r#"<robot name="f">
  <link name="base"/>
  <link name="l1"><collision><geometry><sphere radius="0.02"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <link name="finger"><collision><origin xyz="0.05 0 0"/><geometry><box size="0.04 0.01 0.01"/></geometry></collision></link>
  <joint name="jf" type="{finger}"><parent link="l1"/><child link="finger"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 0 1"/><limit lower="0" upper="1.5" velocity="1" effort="1"/></joint>
  <link name="tip"><collision><origin xyz="0.02 0 0"/><geometry><box size="0.04 0.01 0.01"/></geometry></collision></link>
  <joint name="jt" type="revolute"><parent link="finger"/><child link="tip"/>
    <origin xyz="0.07 0 0"/><axis xyz="0 0 1"/><limit lower="0" upper="2" velocity="1" effort="1"/>
    <mimic joint="jf" multiplier="{mimic}"/></joint>
  <link name="loose"><visual><geometry><sphere radius="0.01"/></geometry></visual></link>
  <joint name="jl" type="floating"><parent link="l1"/><child link="loose"/></joint>
</robot>"#
        )
    }

    /// The corners of a 4 × 1 × 1 cm box centred at `centre` and turned by `angle` about z.
    fn box_corners(centre: Vector3<f64>, angle: f64) -> Vec<Vector3<f64>> {
        let r = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), angle);
        let mut out = Vec::new();
        for (x, y, z) in [(0.02, 0.005, 0.005), (-0.02, -0.005, -0.005)]
            .iter()
            .flat_map(|&(x, y, z)| [(x, y, z), (x, -y, z), (x, y, -z), (x, -y, -z)])
        {
            out.push(centre + r * Vector3::new(x, y, z));
        }
        out
    }

    /// A finger's body encloses it at every angle of its range, not only at the sampled ones
    /// (the sagitta between samples is added); a mimic tip follows its finger; a link behind a
    /// floating joint is left out, with the reason.
    #[test]
    fn a_finger_off_the_chain_is_enclosed_over_its_whole_range() {
        let text = finger_urdf("revolute", 0.5);
        let model = crate::model::Model::from_urdf_str(&text, "f.urdf", "base", "l1").unwrap();
        let g = model.urdf_geometry(&text, "f.urdf").unwrap();
        assert_eq!(g.off_chain.len(), 1, "{:?}", g.off_chain);
        assert!(
            g.off_chain[0].why.contains("floating joint jl"),
            "{:?}",
            g.off_chain
        );
        let packages = Packages::default();
        let fit = |link: &str| {
            let e = g.elements.iter().find(|e| e.link == link).unwrap();
            assert_eq!(e.chain_link, "l1");
            fit_element(e, &packages, Path::new(".")).unwrap()
        };
        let (finger, tip) = (fit("finger"), fit("tip"));
        assert!(
            finger
                .source
                .contains("off the chain: over jf [0.000, 1.500]"),
            "{}",
            finger.source
        );
        let inside = |c: &Capsule, p: &Vector3<f64>| {
            let ab = c.b - c.a;
            let t = ((p - c.a).dot(&ab) / ab.norm_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
            (p - c.axis_point(t)).norm() <= c.radius + 1e-12
        };
        let mut rng = crate::numeric::SplitMix64(7);
        for _ in 0..2000 {
            let a = 1.5 * rng.next_f64();
            let pivot = Vector3::new(0.1, 0.0, 0.0);
            let turn = |v: Vector3<f64>, t: f64| {
                nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), t) * v
            };
            for p in box_corners(pivot + turn(Vector3::new(0.05, 0.0, 0.0), a), a) {
                assert!(
                    inside(&finger.capsule, &p),
                    "finger at {a}: {p:?} outside {:?}",
                    finger.capsule
                );
            }
            // The tip's joint at the finger's end, bent by half the finger's angle.
            let knuckle = pivot + turn(Vector3::new(0.07, 0.0, 0.0), a);
            let t = a + 0.5 * a;
            for p in box_corners(knuckle + turn(Vector3::new(0.02, 0.0, 0.0), t), t) {
                assert!(
                    inside(&tip.capsule, &p),
                    "tip at {a}: {p:?} outside {:?}",
                    tip.capsule
                );
            }
        }
        // A mimic joint is not sampled on its own: 16 finger angles, 16 tip poses; two joints
        // turn it, the larger step the finger's 0.1 rad.
        let e = g.elements.iter().find(|e| e.link == "tip").unwrap();
        let sweep = e.sweep.as_ref().unwrap();
        assert_eq!((sweep.poses.len(), sweep.revolute), (16, 2));
        assert!((sweep.step - 0.1).abs() < 1e-12, "{}", sweep.step);
        // A mimic turning three times its joint turns 0.3 rad between samples, and the
        // allowance for the arc grows with it.
        let g3 = model
            .urdf_geometry(&finger_urdf("revolute", 3.0), "f.urdf")
            .unwrap();
        let e3 = g3.elements.iter().find(|e| e.link == "tip").unwrap();
        assert!((e3.sweep.as_ref().unwrap().step - 0.3).abs() < 1e-12);
        // A continuous finger joint goes all the way round, in 63 steps of at most 0.1 rad.
        let text = finger_urdf("continuous", 0.5);
        let g = model.urdf_geometry(&text, "f.urdf").unwrap();
        let e = g.elements.iter().find(|e| e.link == "finger").unwrap();
        assert_eq!(e.sweep.as_ref().unwrap().poses.len(), 63);
    }

    /// A unit cube as OBJ and as ASCII STL, each read, scaled and placed.
    #[test]
    fn obj_and_stl_files_give_their_vertices_scaled_and_placed() {
        let dir = std::env::temp_dir().join(format!("setik_mesh_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut obj = String::new();
        for x in [0, 1] {
            for y in [0, 1] {
                for z in [0, 1] {
                    obj.push_str(&format!("v {x} {y} {z}\n"));
                }
            }
        }
        obj.push_str("f 1 2 4\nf 1 4 3\nf 5 6 8\nf 5 8 7\n");
        std::fs::write(dir.join("cube.obj"), obj).unwrap();
        let stl = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        std::fs::write(dir.join("tri.stl"), stl).unwrap();
        let place = Isometry3::translation(1.0, 0.0, 0.0);
        let p = mesh_points(&dir.join("cube.obj"), [2.0, 1.0, 1.0], &place, "l").unwrap();
        let max_x = p.iter().map(|v| v.x).fold(f64::MIN, f64::max);
        assert!(p.len() >= 8 && (max_x - 3.0).abs() < 1e-6, "{p:?}");
        let p = mesh_points(&dir.join("tri.stl"), [1.0; 3], &Isometry3::identity(), "l").unwrap();
        assert!(
            p.len() >= 3 && p.iter().any(|v| (v.y - 1.0).abs() < 1e-6),
            "{p:?}"
        );
        let e = mesh_points(&dir.join("cube.ply"), [1.0; 3], &place, "l")
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"ply\"") && e.contains("STL, DAE"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn package_uris_resolve_through_the_given_directory_then_the_ament_index() {
        let dir = std::env::temp_dir().join(format!("setik_ament_test_{}", std::process::id()));
        let marker = dir.join("share/ament_index/resource_index/packages");
        std::fs::create_dir_all(&marker).unwrap();
        std::fs::write(marker.join("arm_description"), "").unwrap();
        let p = Packages {
            given: vec![("given".into(), PathBuf::from("/x"))],
            ament_prefixes: vec![dir.clone()],
        };
        let here = Path::new("/urdf");
        assert_eq!(
            p.resolve("package://given/m/a.stl", here, "l").unwrap(),
            PathBuf::from("/x/m/a.stl")
        );
        assert_eq!(
            p.resolve("package://arm_description/m/a.stl", here, "l")
                .unwrap(),
            dir.join("share/arm_description/m/a.stl")
        );
        assert_eq!(
            p.resolve("file:///abs/a.stl", here, "l").unwrap(),
            PathBuf::from("/abs/a.stl")
        );
        assert_eq!(
            p.resolve("m/a.stl", here, "l").unwrap(),
            PathBuf::from("/urdf/m/a.stl")
        );
        let e = p
            .resolve("package://other/a.stl", here, "link_3")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("link_3") && e.contains("--package other=DIR"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
