//! The robot model: an immutable serial chain ([`Model`]) and its per-configuration scratch
//! ([`Data`]), split as in Pinocchio so that one `Model` serves any number of `Data`.
//!
//! Frames: every quantity is expressed in the chain's **base link** frame. Twists and Jacobian rows
//! are `[linear; angular]`.

mod error;
mod kinematics;
mod urdf;

pub use error::ModelError;
pub use kinematics::{forward_kinematics, jacobian_derivative_column};

use nalgebra::{Isometry3, Matrix6xX, Unit, Vector3};

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, within position limits.
    Revolute,
    /// Rotation about the axis without position limits.
    Continuous,
    /// Translation along the axis.
    Prismatic,
}

impl JointKind {
    /// True for revolute and continuous joints.
    pub fn is_rotational(self) -> bool {
        !matches!(self, JointKind::Prismatic)
    }
}

/// One moving joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Motion type.
    pub kind: JointKind,
    /// Placement of the joint frame in the previous moving joint's frame (or in the base frame for
    /// the first joint), with every fixed joint in between folded in.
    pub parent_from_joint: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit [rad or m]; `-inf` when unlimited.
    pub lower: f64,
    /// Upper position limit [rad or m]; `+inf` when unlimited.
    pub upper: f64,
    /// Velocity limit [rad/s or m/s]; `+inf` when the URDF gives none.
    pub velocity_limit: f64,
}

/// A serial chain between a base link and a tip link, built once from a URDF.
#[derive(Debug, Clone)]
pub struct Model {
    /// Base link name (the frame of every output).
    pub base: String,
    /// Tip link name (the end-effector frame).
    pub tip: String,
    /// Moving joints from base to tip.
    pub joints: Vec<Joint>,
    /// Placement of the tip in the last moving joint's frame (after its motion).
    pub last_from_tip: Isometry3<f64>,
    /// Every link name of the URDF (for error messages and validation).
    pub links: Vec<String>,
    /// The links of the chain, base first, each placed on its moving frame (for geometry
    /// attached to links, [`crate::collision`]); a tool is the last.
    pub chain_links: Vec<ChainLink>,
    /// The tool the operational point is on, if there is one ([`Model::with_tool`]): `tip` is
    /// then its name, and `last_from_tip` places it.
    pub tool: Option<Tool>,
}

/// A tool frame (TCP): a fixed offset from the URDF's tip link, where the operational point
/// is. Frame tasks, goals, twists in the tip frame and the published end-effector pose are all
/// the tool's.
#[derive(Debug, Clone, PartialEq)]
pub struct Tool {
    /// The tool frame's name (a link of the URDF, or a name of its own).
    pub name: String,
    /// The URDF link the tool is fixed to (the configuration's `robot.tip`).
    pub link: String,
    /// The tool frame in that link's frame.
    pub link_from_tool: Isometry3<f64>,
}

/// A shape of a URDF `<collision>` or `<visual>` element ([`Model::urdf_geometry`]).
#[derive(Debug, Clone, PartialEq)]
pub enum UrdfShape {
    /// `<box size>`, centred.
    Box {
        /// Edge lengths [m].
        size: [f64; 3],
    },
    /// `<cylinder>` along z, centred.
    Cylinder {
        /// Radius [m].
        radius: f64,
        /// Length [m].
        length: f64,
    },
    /// `<capsule>` along z, centred (length between the caps' centres).
    Capsule {
        /// Radius [m].
        radius: f64,
        /// Length [m].
        length: f64,
    },
    /// `<sphere>`.
    Sphere {
        /// Radius [m].
        radius: f64,
    },
    /// `<mesh filename scale>`.
    Mesh {
        /// As written (`package://…`, `file://…` or a path).
        filename: String,
        /// Per-axis scale (1 when not given).
        scale: [f64; 3],
    },
}

/// One geometry element of a URDF link, placed on a chain link.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfElement {
    /// The chain link it moves with.
    pub chain_link: String,
    /// The URDF link it is written on (the chain link, or a link fixed to it off the chain).
    pub link: String,
    /// The shape's frame in the chain link's frame.
    pub link_from_shape: Isometry3<f64>,
    /// The shape.
    pub shape: UrdfShape,
    /// From `<visual>`: the link has no `<collision>`.
    pub visual: bool,
    /// For a link hanging off the chain from moving joints (a finger): the shape's frames over
    /// those joints' ranges; `None` for a link on the chain or fixed to it.
    pub sweep: Option<Sweep>,
}

/// The poses a shape takes in its chain link's frame as the off-chain joints above it move
/// over their ranges (fingers, which setik does not command): sampled every [`Sweep::step`]
/// rad of every revolute joint (a prismatic one at its two ends, whose convex hull holds the
/// rest), all joints together.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// The shape's frame in the chain link's frame, one per sample.
    pub poses: Vec<Isometry3<f64>>,
    /// The independent joints moved, with their ranges [rad or m].
    pub joints: Vec<(String, f64, f64)>,
    /// The largest step between two samples of a revolute joint [rad].
    pub step: f64,
    /// The revolute joints between the chain link and the shape, at most.
    pub revolute: usize,
    /// A sphere (centre, radius) around every sampled origin of those revolute joints: the
    /// lever a point of the shape turns about is at most its distance to the centre plus the
    /// radius.
    pub pivots: (Vector3<f64>, f64),
}

impl Sweep {
    /// How far the shape, between two samples, can be outside the convex hull of the sampled
    /// poses, for a point at most `lever` from [`Sweep::pivots`]'s centre: an arc of Δ rad at
    /// radius R leaves its chord by R(1 − cos Δ/2), once per revolute joint moved
    /// (docs/collisions.md).
    pub fn sagitta(&self, lever: f64) -> f64 {
        self.revolute as f64 * (lever + self.pivots.1) * (1.0 - (0.5 * self.step).cos())
    }
}

/// The geometry a URDF gives the chain's links ([`Model::urdf_geometry`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UrdfGeometry {
    /// Every element, chain order.
    pub elements: Vec<UrdfElement>,
    /// Chain links with no element of their own or of a link fixed to them.
    pub without_geometry: Vec<String>,
    /// Links hanging off the chain from a moving joint that no sweep bounds (a floating
    /// joint, too many joints together), left out.
    pub off_chain: Vec<LeftOut>,
}

/// A link hanging off the chain that no [`Sweep`] bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct LeftOut {
    /// The link.
    pub link: String,
    /// The joint it hangs from.
    pub joint: String,
    /// Why it is not swept.
    pub why: String,
}

/// A link of the chain and where it sits: on frame `frame` of [`Data::frames`] (0 the base,
/// j + 1 the frame of joint j after its motion), at `frame_from_link` (the fixed joints between
/// folded in).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainLink {
    /// URDF link name.
    pub name: String,
    /// Index into [`Data::frames`]: the number of moving joints between the base and the link.
    pub frame: usize,
    /// The link's placement in that frame.
    pub frame_from_link: Isometry3<f64>,
}

impl Model {
    /// Number of moving joints (= nq = nv).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Index of the joint named `name`.
    ///
    /// # Errors
    /// [`ModelError::NoJoint`], listing the chain's joints.
    pub fn joint_index(&self, name: &str) -> Result<usize, ModelError> {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .ok_or_else(|| ModelError::NoJoint {
                name: name.to_string(),
                chain: format!("{} -> {}", self.base, self.tip),
                joints: self.joint_names(),
            })
    }

    /// The chain link named `name`.
    ///
    /// # Errors
    /// [`ModelError::NotOnChain`], listing the chain's links and saying whether the link is in
    /// the URDF off the chain.
    pub fn chain_link(&self, name: &str) -> Result<&ChainLink, ModelError> {
        self.chain_links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| ModelError::NotOnChain {
                name: name.to_string(),
                why: if self.links.iter().any(|l| l == name) {
                    "is in the URDF but not on the chain"
                } else {
                    "is not a link of the URDF"
                },
                chain: format!("{} -> {}", self.base, self.tip),
                links: self.chain_links.iter().map(|l| l.name.clone()).collect(),
            })
    }

    /// Put the operational point on a tool named `name`, fixed at `link_from_tool` in the tip
    /// link's frame (MoveIt's TCP): `tip` becomes `name`, and the tool becomes a chain link, so
    /// that collision bodies can be put on it.
    ///
    /// # Errors
    /// [`ModelError::ToolName`] if `name` is already a link of the URDF (use that link as the
    /// tool, [`Model::with_tool_link`]) or empty, [`ModelError::InvalidTool`] for a non-finite
    /// offset.
    pub fn with_tool(
        mut self,
        name: &str,
        link_from_tool: Isometry3<f64>,
    ) -> Result<Model, ModelError> {
        if name.is_empty() || self.links.iter().any(|l| l == name) {
            return Err(ModelError::ToolName {
                name: name.to_string(),
                why: if name.is_empty() {
                    "is empty"
                } else {
                    "is already a link of the URDF (give it as robot.tool_link instead)"
                },
            });
        }
        let offset = link_from_tool.to_homogeneous();
        if let Some(v) = offset.iter().find(|v| !v.is_finite()) {
            return Err(ModelError::InvalidTool {
                name: name.to_string(),
                message: format!("its offset has a non-finite value {v}"),
            });
        }
        self.last_from_tip *= link_from_tool;
        self.chain_links.push(ChainLink {
            name: name.to_string(),
            frame: self.dof(),
            frame_from_link: self.last_from_tip,
        });
        self.tool = Some(Tool {
            name: name.to_string(),
            link: std::mem::replace(&mut self.tip, name.to_string()),
            link_from_tool,
        });
        Ok(self)
    }

    /// Put the operational point on the URDF link `name`, a fixed descendant of the tip (a
    /// gripper's TCP link): as [`Model::with_tool`] with the URDF's own offset. `self` is the
    /// chain to the tip and `to_tool` the chain from the same base to `name`.
    ///
    /// # Errors
    /// [`ModelError::InvalidTool`] if a moving joint lies between the tip and `name`, or
    /// `name` is not below the tip.
    pub fn with_tool_link(self, to_tool: Model) -> Result<Model, ModelError> {
        let below_tip = to_tool.chain_links.iter().position(|l| l.name == self.tip);
        let moving_after = to_tool.dof() != self.dof();
        match below_tip {
            Some(_) if !moving_after => {}
            _ => {
                return Err(ModelError::InvalidTool {
                    name: to_tool.tip.clone(),
                    message: if moving_after {
                        format!(
                            "is not a fixed child of the tip {:?}: the chain to it has {} moving joints, the chain to the tip {}",
                            self.tip,
                            to_tool.dof(),
                            self.dof()
                        )
                    } else {
                        format!("is not below the tip {:?} in the URDF tree", self.tip)
                    },
                })
            }
        }
        let link_from_tool = self.last_from_tip.inverse() * to_tool.last_from_tip;
        Ok(Model {
            tool: Some(Tool {
                name: to_tool.tip.clone(),
                link: self.tip,
                link_from_tool,
            }),
            ..to_tool
        })
    }

    /// Joint names in chain order.
    pub fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// Allocate the scratch data for this model.
    pub fn data(&self) -> Data {
        let n = self.dof();
        Data {
            frames: vec![Isometry3::identity(); n + 1],
            joint_origin: vec![Vector3::zeros(); n],
            joint_axis: vec![Vector3::z(); n],
            tip: Isometry3::identity(),
            jacobian: Matrix6xX::zeros(n),
        }
    }

    /// Build the chain `base -> tip` from URDF text. `source_name` names the text in errors.
    ///
    /// # Errors
    /// [`crate::ModelError`] for unparsable URDF, unknown links (listing the links), a tip not
    /// below the base, floating/planar/spherical joints on the chain, bad axes or limits.
    pub fn from_urdf_str(
        urdf: &str,
        source_name: &str,
        base: &str,
        tip: &str,
    ) -> Result<Model, crate::ModelError> {
        urdf::chain_from_str(urdf, source_name, base, tip)
    }

    /// The `<collision>` (else `<visual>`) geometry of this chain's links in `urdf`, the text
    /// the model was built from: each chain link's own, and that of links fixed to it off the
    /// chain, in the chain link's frame.
    ///
    /// # Errors
    /// [`crate::ModelError::Parse`] for unparsable URDF.
    pub fn urdf_geometry(
        &self,
        urdf: &str,
        source_name: &str,
    ) -> Result<UrdfGeometry, crate::ModelError> {
        urdf::geometry_from_str(self, urdf, source_name)
    }

    /// [`Model::from_urdf_str`] on the contents of a file.
    ///
    /// # Errors
    /// As [`Model::from_urdf_str`], plus an unreadable file.
    pub fn from_urdf_file(
        path: &std::path::Path,
        base: &str,
        tip: &str,
    ) -> Result<Model, crate::ModelError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::ModelError::Parse {
            source_name: path.display().to_string(),
            message: format!("cannot read the file: {e}"),
        })?;
        Self::from_urdf_str(&text, &path.display().to_string(), base, tip)
    }

    /// Check a configuration: right length, finite. Allocation-free.
    ///
    /// # Errors
    /// [`crate::StepError::InputLen`] or [`crate::StepError::NonFinite`].
    pub fn check_q(&self, q: &[f64]) -> Result<(), crate::StepError> {
        if q.len() != self.dof() {
            return Err(crate::StepError::InputLen {
                expected: self.dof(),
                got: q.len(),
            });
        }
        match q.iter().position(|v| !v.is_finite()) {
            Some(joint) => Err(crate::StepError::NonFinite { joint }),
            None => Ok(()),
        }
    }
}

/// a · b, written out: nalgebra's generic `dot` does not always reduce to three products in a
/// hot loop.
#[inline(always)]
fn dot3(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

/// Per-configuration kinematic quantities, filled by [`forward_kinematics`].
#[derive(Debug, Clone)]
pub struct Data {
    /// `base_from_frame` of each moving frame: 0 the base (identity), j + 1 joint j's frame
    /// after its motion (where the links of [`Model::chain_links`] sit).
    pub frames: Vec<Isometry3<f64>>,
    /// Origin of each joint frame in the base frame [m].
    pub joint_origin: Vec<Vector3<f64>>,
    /// Unit axis of each joint in the base frame.
    pub joint_axis: Vec<Vector3<f64>>,
    /// Tip pose in the base frame (`base_from_tip`).
    pub tip: Isometry3<f64>,
    /// Geometric Jacobian of the tip, 6×n, rows `[linear; angular]`, in the base frame
    /// (Pinocchio's LOCAL_WORLD_ALIGNED with the base as world): `[v; ω] = J q̇`, where `v` is the
    /// velocity of the tip origin.
    pub jacobian: Matrix6xX<f64>,
}

/// A force f and its moment p × f about the base origin, for f applied at p [base frame]. The
/// distance tasks apply a unit "force" along each pair's normal at its witness point, so that
/// Jᵀ of the sum is their row ([`Data::add_wrench_rates`]).
pub type Wrench = (Vector3<f64>, Vector3<f64>);

impl Data {
    /// Add into `row` (n entries) Jᵀ of `wrenches`, the wrench on each moving frame
    /// (`wrenches[f]` on frame f; the base's, index 0, moves nothing): entry j is what joint j
    /// feels from the wrenches beyond it, z_j · (τ − o_j × f) for a rotational joint (the
    /// moment about its axis) and z_j · f for a prismatic one. For a unit force n̂ at a point p
    /// that is n̂ · (z_j × (p − o_j)), resp. n̂ · z_j: column j of n̂ᵀ J_p(p) (Siciliano et al.,
    /// eq. 3.30, at p instead of the tip), the rate at which p moves along n̂.
    ///
    /// One backward sweep, as the recursive Newton–Euler algorithm's for joint torques: the
    /// wrenches are summed from the last frame down, so k contacts cost O(k + n), not O(k·n)
    /// as a row per contact would. Requires [`forward_kinematics`] for this q. Allocation-free.
    pub fn add_wrench_rates(&self, model: &Model, wrenches: &[Wrench], row: &mut [f64]) {
        let (mut f, mut tau) = (Vector3::zeros(), Vector3::zeros());
        let n = row.len().min(self.joint_axis.len()).min(model.joints.len());
        for j in (0..n).rev() {
            if let Some((fj, tj)) = wrenches.get(j + 1) {
                f += fj;
                tau += tj;
            }
            let z = &self.joint_axis[j];
            row[j] += if model.joints[j].kind.is_rotational() {
                dot3(z, &(tau - self.joint_origin[j].cross(&f)))
            } else {
                dot3(z, &f)
            };
        }
    }
}
